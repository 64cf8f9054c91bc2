"""VectorOtg: the corrected vOTG as a periodic (1 kHz) Drake system."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.pose import POSE_SIZE, RATES_SIZE
from srs_drake.core.pose_otg import (
    MOVING,
    REJECTED,
    SCALED_TICKS,
    STEP_P,
    STEP_PSI,
    PoseOtg,
    VotgConfig,
    vector_otg_tick,
)
from srs_drake.systems.callback_timing import timed


class VectorOtgStatus(NamedTuple):
    """The fields of VectorOtg's status port, in port order."""

    moving_position: float
    moving_orientation: float
    moving_arm_angle: float
    scaled_ticks: float  # ticks on which the speed governor slowed the command
    rejected_targets: float  # targets with NaN or a non-rotation, ignored


class VotgSettings:
    """The vOTG settings of a 1 kHz system (VectorOtg, CommandStream): its tick and its
    VotgConfig."""

    _period: float
    _config: VotgConfig

    @property
    def period(self) -> float:
        return self._period

    @property
    def config(self) -> VotgConfig:
        """The vOTG's settings."""
        return self._config


class VectorOtg(VotgSettings, LeafSystem):
    """Smooths the RVG's pose targets into a 1 kHz pose command (the corrected vOTG).

    Every period (1 ms by default) it reads the pose target x = (p_WT, R_WT, psi) and the
    joint-speed governor's speed scale (from AnalyticIk, which computes it from the step
    it emitted one tick earlier), and advances the three groups (tip position, tip
    orientation, arm angle; independent by default, or synchronised) by one corrected
    vOTG tick. A new target may arrive on any tick; the same target resent is a no-op. A
    target with NaN or a non-rotation is ignored (the previous one is kept) and counted.
    A speed scale of 0 (the IK holding: it could not solve the command) stops the command
    at rest on the last command the IK followed, from where it moves on to the target.
    All state lives in the context, in two discrete groups (the command, and the rest in
    core.pose_otg's layout), so contexts clone safely; a tick is one compiled call
    (core.pose_otg.vector_otg_tick) on them in place.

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
        # The generator's arrays are the initial state; its settings are this system's.
        otg = PoseOtg(p_WT0, R_WT0, psi0, self._config)
        self._settings = otg.settings
        self._command_group = self.DeclareDiscreteState(BasicVector(otg.command))
        # core.pose_otg's layout: step, target, moving, scaled ticks, rejected, last good.
        self._rest_group = self.DeclareDiscreteState(BasicVector(otg.rest))
        self._target = self.DeclareVectorInputPort("pose_target", POSE_SIZE)
        self._scale = self.DeclareVectorInputPort("speed_scale", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareStateOutputPort("pose_command", self._command_group)
        rest = {self.discrete_state_ticket(self._rest_group)}
        self.DeclareVectorOutputPort("pose_rates", RATES_SIZE, self._calc_rates, rest)
        self.DeclareVectorOutputPort(
            "status", len(VectorOtgStatus._fields), self._calc_status, rest
        )

    @classmethod
    def from_configuration(cls, arm, q0, config: VotgConfig | None = None) -> VectorOtg:
        """A VectorOtg starting at the tip pose and arm angle of configuration q0."""
        R, p = arm.tip_pose_matrix(q0)
        return cls(p, R, arm.arm_angle(q0), config)

    def _rest(self, context) -> np.ndarray:
        return context.get_discrete_state(self._rest_group).get_value()

    @timed
    def _update(self, context, discrete_state):
        # discrete_state starts as a copy of the context's: the tick runs on it in place.
        command = discrete_state.get_mutable_value(self._command_group)
        rest = discrete_state.get_mutable_value(self._rest_group)
        target = optional_input(self._target, context)
        has_target = target is not None  # not connected: the initial pose is kept
        scale = optional_input(self._scale, context)
        scale = 1.0 if scale is None else scale[0]
        target = target if has_target else command
        vector_otg_tick(command, rest, self._settings, target, has_target, scale, 1e-6)

    def _calc_rates(self, context, output):
        output.SetFromVector(self._rest(context)[STEP_P : STEP_PSI + 1] / self._period)

    def _calc_status(self, context, output):
        output.SetFromVector(votg_status(self._rest(context)))


def optional_input(port, context):
    """The value of an input port, or None when it is not connected (or fixed). Tried
    first, so that the 1 kHz systems pay one evaluation per tick and not HasValue too; an
    error from upstream is re-raised, not taken for an unconnected port."""
    try:
        return port.Eval(context)
    except RuntimeError:
        if port.HasValue(context):
            raise
        return None


def votg_status(rest) -> list[float]:
    """The status port's values (VectorOtgStatus) from core.pose_otg's rest of the state."""
    return [*rest[MOVING : MOVING + 3], rest[SCALED_TICKS], rest[REJECTED]]
