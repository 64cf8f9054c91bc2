"""The settings of the methods srs-drake compares the RVG with: the stop-only baseline
(StopOnlyConfig and its proximity scale, run by systems.proximity_speed_scale) and the QP
peer (QpParams, run by systems.qp_controller). The scenario's `stop_only` and `qp`
sections."""

import math
from dataclasses import dataclass

from srs_drake.core.checks import Parameters


@dataclass
class StopOnlyConfig(Parameters):
    """The stop-only baseline: scale = exp(k (d - d_thr)) for d < d_thr, k = ln(1 /
    scale_at_contact) / d_thr, 0 at d <= 0, where d is the perceived distance between the
    arm and the nearest obstacle point. The scenario's `stop_only` section."""

    d_thr: float = 0.25  # distance below which the speed is scaled (m)
    scale_at_contact: float = 0.001  # the scale as d reaches 0

    def validate(self) -> None:
        """ParameterError naming the field out of range."""
        self.require(self.d_thr > 0.0, "d_thr", f"must be > 0, got {self.d_thr}")
        ok = 0.0 < self.scale_at_contact < 1.0
        self.require(ok, "scale_at_contact", "must be in (0, 1)")


def proximity_scale(d: float, d_thr: float, scale_at_contact: float = 1e-3) -> float:
    """exp(k (d - d_thr)) for 0 < d < d_thr with k = ln(1 / scale_at_contact) / d_thr
    (scale_at_contact at d = 0, 1 at d_thr, the shape of MoveIt Servo's collision
    scaling); 1 beyond d_thr, 0 at d <= 0 and for a NaN distance."""
    if not d > 0.0:  # also NaN
        return 0.0
    if d >= d_thr:
        return 1.0
    k = math.log(1.0 / scale_at_contact) / d_thr
    return math.exp(k * (d - d_thr))


@dataclass
class QpParams(Parameters):
    """The QP peer's settings (the scenario's `qp` keys)."""

    period: float = 0.01  # s: a QP every 10 ms (100 Hz)
    influence_distance: float = 0.3  # d_i (m), NEO
    safety_distance: float = 0.05  # d_s (m), NEO
    damper_gain: float = 1.0  # xi (m/s), NEO
    joint_influence: float = 0.9  # rho_i (rad)
    joint_safety: float = 0.05  # rho_s (rad)
    joint_gain: float = 1.0  # eta (rad/s)
    task_gain: float = 2.0  # 1/s: nu = gain x pose error
    velocity_cost: float = 0.01  # lambda
    null_gain: float = 1.0  # 1/s: qdot_ref = null_gain (q_ref - q)
    null_cost: float = 0.1  # mu
    slack_cost: float = 100.0  # w
    # Cost of relaxing the obstacle dampers when they cannot all hold (NEO softened
    # rather than braking); large, so that they yield only as far as they must.
    damper_slack_cost: float = 1e3
    # a_max (rad/s^2) per joint; 0: the arm's acceleration limits (the budget every
    # method obeys).
    acceleration: float = 0.0
    # Damper rows against the floor (the lowest point of each segment) and the arm's base
    # column (the forearm and the hand), as the path barrier has: the known world
    # (core.known_world). Off: NEO as published and as the recorded campaigns ran it. A
    # scenario's declared boxes get rows either way.
    known_world: bool = False

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""
        for name in ("period", "influence_distance", "damper_gain", "joint_influence"):
            self.require(getattr(self, name) > 0.0, name, "must be > 0")
        for name in ("task_gain", "velocity_cost", "slack_cost", "damper_slack_cost"):
            self.require(getattr(self, name) > 0.0, name, "must be > 0")
        a = self.acceleration
        self.require(math.isfinite(a) and a >= 0.0, "acceleration", "must be >= 0 (0: the arm's)")
        for name in ("safety_distance", "joint_safety", "null_gain", "null_cost"):
            self.require(getattr(self, name) >= 0.0, name, "must be >= 0")
        self.require(
            self.safety_distance < self.influence_distance,
            "safety_distance",
            "must be below influence_distance",
        )
        self.require(
            self.joint_safety < self.joint_influence,
            "joint_safety",
            "must be below joint_influence",
        )
