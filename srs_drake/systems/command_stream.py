"""CommandStream: VectorOtg and AnalyticIk fused into one 1 kHz system.

The same commands as VectorOtg -> AnalyticIk (the same compiled kernels, one tick ahead in
the state: core.command_stream), for diagrams where simulation speed matters more than
having the vOTG and the IK as separate systems: one Python call per tick instead of two,
and the IK's outputs are read from the state. The speed-scale loop between the two is
inside. With `speed_scale_input=True` a `speed_scale` input port replaces that loop
where a system sits in between (the stop-only baseline's ProximitySpeedScale reads the
`speed_scale` output and feeds its result back), as VectorOtg's input of that name does.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem

from srs_drake.core.command_stream import command_tick, first_step
from srs_drake.core.ik_stream import SCALE
from srs_drake.core.pose import POSE_SIZE
from srs_drake.core.pose_otg import PoseOtg, VotgConfig
from srs_drake.systems.analytic_ik import export_step_ports, ik_settings
from srs_drake.systems.callback_timing import timed
from srs_drake.systems.vector_otg import (
    VectorOtgStatus,
    VotgSettings,
    optional_input,
    votg_status,
)


class CommandStream(VotgSettings, Diagram):
    """Pose targets to joint commands at 1 kHz: VectorOtg and AnalyticIk in one system.

    Ports as the two systems': pose_target (and speed_scale, if asked for) in; pose_command
    and votg_status (VectorOtg's pose_command and status), desired_state,
    desired_acceleration, speed_scale and ik_status (AnalyticIk's ports) out. The outputs
    equal those of VectorOtg -> AnalyticIk tick for tick (a test checks it bit for bit).

    .. pydrake_system::

        name: CommandStream
        input_ports:
        - pose_target
        - speed_scale (with speed_scale_input)
        output_ports:
        - pose_command
        - desired_state
        - desired_acceleration
        - speed_scale
        - ik_status
        - votg_status
    """

    def __init__(
        self,
        arm,
        q0,
        config: VotgConfig | None = None,
        max_joint_step: float = 0.25,
        governor_margin: float = 0.98,
        speed_scale_input: bool = False,
    ):
        super().__init__()
        config = config or VotgConfig()
        self._config = config
        self._period = float(config.period)
        settings = ik_settings(arm, q0, self._period, max_joint_step, governor_margin)
        R, p = arm.tip_pose_matrix(np.asarray(q0, float))
        builder = DiagramBuilder()
        leaf = builder.AddNamedSystem(
            "command_tick",
            _CommandTick(PoseOtg(p, R, arm.arm_angle(q0), config), settings, speed_scale_input),
        )
        builder.ExportInput(leaf.GetInputPort("pose_target"), "pose_target")
        if speed_scale_input:
            builder.ExportInput(leaf.GetInputPort("speed_scale"), "speed_scale")
        builder.ExportOutput(leaf.GetOutputPort("pose_command"), "pose_command")
        export_step_ports(builder, leaf.GetOutputPort("step"), "ik_status")
        builder.ExportOutput(leaf.GetOutputPort("votg_status"), "votg_status")
        builder.BuildInto(self)


class _CommandTick(LeafSystem):
    """The fused tick (core.command_stream.command_tick) on three discrete groups: the
    command, the vOTG's rest, the IK's step (the one emitted now)."""

    def __init__(self, otg: PoseOtg, settings: np.ndarray, speed_scale_input: bool):
        super().__init__()
        self._votg_settings = otg.settings
        self._ik_settings = settings
        self._work = np.empty((8, 8))
        self._command = self.DeclareDiscreteState(BasicVector(otg.command))
        self._rest = self.DeclareDiscreteState(BasicVector(otg.rest))
        self._step = self.DeclareDiscreteState(BasicVector(first_step(otg.command, settings)))
        self._target = self.DeclareVectorInputPort("pose_target", POSE_SIZE)
        self._scale = None
        if speed_scale_input:
            self._scale = self.DeclareVectorInputPort("speed_scale", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(otg.limits.period, 0.0, self._update)
        self.DeclareStateOutputPort("pose_command", self._command)
        self.DeclareStateOutputPort("step", self._step)
        self.DeclareVectorOutputPort(
            "votg_status",
            len(VectorOtgStatus._fields),
            self._calc_votg_status,
            {self.discrete_state_ticket(self._rest)},
        )

    @timed
    def _update(self, context, discrete_state):
        # discrete_state starts as a copy of the context's: the tick runs on it in place.
        command = discrete_state.get_mutable_value(self._command)
        rest = discrete_state.get_mutable_value(self._rest)
        step = discrete_state.get_mutable_value(self._step)
        target = optional_input(self._target, context)
        has_target = target is not None  # not connected: the initial pose is kept
        target = target if has_target else command
        scale = None if self._scale is None else self._scale.Eval(context)
        command_tick(
            command,
            rest,
            step,
            self._votg_settings,
            self._ik_settings,
            target,
            has_target,
            step[SCALE] if scale is None else scale[0],
            1e-6,
            self._work,
        )

    def _calc_votg_status(self, context, output):
        output.SetFromVector(votg_status(context.get_discrete_state(self._rest).get_value()))


__all__ = ["CommandStream"]
