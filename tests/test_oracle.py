"""The oracle (srs-drake oracle): certified avoidable draws, impossible ones refused,
certificates re-simulated, the report's split and the command line's bad input."""

import copy
import dataclasses as dc
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from srs_drake.core.obstacle_path import ObstacleSpec
from srs_drake.tools.campaign import load_campaign, resolve_campaign_path
from srs_drake.tools.campaign.oracle import (
    GUESSES,
    ORACLE_COLUMNS,
    Draw,
    OracleSettings,
    Planner,
    certify,
    draw_verdict,
    folder_campaign,
)
from srs_drake.tools.campaign.oracle_report import cause, oracle_section
from srs_drake.tools.campaign.sampling import campaign_arm, skeleton_point

REPO = Path(__file__).resolve().parent.parent
FRACTION = 0.45  # the forearm, near the elbow


def hand_made_draw(speed: float, gap: float, hold: float) -> Draw:
    """The shipped arm holding its task pose; a sphere starts `gap` m from the arm's
    surface on the camera's side of the forearm (always in view), waits `hold` s, moves
    at `speed` to the forearm's axis, parks 0.3 s and leaves."""
    config = load_campaign(resolve_campaign_path("heldout-slow"))
    s = copy.deepcopy(config.scenario)
    arm = campaign_arm(s.arm)
    q = np.asarray(s.arm.q_task, float)
    target = skeleton_point(arm.points(q), FRACTION)
    u = np.asarray(s.camera.position, float) - target
    u /= np.linalg.norm(u)
    radius = 0.05
    start = target + (0.065 + radius + gap) * u  # the forearm's radius is 0.065 m
    L = float(np.linalg.norm(start - target))
    t_arrive = hold + L / speed
    t_leave = t_arrive + 0.3
    wp = [[0.0, *start], [hold, *start], [t_arrive, *target], [t_leave, *target]]
    wp.append([t_leave + L / speed, *start])
    s.obstacle = ObstacleSpec(shape="sphere", radius=radius, waypoints=wp)
    s.obstacles = []
    s.task.waypoints = []
    s.duration = t_leave + 0.2
    s.name = "hand-made"
    return Draw(s, FRACTION, speed)


QUICK = OracleSettings(bisection_steps=1)


@pytest.mark.slow
def test_an_obstacle_much_slower_than_the_arm_is_certified_avoidable():
    draw = hand_made_draw(speed=0.12, gap=0.25, hold=0.1)
    row = draw_verdict(lambda: draw, QUICK)
    assert row["error"] == ""
    assert row["baseline_collided_with"] == "obstacle"  # doing nothing collides
    assert math.isfinite(row["first_sight_s"])
    assert row["avoidable"] is True
    assert row["certified_min_clearance_m"] > 0.0
    # The re-simulated certificate stays within the budget (planned at 97 % of it).
    assert row["max_joint_speed_ratio"] <= 1.0
    assert row["max_acceleration_ratio"] <= 1.02
    assert row["slack_s"] >= 0.0
    assert row["oracle_start_s"] == pytest.approx(
        row["first_sight_s"] + draw.scenario.camera.period
    )


@pytest.mark.slow
def test_an_obstacle_that_arrives_within_a_camera_frame_of_first_sight_is_not():
    draw = hand_made_draw(speed=2.0, gap=0.04, hold=0.001)
    row = draw_verdict(lambda: draw, QUICK)
    assert row["error"] == ""
    assert math.isfinite(row["first_sight_s"])  # it was seen, then it was too late
    assert row["baseline_contact_s"] < row["oracle_start_s"]
    assert row["avoidable"] is False
    assert math.isnan(row["certified_min_clearance_m"])


class StayStill(Planner):
    """A planner whose "trajectory" holds the arm where it is: on a draw that collides
    when nothing reacts, its re-simulation touches the obstacle."""

    def goal(self, guess, q0, t0):
        return q0

    def solve(self, t0, q0, v0, q_goal):
        from pydrake.math import BsplineBasis
        from pydrake.trajectories import BsplineTrajectory

        basis = BsplineBasis(4, 6, initial_parameter_value=t0, final_parameter_value=t0 + 0.5)
        traj = BsplineTrajectory(basis, [q0.reshape(7, 1)] * 6)
        return traj


