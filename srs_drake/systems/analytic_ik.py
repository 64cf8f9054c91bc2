"""AnalyticIk: the pose command (p_WT, R_WT, psi) to joint commands, at 1 kHz.

A diagram of three systems, so that a tick costs one Python call:

    pose_command, last step -> IkStream (core.ik_stream.ik_tick, compiled) -> step
    step -> ZeroOrderHold (every period) -> last step
    step -> Demultiplexer -> desired_state, desired_acceleration, speed_scale, status

The step (core.ik_stream's layout) is the whole state of the stream; the hold stores it on
each periodic update, as the emitted command the next solve starts from.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer, ZeroOrderHold

from srs_drake.core import ik_stream
from srs_drake.core.ik_common import BRANCHES
from srs_drake.core.pose import POSE_SIZE
from srs_drake.systems.callback_timing import timed
from srs_drake.systems.vector_otg import optional_input

# Status codes of the last tick.
OK, HOLD_BAD_INPUT, HOLD_NO_SOLUTION, HOLD_LIMITS, HOLD_JUMP = (
    ik_stream.OK,
    ik_stream.HOLD_BAD_INPUT,
    ik_stream.HOLD_NO_SOLUTION,
    ik_stream.HOLD_LIMITS,
    ik_stream.HOLD_JUMP,
)


class AnalyticIk(Diagram):
    """Joint commands from the vOTG's pose command by the analytic S-R-S IK (1 kHz).

    Its outputs are the IK of the current pose command on the branch of the initial
    configuration, nearest to the previous joint command, with v_d and a_d the exact
    first and second differences of the emitted q_d (consistent with the command stream);
    the periodic update (every `period`) stores the emitted command, so the next solve
    starts from it. Where no in-limits solution exists (out of reach, singular
    reference, beyond a joint limit, a joint jump of more than `max_joint_step` rad in
    one tick), or the command is NaN or not a rotation, it brakes q_d to rest from the
    last safe command within the acceleration budget, outputs speed_scale 0 so that
    VectorOtg stops, and counts the event.
    Otherwise speed_scale is the joint-speed governor's (core.pose_otg): with
    r = max_i |dq_i| / (v_limit_i dt) of the step being emitted and g the growth of r on
    the last unscaled step (what the vOTG's next acceleration step will add), it is
    (0.98 - g) / r when r + g > 1 (0.98 / r for a steady r: the next step stays 2 % under
    every joint's limit), else
    1; VectorOtg applies it on its next tick. It never emits NaN.

    The outputs depend on the pose_command input (direct feedthrough; VectorOtg's output
    is its state, so the loop through speed_scale has no algebraic cycle).

    .. pydrake_system::

        name: AnalyticIk
        input_ports:
        - pose_command
        output_ports:
        - desired_state
        - desired_acceleration
        - speed_scale
        - status

    desired_state is [q_d, v_d] (14), desired_acceleration a_d (7); status has the
    fields of AnalyticIkStatus.
    """

    def __init__(
        self,
        arm,
        q0,
        period: float = 1e-3,
        max_joint_step: float = 0.25,
        governor_margin: float = 0.98,
    ):
        super().__init__()
        self._period = float(period)
        constants_and_settings = ik_settings(arm, q0, period, max_joint_step, governor_margin)
        builder = DiagramBuilder()
        stream = builder.AddNamedSystem("ik_stream", IkStream(constants_and_settings))
        hold = builder.AddNamedSystem("last_step", ZeroOrderHold(self._period, ik_stream.STEP_SIZE))
        builder.Connect(stream.get_output_port(), hold.get_input_port())
        builder.Connect(hold.get_output_port(), stream.GetInputPort("last_step"))
        builder.ExportInput(stream.GetInputPort("pose_command"), "pose_command")
        export_step_ports(builder, stream.get_output_port(), "status")
        builder.BuildInto(self)

    @property
    def period(self) -> float:
        return self._period


def ik_settings(arm, q0, period, max_joint_step=0.25, governor_margin=0.98) -> np.ndarray:
    """[the arm's IK kernel constants, core.ik_stream's settings] for the IK stream started
    at q0 (checked: 7 finite angles within the limits; period > 0)."""
    q0 = np.asarray(q0, float)
    if q0.shape != (7,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"q0 must be 7 finite joint angles, got {q0!r}")
    if not arm.within_limits(q0):
        raise ValueError("q0 is outside the arm's joint limits")
    if not float(period) > 0.0:
        raise ValueError(f"period must be > 0, got {period}")
    branch = BRANCHES.index(tuple(arm.branch(q0)))
    settings = ik_stream.settings(
        arm, q0, float(period), float(max_joint_step), float(governor_margin), branch
    )
    return np.concatenate([arm.ik_kernel_constants, settings])


def export_step_ports(builder, step_port, status_name: str) -> None:
    """Splits a step (core.ik_stream's layout: q, v | a | scale | failures, code, ratio,
    governed | growth, started) into the ports desired_state, desired_acceleration,
    speed_scale and the status port, exported from the diagram being built."""
    split = builder.AddNamedSystem("split", Demultiplexer(ik_stream.step_port_sizes()))
    builder.Connect(step_port, split.get_input_port())
    for i, (name, _) in enumerate(ik_stream.STEP_PORTS[:4]):
        builder.ExportOutput(split.get_output_port(i), status_name if name == "status" else name)


class IkStream(LeafSystem):
    """The step of this tick (core.ik_stream.ik_tick) from the pose command and the last
    step; stateless (AnalyticIk holds the last step). An unconnected pose_command is bad
    input: the IK holds.

    .. pydrake_system::

        name: IkStream
        input_ports:
        - pose_command
        - last_step
        output_ports:
        - step
    """

    def __init__(self, constants_and_settings):
        super().__init__()
        self._arm_and_settings = np.ascontiguousarray(constants_and_settings, float)
        self._work = np.empty((8, 8))
        self._out = np.empty(ik_stream.STEP_SIZE)
        self._bad = np.full(POSE_SIZE, np.nan)
        self._command = self.DeclareVectorInputPort("pose_command", POSE_SIZE)
        self._last = self.DeclareVectorInputPort("last_step", ik_stream.STEP_SIZE)
        self.DeclareVectorOutputPort("step", ik_stream.STEP_SIZE, self._calc)

    @timed
    def _calc(self, context, output):
        command = optional_input(self._command, context)
        if command is None:  # not connected: bad input, the IK holds
            command = self._bad
        last = self._last.Eval(context)
        ik_stream.stream_tick(self._arm_and_settings, command, last, self._out, self._work)
        output.SetFromVector(self._out)


class AnalyticIkStatus(NamedTuple):
    """The fields of AnalyticIk's status port, in port order (for the step being emitted;
    the counts include it)."""

    failures: float
    code: float  # 0 ok, 1 bad input, 2 no solution, 3 limits, 4 jump
    joint_speed_ratio: float
    governed_ticks: float
    accel_limited_ticks: float  # ticks on which the acceleration budget held q_d back
