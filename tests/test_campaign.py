"""The campaign machinery: config checks, the draws, Wilson intervals, and a tiny campaign
on a 2-worker local Dask cluster with a failing run, a resume and a reproduced row."""

import json
import math

import numpy as np
import pytest

from srs_drake.core.reaction import arm_threat_distance
from srs_drake.tools.campaign import (
    COLUMNS,
    TIMING_KEYS,
    CampaignError,
    format_cell,
    load_campaign,
    read_rows,
    resolve_campaign_path,
    run_campaign,
    run_one,
    sample_run,
    summarize,
    wilson_interval,
    write_report,
)


def _refuse(token):
    raise ValueError(f"{token} is not JSON")


TINY = """
description: "tiny"
runs: 3
seed: {seed}
methods: [rvg, none]
start_pose_spread: {spread}
task_amplitude: 0.02
task_speed: 0.1
speed: [0.8, 1.0]
approach_distance: 0.45
hold: 0.05
park: 0.15
after: 0.05
scenario:
  reaction: {{ attraction: 0.2 }}
  camera: {{ width: 160, height: 120, noise: true }}
"""


def tiny_config(tmp_path, seed=2, spread=0.6):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(seed=seed, spread=spread))
    return load_campaign(path)


def test_wilson_interval_known_values():
    # Wilson (1927) / Newcombe (1998) table values.
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and abs(hi - 0.27753) < 1e-5
    lo, hi = wilson_interval(5, 10)
    assert abs(lo - 0.23659) < 1e-5 and abs(hi - 0.76341) < 1e-5
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_wilson_bounds_solve_the_score_equation():
    # The bounds are the p with (k/n - p)^2 = z^2 p (1 - p) / n (the score test's limits).
    z = 1.959963984540054
    rng = np.random.default_rng(5)
    for _ in range(2000):
        n = int(rng.integers(1, 1000))
        k = int(rng.integers(0, n + 1))
        for p in wilson_interval(k, n):
            assert abs((k / n - p) ** 2 - z * z * p * (1 - p) / n) < 1e-12


def test_wilson_interval_contains_the_rate_and_narrows():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        n = int(rng.integers(1, 500))
        k = int(rng.integers(0, n + 1))
        lo, hi = wilson_interval(k, n)
        assert 0.0 <= lo <= k / n <= hi <= 1.0
        lo4, hi4 = wilson_interval(4 * k, 4 * n)
        assert hi4 - lo4 < hi - lo


def test_bad_campaign_files_name_the_key(tmp_path):
    cases = {
        "runs: 0\n": "'runs' must be >= 1",
        "methods: [rvg, magic]\n": "'methods' must be a non-empty list",
        "speed: [0.5, 0.1]\n": "'speed'",
        "colour: red\n": "unknown key 'colour'",
        "scenario: { reaction: { trigger: sometimes } }\n": "'reaction.trigger'",
        "scenario: { method: fast }\n": "'method' must be one of",
    }
    for text, expected in cases.items():
        path = tmp_path / "bad.yaml"
        path.write_text(text)
        with pytest.raises(CampaignError, match=expected.replace("[", r"\[")):
            load_campaign(path)
    with pytest.raises(CampaignError, match="no such campaign file"):
        load_campaign(tmp_path / "missing.yaml")


def test_shipped_campaigns_load():
    from srs_drake.assembly.methods import method_names

    config = load_campaign(resolve_campaign_path("campaign"))
    assert config.runs >= 200 and set(config.methods) == set(method_names())
    fast = load_campaign(resolve_campaign_path("campaign-fast"))
    assert fast.runs >= 200 and fast.speed == [0.5, 1.6] and fast.seed != config.seed
    assert set(fast.methods) == {
        "rvg",
        "rvg-event",
        "rvg-plus",
        "rvg-plus-event",
        "qp",
        "qp-vel",
        "tip-only",
        "none",
    }


