"""The oracle: what is avoidable at all in a campaign's draw, within the arm's budget.

For one draw (a campaign run, the same for every method) the oracle knows the obstacle's
whole path. It first watches the draw through the project's own perception: the arm
follows the task as with no method (the "none" rows), the camera renders, and the shared
front end (the near self-filter, as every method but the paper's rvg) extracts; first
sight is the capture time of the first frame in which the extractor reports the
obstacle. No camera-based method can react before that frame has arrived, so the oracle
starts one camera period later, at t0, from the arm's state in that same run (the plant
state at the next 1 ms step).

From t0 it searches a joint trajectory that keeps a positive clearance between the
obstacle's surface and the arm's collision geometry, and between the floor (z = 0) and
the arm, until the draw ends, within the arm's joint position, velocity and acceleration
limits; the task is ignored (the oracle bounds what is avoidable at all, not what is
avoidable while holding the tip pose). The search is Drake's
KinematicTrajectoryOptimization: a clamped cubic B-spline of fixed duration (t0 until
just after the obstacle reaches its target, then held), knots every `knot_spacing`
seconds, the state at t0 as the spline's start, rest at its end, velocity bounds on the
derivative's control points (so they hold everywhere), acceleration bounds, position
limits, and one clearance constraint per sample time (every `sample_period`) and
collision shape (a minimum over shapes is not smooth), with a margin for the motion
between samples; the held end configuration is constrained against every obstacle
position after the spline ends. The clearances' and floor heights' gradients in q are
exact (the closest or lowest point's motion under each joint; the declared boxes' by
central differences), chained through the B-spline's basis. Only the (sample, shape)
pairs near the current solution are constrained (and measured), and a solution that
violates a pair left out is solved again with it (an active set). SNOPT solves it from
several first guesses, each a smooth move within the budget to a configuration: the
nearest one that stays `goal_clearance` from the obstacle's remaining path ("clear"),
the threatened point moved along the obstacle's normal ("normal"), the arm angle swung
by 1 rad either way at the same tip pose ("psi+", "psi-"), the threatened point moved
along the obstacle's motion ("retreat"), and the arm angle swung by 2 rad ("psi+2",
"psi-2").

A trajectory found is a certificate only after re-simulation: the plant started from the
state at t0, the impedance controller tracking the spline (desired state and
acceleration), the same obstacle path, and the clearance to the obstacle, the floor and
the arm's own links (the metrics' SelfContact, the pairs that touch by design excepted)
positive at every step until the draw ends, with the baseline's clearance positive before
t0. A draw without one is "not shown avoidable" (never "unavoidable": the search is
local). A draw whose baseline never touches anything is avoidable by doing nothing.

The slack of an avoidable draw is the largest extra reaction delay (beyond t0) for which
a certificate is still found: the arm follows the task for that long first, bisected
between 0 and the baseline's contact (`bisection_steps` halvings), with the guesses of
the last success first.

A row (ORACLE_COLUMNS) also reports the certificate's peak joint speed and acceleration
over the limits as measured in its re-simulation (the plan keeps `budget` of them), the
guess that succeeded, and how many solves it took.

`oracle_row(config, i)` computes one draw's row (recomputable exactly, but for the
timing columns); `run_oracle(config, folder)` writes oracle.csv beside the campaign's
results.csv on Dask, resuming from the rows there.

The package, by responsibility: schema (the row's columns and the search's settings),
draw (the draw and the observation diagram), planner (the trajectory search and its first
guesses), certificate (the certificate diagram and its re-simulation), verdict (one
draw's row and the slack's bisection), store (the folder, oracle.json and Dask).
"""

from srs_drake.tools.campaign.oracle.certificate import certificate_diagram, certify
from srs_drake.tools.campaign.oracle.draw import (
    Draw,
    contact_series,
    observation_diagram,
    observation_method,
)
from srs_drake.tools.campaign.oracle.planner import GUESSES, PSI_SWINGS, Planner
from srs_drake.tools.campaign.oracle.schema import (
    ORACLE_COLUMNS,
    ORACLE_TEXT,
    ORACLE_TIMING,
    OracleSettings,
    empty_row,
)
from srs_drake.tools.campaign.oracle.store import folder_campaign, read_oracle, run_oracle
from srs_drake.tools.campaign.oracle.verdict import draw_verdict, oracle_row

__all__ = [
    "GUESSES",
    "ORACLE_COLUMNS",
    "ORACLE_TEXT",
    "ORACLE_TIMING",
    "PSI_SWINGS",
    "Draw",
    "OracleSettings",
    "Planner",
    "certificate_diagram",
    "certify",
    "contact_series",
    "draw_verdict",
    "empty_row",
    "folder_campaign",
    "observation_diagram",
    "observation_method",
    "oracle_row",
    "read_oracle",
    "run_oracle",
]
