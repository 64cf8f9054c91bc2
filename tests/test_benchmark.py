"""The benchmark's parts: the floor and self contact of a run, the exact McNemar test,
per-method campaign settings, and the tuning file and objective."""

import math

import numpy as np
import pytest

from srs_drake.assembly.diagram import build_diagram
from srs_drake.assembly.scenario import load_scenario
from srs_drake.plant.arm_contact import SelfContact, floor_clearance
from srs_drake.tools.campaign.config import CampaignError, load_campaign, resolve_campaign_path
from srs_drake.tools.campaign.statistics import mcnemar
from srs_drake.tools.campaign.tuning import _score, load_tuning, tuning_draws


@pytest.fixture(scope="module")
def built():
    return build_diagram(load_scenario("elbow"))


def _surface(shape, n=400):
    """Points on a shape's surface in its own frame (a dense sample)."""
    if shape.kind == "polytope":
        return shape.polytope.vertices
    k = np.arange(n) + 0.5
    phi, theta = np.arccos(1 - 2 * k / n), np.pi * (1 + 5**0.5) * k
    u = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    if shape.kind == "sphere":
        return shape.dims[0] * u
    r, L = shape.dims
    if shape.kind == "capsule":
        return r * u + np.where(u[:, 2:] >= 0, 0.5 * L, -0.5 * L) * np.array([0, 0, 1.0])
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rim = np.stack([r * np.cos(a), r * np.sin(a), np.zeros(n)], 1)
    return np.concatenate([rim + [0, 0, 0.5 * L], rim - [0, 0, 0.5 * L]])


def test_floor_clearance_is_the_lowest_point_of_the_moving_shapes(built):
    """Against a dense sample of every shape's surface, 300 random configurations (fixed
    seed): never above the sampled lowest point, and within 2 mm of it."""
    g, arm = built.geometry, built.arm
    rng = np.random.default_rng(3)
    Q = rng.uniform(np.maximum(arm.q_lower, -np.pi), np.minimum(arm.q_upper, np.pi), (300, 7))
    ours = floor_clearance(g, Q)
    T = g.joint_transforms(Q)
    sampled = np.full(len(Q), np.inf)
    for moved_by, shape, X0 in g.shapes:
        if moved_by < 2:
            continue
        p = _surface(shape)
        X = T[:, moved_by] @ X0
        z = np.einsum("nj,mj->nm", X[:, 2, :3], p) + X[:, 2, 3][:, None]
        sampled = np.minimum(sampled, z.min(axis=1))
    assert np.all(ours <= sampled + 1e-9)
    assert np.all(sampled - ours < 2e-3)
    assert (ours < 0).any() and (ours > 0).any()  # both kinds of configuration occur


def test_self_contact_ignores_the_spherical_wrist_and_sees_the_arm_fold(built):
    """At the task configuration nothing touches; the wrist's shells (links at most two
    joints apart) never count; some random configurations fold the arm onto itself."""
    q_task = np.asarray(built.scenario.arm.q_task)
    contact = SelfContact(built.model, q_task)
    assert contact.min_distance(q_task[None])[0] > 0.0
    rng = np.random.default_rng(5)
    arm = built.arm
    Q = rng.uniform(np.maximum(arm.q_lower, -np.pi), np.minimum(arm.q_upper, np.pi), (400, 7))
    d = contact.min_distance(Q)
    hits = np.flatnonzero(d < 0.0)
    assert 0 < hits.size < 400 * 0.5, hits.size
    # Only the spherical wrist moving (joints 5-7): its shells never count.
    wrist = np.tile(q_task, (200, 1))
    wrist[:, 4:] = Q[:200, 4:]
    assert contact.min_distance(wrist).min() >= 0.0


def test_exact_mcnemar():
    assert mcnemar(0, 0) == 1.0
    assert mcnemar(5, 5) == 1.0
    assert mcnemar(0, 6) == pytest.approx(2 * 0.5**6)
    # The two-sided binomial tail: 1 vs 9 of 10 discordant pairs.
    assert mcnemar(1, 9) == pytest.approx(2 * (1 + 10) / 2**10)
    assert mcnemar(9, 1) == mcnemar(1, 9)