def test_draws_are_reproducible_and_within_their_ranges():
    from srs_drake.tools.campaign import campaign_arm

    config = load_campaign(resolve_campaign_path("campaign"))
    arm = campaign_arm(config.scenario.arm)
    ok = 0
    for i in range(60):
        try:
            s, d = sample_run(config, i)
        except ValueError as e:
            assert "run" in str(e)
            continue
        ok += 1
        s2, d2 = sample_run(config, i)
        assert d == d2 and s.obstacle.waypoints == s2.obstacle.waypoints
        q0 = np.array(s.arm.q_task)
        assert arm.within_limits(q0)
        assert np.max(np.abs(q0 - np.array(config.scenario.arm.q_task))) <= config.start_pose_spread
        assert config.speed[0] <= d["speed_mps"] <= config.speed[1]
        w = np.array(s.obstacle.waypoints)
        start, target = w[0, 1:], w[2, 1:]
        assert abs(np.linalg.norm(start - target) - config.approach_distance) < 1e-9
        assert start[2] >= config.min_start_height
        assert np.allclose(target, [d["target_x"], d["target_y"], d["target_z"]])
        # The obstacle's path ends exactly on the arm's skeleton at the arrival time,
        # and the speed is the drawn one.
        assert abs((w[2, 0] - w[1, 0]) * d["speed_mps"] - config.approach_distance) < 1e-9
        assert np.isclose(w[-1, 1:], start).all()
    assert ok >= 55


def test_draw_target_lies_on_the_arm_where_it_will_be():
    from srs_drake.systems.task_pose_source import TaskPoseSource
    from srs_drake.tools.campaign import campaign_arm

    config = load_campaign(resolve_campaign_path("campaign"))
    arm = campaign_arm(config.scenario.arm)
    for i in range(20):
        try:
            s, d = sample_run(config, i)
        except ValueError:
            continue
        t_arrive = s.obstacle.waypoints[2][0]
        src = TaskPoseSource(arm, s.arm.q_task, s.task.waypoints)
        p, R, psi = src.pose(t_arrive)
        # The pose the arm follows at arrival, on the start pose's branch.
        q = arm.ik_nearest((R, p), psi, s.arm.q_task)
        assert arm_threat_distance(arm.points(q), np.array(s.obstacle.waypoints[2][1:])) < 1e-3


def _comparable(row):
    return {k: v for k, v in row.items() if k not in TIMING_KEYS}


def _same(a, b):
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), k
        else:
            assert x == y, (k, x, y)


