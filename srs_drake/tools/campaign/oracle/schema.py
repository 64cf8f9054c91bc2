"""The oracle's row and the search's settings, in a module of their own because the
verdict writes the row, the store reads and resumes it, and oracle.json pins the settings
of every row in a folder."""

from __future__ import annotations

import dataclasses as dc
import math

ORACLE_COLUMNS = (
    "run",
    "speed_mps",
    "avoidable",
    "certified_min_clearance_m",
    "slack_s",
    "first_sight_s",
    "oracle_start_s",
    "reaction_range_entry_s",
    "baseline_contact_s",
    "first_sight_to_contact_s",
    "baseline_collided_with",
    "guess",
    "max_joint_speed_ratio",
    "max_acceleration_ratio",
    "solves",
    "error",
    "solve_s",
    "wall_s",
)
ORACLE_TEXT = frozenset(("baseline_collided_with", "guess", "error"))
ORACLE_TIMING = ("solve_s", "wall_s")


def empty_row(**values) -> dict:
    """A row before anything is known (numbers NaN, texts empty, no solves), with values
    set: the verdict fills it, and a draw whose worker died is recorded as one."""
    row = {k: math.nan for k in ORACLE_COLUMNS}
    row.update(error="", guess="", baseline_collided_with="", solves=0)
    row.update(values)
    return row


@dc.dataclass(frozen=True)
class OracleSettings:
    """The search's settings (fixed for a folder's rows)."""

    sample_period: float = 0.01  # s between clearance samples
    knot_spacing: float = 0.05  # s between the spline's knots, or wider:
    max_knots: int = 30  # at most this many intervals
    margin: float = 0.012  # m of clearance required at each sample, beyond the motion
    arm_point_speed: float = 1.0  # m/s: the arm's part of the motion between samples
    floor_margin: float = 0.01  # m above z = 0
    goal_clearance: float = 0.08  # m: the "clear" guess's distance from the path
    budget: float = 0.97  # velocity and acceleration bounds: this share of the limits
    limit_margin: float = 0.02  # rad inside the joint limits
    active_distance: float = 0.25  # m: pairs nearer than this at the guess are constrained
    after_arrival: float = 0.05  # s: the spline ends this long after the arrival
    min_horizon: float = 0.3  # s
    bisection_steps: int = 5
    bisection_guesses: int = 2  # the guesses tried at each bisection step (the last
    # success's first)
    major_iterations: int = 200
