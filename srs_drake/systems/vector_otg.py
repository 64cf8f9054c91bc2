"""VectorOtg: the corrected vOTG as a periodic (1 kHz) Drake system."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.callback_timing import timed
from srs_drake.core.pose import POSE_SIZE, RATES_SIZE, pose_problem
from srs_drake.core.pose_otg import PoseOtg, PoseOtgState, VotgConfig


class VectorOtgStatus(NamedTuple):
    """The fields of VectorOtg's status port, in port order."""

    moving_position: float
    moving_orientation: float
    moving_arm_angle: float
    scaled_ticks: float  # ticks on which the speed governor slowed the command
    rejected_targets: float  # targets with NaN or a non-rotation, ignored


class VectorOtg(LeafSystem):
    """Smooths the RVG's pose targets into a 1 kHz pose command (the corrected vOTG).

    Every period (1 ms by default) it reads the pose target x = (p_WT, R_WT, psi) and the
    joint-speed governor's speed scale (from AnalyticIk, which computes it from the step
    it emitted one tick earlier), and advances the three groups (tip position, tip
    orientation, arm angle; independent by default, or synchronised) by one corrected
    vOTG tick. A new target may arrive on any tick; the same target resent is a no-op. A
    target with NaN or a non-rotation is ignored (the previous one is kept) and counted.
    A speed scale of 0 (the IK holding: it could not solve the command) stops the command
    at rest on the last command the IK followed, from where it moves on to the target.
    All state lives in the context, in named discrete groups (command, step, target,
    moving, counters), so contexts clone safely.

    .. pydrake_system::

        name: VectorOtg
        input_ports:
        - pose_target
        - speed_scale
        output_ports:
        - pose_command
        - pose_rates
        - status

    Ports: pose_target and pose_command are 13-vectors (srs_drake.core.pose); pose_rates
    is (v_WT, w_WT, psi_dot) in SI units; speed_scale is one number in (0, 1] (1 when
    unconnected; an unconnected pose_target keeps the initial pose); status has the
    fields of VectorOtgStatus.
    """

    def __init__(self, p_WT0, R_WT0, psi0: float, config: VotgConfig | None = None):
        super().__init__()
        self._config = config or VotgConfig()
        self._period = float(self._config.period)
        # A scratch generator: loaded from the context's state on every update.
        self._otg = PoseOtg(p_WT0, R_WT0, psi0, self._config)
        s = self._otg.get_state()
        self._groups = {
            "command": self.DeclareDiscreteState(BasicVector(np.array(s.command))),
            "step": self.DeclareDiscreteState(BasicVector(np.array(s.step))),
            "target": self.DeclareDiscreteState(BasicVector(np.array(s.target))),
            "moving": self.DeclareDiscreteState(BasicVector(np.array(s.moving))),
            # scaled_ticks, rejected_targets
            "counters": self.DeclareDiscreteState(BasicVector(np.zeros(2))),
            # The last command followed with a speed scale > 0 (the IK solved it).
            "last_good": self.DeclareDiscreteState(BasicVector(np.array(s.command))),
        }
        self._target = self.DeclareVectorInputPort("pose_target", POSE_SIZE)
        self._scale = self.DeclareVectorInputPort("speed_scale", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        g = self._groups
        self.DeclareStateOutputPort("pose_command", g["command"])
        self.DeclareVectorOutputPort(
            "pose_rates", RATES_SIZE, self._calc_rates, {self.discrete_state_ticket(g["step"])}
        )
        status_deps = {
            self.discrete_state_ticket(g["moving"]),
            self.discrete_state_ticket(g["counters"]),
        }
        self.DeclareVectorOutputPort(
            "status", len(VectorOtgStatus._fields), self._calc_status, status_deps
        )

    @classmethod
    def from_configuration(cls, arm, q0, config: VotgConfig | None = None) -> VectorOtg:
        """A VectorOtg starting at the tip pose and arm angle of configuration q0."""
        R, p = arm.tip_pose_matrix(q0)
        return cls(p, R, arm.arm_angle(q0), config)

    @property
    def period(self) -> float:
        return self._period

    @property
    def config(self) -> VotgConfig:
        return self._config

    def _group(self, context, name) -> list[float]:
        return context.get_discrete_state(self._groups[name]).value().tolist()

    @timed
    def _update(self, context, discrete_state):
        otg = self._otg
        scaled_ticks, rejected = self._group(context, "counters")
        state = PoseOtgState(
            command=self._group(context, "command"),
            step=self._group(context, "step"),
            target=self._group(context, "target"),
            moving=self._group(context, "moving"),
            scaled_ticks=int(scaled_ticks),
        )
        otg.set_state(state)
        if self._target.HasValue(context):
            target = self._target.Eval(context).tolist()
            if target != state.target:  # a new target (the same one resent is a no-op)
                if pose_problem(target) is None:
                    otg.set_target(target[0:3], tuple(target[3:12]), target[12])
                else:
                    rejected += 1.0
        scale = self._scale.Eval(context)[0] if self._scale.HasValue(context) else 1.0
        good = self._group(context, "last_good")
        if scale > 0.0:
            good = state.command
        elif good != state.command:
            # The IK holds: it cannot follow this command. Restart at rest from the last
            # command it followed, so that the command cannot stop for good on a pose the
            # IK cannot solve (the hold would never end); the target is kept.
            s = otg.get_state()
            otg.set_state(
                PoseOtgState(good, [0.0] * len(s.step), s.target, [1.0] * 3, s.scaled_ticks)
            )
        otg.step(scale)
        new = otg.get_state()
        for name in ("command", "step", "target", "moving"):
            discrete_state.set_value(self._groups[name], getattr(new, name))
        discrete_state.set_value(self._groups["last_good"], good)
        discrete_state.set_value(self._groups["counters"], [float(new.scaled_ticks), rejected])

    def _calc_rates(self, context, output):
        output.SetFromVector(np.asarray(self._group(context, "step")) / self._period)

    def _calc_status(self, context, output):
        output.SetFromVector(self._group(context, "moving") + self._group(context, "counters"))