@pytest.mark.slow
def test_tiny_campaign_on_dask_with_failure_resume_and_reproduction(tmp_path):
    config = tiny_config(tmp_path)
    # With +-0.6 rad of start-pose spread some draws are out of the joint limits: those
    # runs must fail (with their reason) without stopping the campaign.
    fails = []
    for i in range(config.runs):
        try:
            sample_run(config, i)
        except ValueError:
            fails.append(i)
    assert 0 < len(fails) < config.runs, "seed 2 should give a failing and a good draw"
    out = tmp_path / "sweep"

    first = run_campaign(config, out, workers=2, limit=4)
    assert first == {"computed": 4, "skipped": 0, "failed": first["failed"]}
    rows = read_rows(out / "results.csv")
    assert len(rows) == 4
    kept = (out / "results.csv").read_text()
    # An interruption in the middle of writing a row leaves a torn last line.
    with (out / "results.csv").open("a") as f:
        f.write("rvg,2,2,1,0.1 0.2")

    # Resume through an existing scheduler's address (how a campaign scales out).
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as cluster:
        second = run_campaign(config, out, scheduler=cluster.scheduler_address)
    assert second["computed"] == 2 and second["skipped"] == 4
    text = (out / "results.csv").read_text()
    assert text.startswith(kept)  # the finished rows are untouched
    rows = read_rows(out / "results.csv")
    assert len(rows) == 6 and len(text.strip().split("\n")) == 7
    assert {(r["run"], r["method"]) for r in rows} == {
        (i, m) for i in range(3) for m in ("rvg", "none")
    }
    for r in rows:
        if r["run"] in fails:
            assert "start pose" in r["error"] and math.isnan(r["min_clearance_m"])
        else:
            assert r["error"] == "", r["error"]
            assert r["all_finite"] and r["joint_limit_violations"] == 0 and r["ik_failures"] == 0
            assert math.isfinite(r["min_clearance_m"])
    third = run_campaign(config, out, workers=2)
    assert third["computed"] == 0 and third["skipped"] == 6
    # The folder belongs to this campaign: another configuration is refused.
    other = tiny_config(tmp_path, seed=3)
    with pytest.raises(CampaignError, match="another configuration.*seed"):
        run_campaign(other, out, workers=2)

    # Re-running one seed reproduces its row exactly (all but the wall clock).
    good = next(r for r in rows if r["method"] == "rvg" and not r["error"])
    again = run_one(config, good["run"], "rvg")
    assert [format_cell(again[k]) for k in COLUMNS if k not in TIMING_KEYS] == [
        format_cell(good[k]) for k in COLUMNS if k not in TIMING_KEYS
    ]

    table, summary = write_report(config, out)
    assert summary["rvg"]["runs"] == 3 and summary["rvg"]["failed"] == len(fails)
    for name in ("report.md", "summary.json", "collision_rate.png", "clearance.png"):
        assert (out / name).is_file()
    assert "Wilson" in table
    for name in ("summary.json", "campaign.json"):  # strict JSON with provenance
        data = json.loads((out / name).read_text(), parse_constant=_refuse)
        assert {"srs_drake", "drake", "git_commit", "scenario_sha256"} <= set(data["provenance"])

    # The report depends on the results, not on the order the workers finished them.
    report, summary_json = (out / "report.md").read_text(), (out / "summary.json").read_text()
    header, *lines = (out / "results.csv").read_text().strip().split("\n")
    (out / "results.csv").write_text("\n".join([header, *reversed(lines)]) + "\n")
    write_report(config, out)
    assert (out / "report.md").read_text() == report
    assert (out / "summary.json").read_text() == summary_json


def test_summary_counts_and_intervals():
    rows = []
    for i in range(10):
        rows.append(
            {
                "method": "rvg",
                "run": i,
                "error": "",
                "collided": i < 2,
                "min_clearance_m": 0.01 * (i - 2),
                "reaction_latency_s": 0.1,
                "joint_limit_violations": 0,
                "all_finite": True,
                "max_joint_speed_ratio": 0.5,
                "ik_failures": 0,
                "max_tip_position_deviation_m": 0.1,
                "return_time_s": 1.0,
            }
        )
    rows.append(dict(rows[0], run=10, error="ValueError: x", collided=math.nan))
    s = summarize(rows)["rvg"]
    assert s["runs"] == 11 and s["failed"] == 1 and s["collisions"] == 2
    assert s["collision_rate"] == 0.2
    assert s["collision_rate_ci95"] == list(wilson_interval(2, 10))
    assert s["min_clearance_min_m"] == -0.02


def test_depth_bands_and_task_cost_count_the_rows():
    from srs_drake.tools.campaign.statistics import summarize

    def row(run, clearance, dev, ret):
        return {
            "method": "rvg",
            "run": run,
            "error": "",
            "collided": clearance < 0.0,
            "min_clearance_m": clearance,
            "reaction_latency_s": 0.1,
            "joint_limit_violations": 0,
            "all_finite": True,
            "ik_failures": 0,
            "max_joint_speed_ratio": 0.5,
            "max_tip_position_deviation_m": dev,
            "return_time_s": ret,
        }

    rows = [
        row(0, 0.02, 0.1, 0.5),
        row(1, -0.005, 0.2, 1.5),
        row(2, -0.015, 0.3, float("inf")),
        row(3, -0.03, 0.4, float("nan")),
        row(4, -0.08, 0.5, 2.5),
    ]
    s = summarize(rows)["rvg"]
    assert s["collisions"] == 4
    assert [s[f"collisions_deeper_than_{b}cm"] for b in (1, 2, 5)] == [3, 2, 1]
    assert s["tip_deviation_median_m"] == 0.3 and s["tip_deviation_max_m"] == 0.5
    assert s["return_time_median_s"] == 1.5 and s["never_returned_runs"] == 1
