"""VectorOtg: the corrected vOTG as a periodic (1 kHz) Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.callback_timing import timed
from srs_drake.core.pose import POSE_SIZE, RATES_SIZE, pack_pose, pose_problem
from srs_drake.core.votg import PoseOtg, PoseOtgLimits


class VectorOtg(LeafSystem):
    """Smooths the RVG's pose targets into a 1 kHz pose command (votg.md).

    Every period (1 ms by default) it reads the pose target x = (p_WT, R_WT, psi) and the
    joint-speed governor's speed scale (from AnalyticIk, which computes it from the step
    it emitted one tick earlier), and advances the three groups (tip position, tip
    orientation, arm angle; independent by default, or synchronised) by one corrected
    vOTG tick. A new target may arrive on any tick; the same target resent is a no-op. A
    target with NaN or a non-rotation is ignored (the previous one is kept) and counted.
    All state lives in the context (one discrete state vector), so contexts clone safely.

    .. pydrake_system::

        name: VectorOtg
        input_ports:
        - pose_target
        - speed_scale
        output_ports:
        - pose_command
        - pose_rates
        - status

    Ports: pose_target and pose_command are 13-vectors (srs_drake.core.pose); pose_rates is
    (v_WT, w_WT, psi_dot) in SI units; speed_scale is one number in (0, 1] (1 when
    unconnected); status is [moving_position, moving_orientation, moving_arm_angle,
    scaled_ticks, rejected_targets].
    """

    def __init__(
        self,
        p_WT0,
        R_WT0,
        psi0: float,
        limits: PoseOtgLimits | None = None,
        period: float = 1e-3,
        synchronized: bool = False,
    ):
        super().__init__()
        self._limits = limits or PoseOtgLimits()
        self._period = float(period)
        self._synchronized = bool(synchronized)
        # A scratch generator: loaded from the context's state on every update.
        self._otg = PoseOtg(p_WT0, R_WT0, psi0, self._limits, self._period, synchronized)
        initial = self._otg.state_vector() + [0.0]  # + rejected_targets
        self._n = len(initial)
        self._state = self.DeclareDiscreteState(BasicVector(np.array(initial)))
        self._target = self.DeclareVectorInputPort("pose_target", POSE_SIZE)
        self._scale = self.DeclareVectorInputPort("speed_scale", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("pose_command", POSE_SIZE, self._calc_command, xd)
        self.DeclareVectorOutputPort("pose_rates", RATES_SIZE, self._calc_rates, xd)
        self.DeclareVectorOutputPort("status", 5, self._calc_status, xd)

    @classmethod
    def from_configuration(cls, arm, q0, **kwargs) -> VectorOtg:
        """A VectorOtg starting at the tip pose and arm angle of configuration q0."""
        R, p = arm.tip_pose_matrix(q0)
        return cls(p, R, arm.arm_angle(q0), **kwargs)

    @property
    def period(self) -> float:
        return self._period

    def SetPose(self, context, p_WT, R_WT, psi: float) -> None:
        """Puts the command (and target) at a pose, at rest, in `context`."""
        otg = PoseOtg(p_WT, R_WT, psi, self._limits, self._period, self._synchronized)
        context.SetDiscreteState(self._state, np.array(otg.state_vector() + [0.0]))

    @timed
    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value().tolist()
        otg = self._otg
        otg.load_state_vector(x)
        rejected = x[-1]
        try:
            target = self._target.Eval(context).tolist()
        except RuntimeError:  # unconnected: keep the target
            target = None
        if target is not None and target != x[20:33]:  # a new target (the same is a no-op)
            if pose_problem(target) is None:
                otg.set_target(target[0:3], tuple(target[3:12]), target[12])
            else:
                rejected += 1.0
        try:
            scale = self._scale.Eval(context)[0]
        except RuntimeError:  # unconnected: no governor
            scale = 1.0
        otg.step(scale)
        state = otg.state_vector()
        state.append(rejected)
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)

    def _calc_command(self, context, output):
        x = context.get_discrete_state(self._state).value()
        output.SetFromVector(pack_pose(x[0:3], x[3:12], x[12]))

    def _calc_rates(self, context, output):
        x = context.get_discrete_state(self._state).value()
        output.SetFromVector(np.asarray(x[13:20]) / self._period)

    def _calc_status(self, context, output):
        x = context.get_discrete_state(self._state).value()
        output.SetFromVector([x[33], x[34], x[35], x[36], x[37]])