@pytest.mark.slow
def test_a_certificate_whose_re_simulation_touches_the_obstacle_is_rejected():
    draw = hand_made_draw(speed=0.12, gap=0.25, hold=0.1)
    row = draw_verdict(lambda: draw, QUICK, planner=StayStill)
    assert row["error"] == ""
    assert row["solves"] == len(GUESSES)
    assert row["avoidable"] is False
    # And the re-simulation itself says why: the held arm meets the obstacle.
    t0 = row["oracle_start_s"]
    _, q0, v0 = draw.state_at(t0)
    traj = StayStill(draw, QUICK).solve(t0, q0, v0, q0)
    series, _ = certify(draw, t0, np.r_[q0, v0], traj)
    assert series[0].min() < 0.0


def _row(**kw):
    base = {
        "collided_with": "obstacle",
        "ik_failures": 0,
        "reaction_latency_s": 0.05,
        "max_commanded_acceleration_ratio": 0.5,
        "max_joint_speed_ratio": 0.5,
    }
    return dict(base, **kw)


VERDICT = {"reaction_range_entry_s": 0.5, "oracle_start_s": 0.3, "slack_s": 0.3}


@pytest.mark.parametrize(
    "row, expected",
    [
        (_row(collided_with="floor"), "floor or self"),
        (_row(ik_failures=3), "IK hold"),
        (_row(reaction_latency_s=math.inf), "lost obstacle"),
        (_row(reaction_latency_s=0.2), "seen late"),  # 0.5 + 0.2 > 0.3 + 0.3
        (_row(max_commanded_acceleration_ratio=1.0), "budget bound"),
        (_row(), "wrong direction"),
        (_row(reaction_latency_s=math.nan), "wrong direction"),  # a QP method
    ],
)
def test_cause_classes(row, expected):
    assert cause(row, VERDICT) == expected


def test_the_report_splits_collisions_by_the_verdicts():
    config = load_campaign(resolve_campaign_path("heldout-fast"))
    verdict = {k: math.nan for k in ORACLE_COLUMNS}
    verdict.update(error="", guess="", baseline_collided_with="obstacle", **VERDICT)
    oracle = {
        0: dict(verdict, run=0, avoidable=True, speed_mps=0.6),
        1: dict(verdict, run=1, avoidable=False, speed_mps=1.5),
        2: dict(verdict, run=2, avoidable=True, speed_mps=1.5),
    }
    rows = [
        _row(method="rvg", run=0, error="", collided=True),
        _row(method="rvg", run=1, error="", collided=True),
        _row(method="rvg", run=2, error="", collided=False, collided_with=""),
    ]
    text, summary = oracle_section(config, rows, ["rvg"], oracle, {})
    m = summary["methods"]["rvg"]
    assert (m["avoidable_draws"], m["collisions_on_avoidable"]) == (2, 1)
    assert (m["not_shown_avoidable_draws"], m["collisions_on_not_shown_avoidable"]) == (1, 1)
    assert m["causes"]["wrong direction"] == 1 and m["collided_avoidable_runs"] == [0]
    assert summary["avoidable"] == 2 and "| all | 3 | 2/3 (67 %) | 3 |" in text


def test_a_folder_of_another_campaign_is_refused(tmp_path):
    from srs_drake.tools.campaign import CampaignError

    folder = tmp_path / "heldout-fast"
    folder.mkdir()
    meta = json.loads((REPO / "diagrams" / "heldout-fast" / "campaign.json").read_text())
    meta["seed"] = 1
    (folder / "campaign.json").write_text(json.dumps(meta))
    with pytest.raises(CampaignError, match="differs in seed"):
        folder_campaign(folder)
    shutil.copy(REPO / "diagrams" / "heldout-fast" / "campaign.json", folder)
    assert folder_campaign(folder).seed == 5102
    with pytest.raises(CampaignError, match="no campaign.json"):
        folder_campaign(tmp_path)