def test_method_settings_apply_to_their_method_alone_and_are_checked(tmp_path):
    from srs_drake.tools.campaign.runner import run_one  # noqa: F401 (importable)
    from srs_drake.tools.campaign.sampling import sample_run

    base = resolve_campaign_path("tuning-draws").read_text()
    good = tmp_path / "good.yaml"
    good.write_text(base + 'method_settings:\n  qp-vel: ["qp.influence_distance=0.6"]\n')
    config = load_campaign(good)
    assert config.method_settings == {"qp-vel": ["qp.influence_distance=0.6"]}
    scenario, _ = sample_run(config, 0)
    assert scenario.qp.influence_distance == 0.3  # the base scenario is untouched
    for extra, key in (
        ('method_settings:\n  rvg: ["reaction.rho=0.3"]\n', "method_settings.rvg"),
        ('method_settings:\n  qp-vel: ["qp.influence_distance=-1"]\n', "influence_distance"),
    ):
        bad = tmp_path / "bad.yaml"
        bad.write_text(base + extra)
        with pytest.raises(CampaignError, match=key):
            load_campaign(bad)


def test_the_tuning_file_and_its_objective(tmp_path):
    t = load_tuning(resolve_campaign_path("tuning"))
    assert set(t.methods) == {"rvg-plus", "qp-vel"} and t.trials * t.draws >= 100
    campaign = load_campaign(t.campaign)
    assert campaign.seed not in (2026, 2027)  # not a design campaign's seed
    for name in ("heldout-slow", "heldout-fast", "heldout-iiwa"):
        path = resolve_campaign_path(name)
        if path.is_file():
            assert load_campaign(path).seed != campaign.seed
    draws = tuning_draws(campaign, 5)
    assert len(draws) == 5 and draws == sorted(draws)
    rows = [
        {"error": "", "collided": True, "max_tip_position_deviation_m": 0.2},
        {"error": "", "collided": False, "max_tip_position_deviation_m": 0.4},
        {"error": "boom", "collided": math.nan, "max_tip_position_deviation_m": math.nan},
    ]
    collisions, median, objective = _score(rows)
    assert collisions == 2 and median == pytest.approx(0.3) and objective == pytest.approx(2.3)
    bad = tmp_path / "t.yaml"
    bad.write_text("campaign: tuning-draws\nmethods:\n  rvg: {reaction.rho: [0.1, 0.3]}\n")
    with pytest.raises(CampaignError, match="methods.rvg"):
        load_tuning(bad)


def test_a_campaign_folder_takes_new_methods_but_keeps_each_methods_settings(tmp_path):
    """Methods may be added to a folder; a method with rows keeps its method_settings."""
    import dataclasses as dc
    import json

    from srs_drake.tools.campaign.runner import check_out_dir
    from srs_drake.tools.campaign.table import COLUMNS, ResultsTable

    base = load_campaign(resolve_campaign_path("tuning-draws"))
    first = dc.replace(
        base, methods=["rvg-plus"], method_settings={"rvg-plus": ["reaction.rho=0.3"]}
    )
    check_out_dir(first, tmp_path)
    row = {k: math.nan for k in COLUMNS} | {"method": "rvg-plus", "run": 0, "seed": 4242}
    row |= {"error": "", "q_start": "", "collided_with": ""}
    ResultsTable(tmp_path / "results.csv").append(row)
    more = dc.replace(
        base,
        methods=["rvg-plus", "qp-vel"],
        method_settings={"rvg-plus": ["reaction.rho=0.3"], "qp-vel": ["qp.task_gain=1.5"]},
    )
    check_out_dir(more, tmp_path)  # a method added: accepted
    stored = json.loads((tmp_path / "campaign.json").read_text())
    assert stored["methods"] == ["rvg-plus", "qp-vel"]
    assert stored["method_settings"]["qp-vel"] == ["qp.task_gain=1.5"]
    # qp-vel has no rows yet: its settings may change; rvg-plus's may not.
    check_out_dir(
        dc.replace(more, method_settings={**more.method_settings, "qp-vel": []}), tmp_path
    )
    changed = dc.replace(more, method_settings={"rvg-plus": ["reaction.rho=0.2"]})
    with pytest.raises(CampaignError, match="method_settings.rvg-plus"):
        check_out_dir(changed, tmp_path)
    with pytest.raises(CampaignError, match="seed"):
        check_out_dir(dc.replace(more, seed=1), tmp_path)
