"""BarrierParams: the settings of srs-drake's path barrier (the scenario's `barrier`
section, method path-barrier), each with its default and its one validation. What they
mean in the tick is core.barrier_qp's docstring; the arm-angle plan's, systems.path_barrier's.
"""

import math
from dataclasses import dataclass

from srs_drake.core.checks import Parameters


@dataclass
class BarrierParams(Parameters):
    """The path barrier's settings (the scenario's `barrier` keys; method path-barrier)."""

    period: float = 0.002  # s: a QP every 2 ms (500 Hz)
    plan_period: float = 0.02  # s: the arm angle re-planned every 20 ms
    influence_distance: float = 0.5  # d_i (m): a row exists below it
    safety_distance: float = 0.09  # d_s (m): the boundary (a seen point's body beyond it)
    approach_gain: float = 4.0  # gamma (1/s): closing speed allowed per metre near d_s
    braking_share: float = 0.5  # the share of the box's acceleration a row may count on
    recovery_gain: float = 50.0  # kappa (1/s): how fast a row restores its speed bound
    horizon: float = 0.4  # s: how far ahead a point's path is predicted
    latency: float = 0.06  # s: perception latency added to the horizon
    obstacle_speed_max: float = 3.0  # m/s: the tracked speed is bounded by it
    # m/s: a path point the obstacle reaches only after tau counts escape_speed x tau
    # farther (the link has that long to get clear).
    escape_speed: float = 0.0
    # Rows against each perceived point itself too (its normal, its velocity in the
    # closing speed), beside its path's: away from where the obstacle is as well as out of
    # where it goes.
    point_rows: bool = True
    # m: how far the obstacle may reach behind the point a camera sees (the camera sees
    # its near side only): a link behind a perceived point along every camera's ray
    # through it counts as up to this much closer (0: the perceived distance).
    hidden_depth: float = 0.0
    task_gain: float = 4.0  # 1/s: tip velocity wanted = gain x pose error (saturated)
    task_damping: float = 20.0  # 1/s: tip acceleration = damping x velocity error
    null_gain: float = 2.0  # 1/s: joint velocity toward the planned configuration
    null_damping: float = 10.0  # 1/s
    velocity_cost: float = 0.01  # lambda (on |qdd|^2)
    null_cost: float = 0.05  # mu
    task_cost: float = 100.0  # w: the tip's task slack
    slack_cost: float = 1e4  # the obstacle rows' slack
    world_slack_cost: float = 1e6  # the floor and base rows' slack
    floor_height: float = 0.0  # m: the floor's top (the scene's floor is at z = 0)
    floor_margin: float = 0.02  # m: kept above it beyond the capsule radius
    joint_margin: float = 0.05  # rad: kept from each joint limit
    # The arm-angle plan: candidates every 2 pi / psi_candidates around the current arm
    # angle, each scored by its elbow's clearance of the predicted paths (capped at
    # clear_enough) less psi_cost per radian from the task's arm angle and
    # psi_change_cost per radian from the last plan. With free_return, a plan between the
    # last one and the task's arm angle (a return toward the task) pays no change cost and
    # no hysteresis, and the task's arm angle itself is a candidate: without it the change
    # cost, larger than psi_cost, held a swung elbow where it was for as long as any
    # obstacle was in view.
    psi_candidates: int = 36
    clear_enough: float = 0.15  # m
    psi_cost: float = 0.03  # m per rad from the task's arm angle
    psi_change_cost: float = 0.08  # m per rad from the last plan
    psi_hysteresis: float = 0.05  # m: a new plan must score this much better
    free_return: bool = True
    # The arm-angle plan solves the IK on the measured configuration's branch (the signs
    # of the shoulder, elbow and wrist). Near the shoulder's singularity (joint 2 near 0)
    # that sign flips with noise, and on the flipped branch the task pose needs joints 1
    # and 3 turned by about pi, often beyond their limits, so the plan finds no candidate
    # and gives up. With nearest_branch each candidate is solved with both shoulder signs
    # and the solution within the limits nearest the measured configuration is taken.
    nearest_branch: bool = False
    # s: how far ahead the arm-angle plan predicts the paths it scores (0: horizon, the
    # rows'): a plan that looks further swings the elbow before the rows need the tip.
    plan_horizon: float = 0.0
    # The late tier (late_share > 0): each obstacle row gets a twin with the braking
    # parabola of late_share (the last moment braking at that share of the box holds),
    # weighted at slack_cost, while the row itself (braking_share: giving way early)
    # weighs early_slack_cost and so trades against the tip's task.
    late_share: float = 0.0
    early_slack_cost: float = 300.0
    late_gain: float = 0.0  # 1/s: the late tier's gamma (0: approach_gain)
    late_safety_distance: float = 0.0  # m: the late tier's d_s (0: safety_distance)
    # The plan: "arm-angle" (the arm angle alone, scored by the elbow's clearance of the
    # predicted paths) or "escape" (core.escape_plan: tip offsets and arm angles, each
    # rolled out over escape_horizon against the obstacle's predicted motion).
    plan: str = "arm-angle"
    escape_horizon: float = 0.5  # s
    escape_step: float = 0.025  # s: the rollout's step
    escape_react: float = 0.05  # s: the rollout's clearance counts from then on
    escape_offset: float = 0.15  # m: the tip offsets' length
    escape_psi_candidates: int = 12  # arm angles every 2 pi / this around the task's
    escape_gain: float = 200.0  # kp (1/s^2) of the rollout and of the pull while escaping
    escape_damping: float = 30.0  # kd (1/s)
    offset_cost: float = 0.1  # m of clearance per m of tip offset
    escape_weight: float = 4.0  # the weight of a rollout's clearance shortfall
    # The rollout tests the tracked velocity and this multiple of it (bounded by
    # obstacle_speed_max): a filtered velocity lags a new track's.
    escape_speed_scale: float = 2.0
    escape_young: float = 0.1  # s: how long after first sight the scaled speed is tested
    escape_discount: float = 0.0  # s: a rollout's shortfall at t weighs exp(-t / it); 0: 1
    # s: a new goal is kept this long unless its rollout collides where another's does not
    escape_dwell: float = 0.0
    # While escaping, the tip's speed bound toward the goal's pose: this times the task's
    escape_tip_speed: float = 1.0
    # a_max (rad/s^2) per joint; 0: the arm's acceleration limits (the budget every
    # method obeys).
    acceleration: float = 0.0

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""
        positive = (
            "period",
            "plan_period",
            "influence_distance",
            "approach_gain",
            "recovery_gain",
            "obstacle_speed_max",
            "horizon",
            "task_gain",
            "task_damping",
            "null_damping",
            "task_cost",
            "slack_cost",
            "world_slack_cost",
            "clear_enough",
            "escape_horizon",
            "escape_step",
            "escape_gain",
            "escape_damping",
            "escape_speed_scale",
            "escape_weight",
            "escape_tip_speed",
            "early_slack_cost",
        )
        for name in positive:
            value = getattr(self, name)
            self.require(math.isfinite(value) and value > 0.0, name, "must be > 0")
        for name in (
            "safety_distance",
            "latency",
            "null_gain",
            "velocity_cost",
            "null_cost",
            "floor_margin",
            "joint_margin",
            "escape_speed",
            "psi_cost",
            "psi_change_cost",
            "psi_hysteresis",
            "acceleration",
            "escape_react",
            "escape_offset",
            "offset_cost",
            "escape_young",
            "escape_discount",
            "escape_dwell",
            "hidden_depth",
            "plan_horizon",
            "late_gain",
            "late_safety_distance",
        ):
            value = getattr(self, name)
            self.require(math.isfinite(value) and value >= 0.0, name, "must be >= 0")
        self.require(math.isfinite(self.floor_height), "floor_height", "must be finite")
        self.require(0.0 < self.braking_share <= 1.0, "braking_share", "must be in (0, 1]")
        self.require(0.0 <= self.late_share <= 1.0, "late_share", "must be in [0, 1]")
        self.require(
            self.safety_distance < self.influence_distance,
            "safety_distance",
            "must be below influence_distance",
        )
        self.require(self.psi_candidates >= 2, "psi_candidates", "must be >= 2")
        self.require(self.escape_psi_candidates >= 2, "escape_psi_candidates", "must be >= 2")
        self.require(self.plan in ("arm-angle", "escape"), "plan", "must be arm-angle or escape")