def test_the_command_line_names_a_bad_folder(tmp_path, capsys):
    from srs_drake.tools.cli import main

    assert main(["oracle", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere" in err[0] and "campaign.json" in err[0]


def test_oracle_settings_are_recorded_and_a_resume_with_others_refused(tmp_path):
    from srs_drake.tools.campaign import CampaignError
    from srs_drake.tools.campaign.oracle.store import _check_settings

    config = load_campaign(resolve_campaign_path("heldout-fast"))
    _check_settings(tmp_path, OracleSettings(), config)
    _check_settings(tmp_path, OracleSettings(), config)  # the same: fine
    with pytest.raises(CampaignError, match="margin"):
        _check_settings(tmp_path, dc.replace(OracleSettings(), margin=0.02), config)


def _human_reach_draw() -> Draw:
    from srs_drake.assembly.scenario import load_scenario, resolve_scenarios_path

    s = load_scenario("human-reach", resolve_scenarios_path("beyond"))
    return Draw(s, 0.33, s.obstacle.human_arm.peak_speed())


def test_a_persons_arm_is_covered_by_the_plans_spheres():
    """The plan sees each capsule of a person's arm as spheres along its axis: every
    point of each capsule, at any time of the reach, lies in one of them, and no sphere
    reaches more than 0.12 r beyond its capsule."""
    from srs_drake.core.geometry import segment_distances

    d = _human_reach_draw()
    assert d.capsules and len(d.bodies) == 3 and len(d.boxes) == 1
    rng = np.random.default_rng(21)
    for t in rng.uniform(0.0, d.duration, 200):
        C = d.centers([t])[0]
        for body in d.bodies:
            R, p = body.pose(t)
            a = p - 0.5 * body.length * R[:, 2]
            b = p + 0.5 * body.length * R[:, 2]
            # random points inside the capsule
            s = rng.uniform(0.0, 1.0, 50)
            v = rng.normal(size=(50, 3))
            v *= (body.radius * rng.uniform(0.0, 1.0, 50) ** (1 / 3) / np.linalg.norm(v, axis=1))[
                :, None
            ]
            points = a + s[:, None] * (b - a) + v
            inside = (np.linalg.norm(points[:, None] - C[None], axis=2) - d.radii[None]).min(axis=1)
            assert np.all(inside <= 1e-12)
        # each sphere within its body inflated by 0.12 r (the nearest body's)
        for j, c in enumerate(C):
            reach = min(
                float(
                    segment_distances(
                        body.pose(t)[1] - 0.5 * body.length * body.pose(t)[0][:, 2],
                        body.pose(t)[1] + 0.5 * body.length * body.pose(t)[0][:, 2],
                        c[None],
                    )[0]
                )
                + d.radii[j]
                - body.radius * 1.12
                for body in d.bodies
            )
            assert reach <= 1e-9


@pytest.mark.slow
def test_a_persons_reach_beside_a_table_is_certified_avoidable():
    """The human-reach scenario (a person's arm reaching for the elbow, a table at the
    arm's side): the baseline is hit by the person; the oracle certifies a trajectory
    that keeps off the person's three capsules, the floor, the arm itself and the table,
    judged by the clearance monitor's exact capsule distances."""
    row = draw_verdict(_human_reach_draw, OracleSettings(bisection_steps=1))
    assert row["error"] == "" and row["baseline_collided_with"] == "obstacle"
    assert row["avoidable"] and row["certified_min_clearance_m"] > 0.0
    assert row["max_acceleration_ratio"] <= 1.02 and row["max_joint_speed_ratio"] <= 1.02


@pytest.mark.parametrize("arm", ["shipped", "iiwa"])
def test_the_planners_clearances_measured_only_where_needed_are_the_same_numbers(arm):
    """values() with a mask measures only the entries it marks, each exactly as the full
    evaluation does (the columns: every sphere against every moving shape from
    shape_clearances, then the floor heights); jacobian() gives the same values and
    gradients that central differences confirm on 200 random configurations."""
    from srs_drake.plant.arm_contact import shape_heights

    if arm == "shipped":  # spheres, cylinders and capsules
        d = hand_made_draw(0.3, 0.1, 0.2).observe()
    else:  # the iiwa 14's meshes: convex hulls
        from srs_drake.tools.campaign.oracle.draw import observation_diagram

        d = Draw.of_campaign(load_campaign(resolve_campaign_path("heldout-iiwa")), 1)
        built = observation_diagram(d.scenario)
        d.arm, d.geometry = built.arm, built.geometry
        assert d.geometry.has_hulls
    p = Planner(d, QUICK)
    g = d.geometry
    rng = np.random.default_rng(33)
    N = 200
    Q = np.asarray(d.scenario.arm.q_task) + rng.normal(scale=0.6, size=(N, 7))
    C = d.centers(rng.uniform(0.0, d.duration, N)).reshape(N, -1)
    C += rng.normal(scale=0.2, size=C.shape)
    margins = rng.uniform(0.0, 0.05, N)
    full = p.values(Q, C, margins)
    assert full.shape == (N, p.n_columns) and np.all(np.isfinite(full))
    spheres = C.reshape(N, len(d.radii), 3)
    expected = [
        g.shape_clearances(Q, spheres[:, j], float(r))[:, p.moving] - margins[:, None]
        for j, r in enumerate(d.radii)
    ]
    expected.append(shape_heights(g, Q) - QUICK.floor_margin)
    assert np.allclose(full, np.hstack(expected), rtol=0.0, atol=1e-12)
    need = rng.uniform(size=full.shape) < 0.2
    part = p.values(Q, C, margins, need)
    assert np.array_equal(part[need], full[need]) and np.all(np.isinf(part[~need]))
    f, J = p.jacobian(Q, C, margins)
    assert np.array_equal(f, full)
    fp, Jp = p.jacobian(Q, C, margins, need)
    assert np.array_equal(fp[need], f[need]) and np.array_equal(Jp[need], J[need])
    # The exact gradients (the closest and the lowest points' motion under each joint)
    # against central differences, wherever the one-sided slopes agree (no kink).
    h = 1e-6
    for i in range(7):
        step = np.zeros(7)
        step[i] = h
        ahead = (p.values(Q + step, C, margins) - full) / h
        behind = (full - p.values(Q - step, C, margins)) / h
        smooth = np.abs(ahead - behind) < 1e-3
        assert smooth.mean() > 0.99
        central = 0.5 * (ahead + behind)
        np.testing.assert_allclose(J[..., i][smooth], central[smooth], rtol=0.0, atol=1e-6)


def test_a_persons_reaches_are_banded_by_the_fingertips_drawn_speed():
    """The speed bands of a human-reach campaign span its peak-speed range (0.5-1.5 m/s),
    not the sphere's approach speeds, in the oracle's table and in the breakdown."""
    config = load_campaign(resolve_campaign_path("heldout-human"))
    lo, hi = config.human.peak_speed
    assert config.speed_band_edges()[0] == lo and config.speed_band_edges()[-1] == hi
    rng = np.random.default_rng(35)
    speeds = rng.uniform(lo, hi, 3000)
    bands = np.array([config.speed_band(v) for v in speeds])
    expected = np.clip(((speeds - lo) / (hi - lo) * 3).astype(int), 0, 2)
    assert np.array_equal(bands, expected)
    assert config.speed_band(lo - 1.0) == 0 and config.speed_band(hi + 1.0) == 2
    sphere = load_campaign(resolve_campaign_path("heldout-fast"))
    assert sphere.speed_band_edges()[::3] == list(sphere.speed)
    verdict = {k: math.nan for k in ORACLE_COLUMNS}
    verdict.update(error="", guess="", baseline_collided_with="obstacle", **VERDICT)
    oracle = {
        i: dict(verdict, run=i, avoidable=True, speed_mps=v) for i, v in enumerate((0.6, 1.0, 1.4))
    }
    rows = [_row(method="rvg", run=i, error="", collided=True) for i in oracle]
    text, summary = oracle_section(config, rows, ["rvg"], oracle, {})
    assert [summary["bands"][n]["draws"] for n in config.speed_band_names()] == [1, 1, 1]
    assert "0.50-0.83 m/s" in text
