"""rvg-plus: each fix on its own (obstacle memory, never freeze, early and rate-aware, the
near self-filter), as math on seeded random cases and in the closed loop: a camera blind
near contact, and campaign run 165's draw, where the paper's RVG freezes its target."""

import dataclasses as dc
import math

import numpy as np
import pytest

from srs_drake.core.feasibility import (
    branch_limits,
    feasible_by_component,
    feasible_target,
    path_is_feasible,
)
from srs_drake.core.obstacle_memory import FrontEndParams, Track, recall
from srs_drake.core.perception import ArmCapsules, ExtractorParams, NearFilter, self_filter
from srs_drake.core.reaction import (
    PLUS_FIXES,
    Closeness,
    Reaction,
    RvgParams,
    RvgPlusParams,
    reaction,
    update_target,
)
from srs_drake.core.so3 import axis_angle_matrix
from srs_drake.kinematics import SrsArm

from .test_reaction import pose_of, random_config

ARM = SrsArm()
RADII = (0.085, 0.075, 0.07, 0.065)


def still(pts, v_O=(0.0, 0.0, 0.0), horizon=0.3, r_min=0.1):
    v = {k: np.zeros(3) for k in pts}
    return Closeness(RADII, horizon, r_min, np.asarray(v_O, float), v)


# ---------------------------------------------------------------- parameters


def test_each_fix_is_a_switch_and_bad_values_name_their_field():
    p = RvgPlusParams()
    p.validate()
    for fix in PLUS_FIXES:
        alone = p.only(fix)
        assert [getattr(alone, f) for f in PLUS_FIXES] == [f == fix for f in PLUS_FIXES]
    with pytest.raises(ValueError, match="unknown fix"):
        p.only("magic")
    for field, value in (
        ("contact_horizon", math.nan),
        ("r_perp_min", 0.0),
        ("memory", "yes"),
    ):
        with pytest.raises(ValueError, match=field):
            dc.replace(p, **{field: value}).validate()
    f = FrontEndParams()
    for field, value in (("memory_time", -1.0), ("velocity_filter", 0.0), ("link_distance", 0)):
        with pytest.raises(ValueError, match=field):
            dc.replace(f, **{field: value}).validate()


# ---------------------------------------------------------------- obstacle memory


def test_memory_holds_a_lost_point_moves_it_and_forgets_it():
    """A point moving at constant velocity, seen every 0.12 s, then lost: the memory
    estimates its velocity exactly (filter 1), moves it on for at most the extrapolation
    time, and drops it after memory_time; while seen, it is passed on unchanged."""
    rng = np.random.default_rng(3)
    for _ in range(2000):
        v = rng.uniform(-1.0, 1.0, 3)
        p0 = rng.uniform(-1.0, 1.0, 3)
        memory, extra = rng.uniform(0.2, 1.0), rng.uniform(0.05, 0.3)
        track = Track(np.zeros((1, 3)), np.zeros((1, 3)), np.array([-np.inf]))
        t = 0.0
        for _ in range(3):
            p = p0 + v * t
            r = recall(track, t, p[None], [True], memory, extra, 1.0)
            np.testing.assert_array_equal(r.points[0], p)
            assert r.used[0] and not r.remembered[0]
            track, t = r.track, t + 0.12
        np.testing.assert_allclose(track.velocity[0], v, atol=1e-9)
        t_seen = t - 0.12
        for age in rng.uniform(0.0, 1.5, 5):
            r = recall(track, t_seen + age, np.full((1, 3), np.nan), [False], memory, extra, 1.0)
            if age <= memory:
                assert r.remembered[0] and r.used[0]
                expected = p0 + v * t_seen + v * min(age, extra)
                np.testing.assert_allclose(r.points[0], expected, atol=1e-9)
            else:
                assert not r.used[0] and not r.remembered[0]


# ---------------------------------------------------------------- early and rate-aware


def test_closeness_measures_from_the_surface_and_shortens_by_the_closing_speed():
    rng = np.random.default_rng(4)
    for _ in range(3000):
        X, O = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        r = rng.uniform(0.0, 0.1)
        v_O = rng.uniform(-1, 1, 3)
        c = Closeness(RADII, 0.3, 0.1, v_O, {})
        d = float(np.linalg.norm(X - O))
        closing = float((X - O) @ v_O) / d  # the obstacle's speed toward X
        got = c.distance(O, X, np.zeros(3), r)
        assert got == pytest.approx(max(0.0, d - r - 0.3 * max(0.0, closing)), abs=1e-12)
        assert got >= 0.0
        # An arm point moving with the obstacle: no closing speed.
        assert c.distance(O, X, v_O, r) == pytest.approx(max(0.0, d - r), abs=1e-12)


def test_the_arm_angle_step_moves_the_threatened_point_by_rv():
    """The early fix's delta psi swings the arm plane so that the point N of S-E-W nearest
    to O moves by rv(d_N) (r_perp >= r_perp_min, below the cap), checked by the IK: the
    swing about S-W moves N along a chord 2 r_perp sin(delta psi / 2)."""
    rng = np.random.default_rng(5)
    params = RvgParams(psi_step_max=10.0)
    checked = 0
    while checked < 1000:
        q = random_config(rng)
        pts = ARM.points(q)
        R, _ = ARM.tip_pose_matrix(q)
        seg = ("S", "E") if rng.random() < 0.5 else ("E", "W")
        f = rng.uniform(0.1, 0.9)
        N = pts[seg[0]] + f * (pts[seg[1]] - pts[seg[0]])
        S, W = pts["S"], pts["W"]
        u = (W - S) / np.linalg.norm(W - S)
        r_perp = float(np.linalg.norm((N - S) - ((N - S) @ u) * u))
        if r_perp < 0.12:
            continue
        out = rng.normal(size=3)
        O = N + out / np.linalg.norm(out) * rng.uniform(0.1, 0.4)
        c = still(pts)
        rv = reaction(pts, R, O, params, closeness=c)
        if rv.dpsi == 0.0:
            continue
        # The nearest point the reaction used, and the rv it gave.
        from srs_drake.core.reaction import _threatened_point, repulsive_magnitude

        rv_N, r_perp_N = _threatened_point(
            c, pts, O, lambda d: repulsive_magnitude(d, params.d_max, params.rho)
        )
        if r_perp_N < c.r_perp_min:
            continue
        assert abs(rv.dpsi) * r_perp_N == pytest.approx(rv_N, rel=1e-9)
        q2 = ARM.ik_nearest((R, ARM.tip_pose_matrix(q)[1]), ARM.arm_angle(q) + rv.dpsi, q)
        pts2 = ARM.points(q2)
        E_move = float(np.linalg.norm(pts2["E"] - pts["E"]))
        r_E = float(np.linalg.norm((pts["E"] - S) - ((pts["E"] - S) @ u) * u))
        assert E_move == pytest.approx(2 * r_E * abs(math.sin(rv.dpsi / 2)), rel=1e-6, abs=1e-9)
        checked += 1


def test_the_arm_angle_step_vanishes_for_a_threat_at_the_wrist():
    """O beyond the wrist (W the nearest point of S-E-W, on the S-W axis): a swing
    cannot move W, so the early fix gives no arm-angle step, where the paper's is
    k_psi rv (non-zero in every such case within range)."""
    rng = np.random.default_rng(6)
    checked = 0
    while checked < 1000:
        q = random_config(rng)
        pts = ARM.points(q)
        R, _ = ARM.tip_pose_matrix(q)
        ew = (pts["W"] - pts["E"]) / np.linalg.norm(pts["W"] - pts["E"])
        side = rng.normal(size=3)
        side -= (side @ ew) * ew
        O = (
            pts["W"]
            + rng.uniform(0.02, 0.1) * ew
            + rng.uniform(0.0, 0.1) * side / np.linalg.norm(side)
        )
        d_se = np.linalg.norm(
            O
            - pts["S"]
            - np.clip(
                (O - pts["S"]) @ (pts["E"] - pts["S"]) / np.sum((pts["E"] - pts["S"]) ** 2), 0, 1
            )
            * (pts["E"] - pts["S"])
        )
        if d_se <= np.linalg.norm(O - pts["W"]):
            continue
        paper = reaction(pts, R, O, RvgParams())
        early = reaction(pts, R, O, RvgParams(), closeness=still(pts))
        assert paper.dpsi != 0.0
        assert abs(early.dpsi) < 1e-9  # r_perp of W: rounding only
        checked += 1


# ---------------------------------------------------------------- never freeze


def _hard_cases(rng, n):
    """Big pushes outward with arm-angle steps and tool turns as a reaction, half of them
    from an elbow almost stretched (at the reach boundary, where the paper's bisection
    freezes), half near a joint limit."""
    params = RvgParams()
    cases = []
    while len(cases) < n:
        q = random_config(rng, margin=0.15)
        if len(cases) % 2:
            q[3] = np.sign(q[3]) * (params.margin_q4 + rng.uniform(0.01, 0.05))
        else:
            q[rng.integers(7)] = rng.choice([-1, 1]) * (ARM.q_upper[0] - 0.12)
            q = np.clip(q, ARM.q_lower + 0.12, ARM.q_upper - 0.12)
        branch = ARM.branch(q)
        lo, hi = branch_limits(ARM, branch, params)
        if not (np.all(q >= lo) and np.all(q <= hi)):
            continue
        p, R, psi = pose_of(q)
        radial = p - ARM.points(q)["S"]
        dp = radial / np.linalg.norm(radial) * rng.uniform(0.2, 0.8) + rng.normal(0, 0.1, 3)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        omega = rng.uniform(0.0, 0.5)
        rv = Reaction(dp, axis_angle_matrix(axis, omega), omega, axis, rng.uniform(-1.5, 1.5))
        cases.append((q, branch, lo, hi, (p, R, psi), rv))
    return params, cases


def test_never_freeze_hands_on_only_feasible_targets_and_moves_where_the_paper_freezes():
    """On random hard cases: every target feasible_by_component hands on is feasible along
    the vOTG's path; the reaction's parts that fit are kept whole; and where the paper's
    bisection keeps the previous target (frozen), the per-component step still moves."""
    rng = np.random.default_rng(7)
    params, cases = _hard_cases(rng, 250)
    frozen = moved_when_frozen = whole = 0
    for q, branch, lo, hi, current, rv in cases:
        n = params.path_points
        pose, cut = feasible_by_component(
            ARM, branch, q, current, current, current, rv, params, ARM.points(q)["S"]
        )
        assert path_is_feasible(ARM, current, pose, branch, q, lo, hi, n)
        candidate = update_target(current, rv, current, 0.0)
        if path_is_feasible(ARM, current, candidate, branch, q, lo, hi, n):
            assert cut == 0
            np.testing.assert_allclose(pose[0], candidate[0], atol=1e-12)
            whole += 1
        paper, _ = feasible_target(ARM, branch, q, current, current, candidate, params)
        if _movement(paper, current) < (0.005, 0.01):  # frozen: under 5 mm and 0.01 rad
            frozen += 1
            ours = _movement(pose, current)
            moved_when_frozen += ours[0] >= 0.005 or ours[1] >= 0.01
    assert whole >= 5 and frozen >= 50, (whole, frozen)
    print(f"frozen {frozen}, moved {moved_when_frozen}, whole {whole}")
    assert moved_when_frozen >= 0.9 * frozen, (moved_when_frozen, frozen)


def _movement(pose, start):
    """(position change, arm-angle change) of a target."""
    return float(np.linalg.norm(pose[0] - start[0])), abs(pose[2] - start[2])


def test_never_freeze_keeps_the_task_part_whole():
    """No reaction: the target is the previous one moved by the attraction, unshrunk."""
    rng = np.random.default_rng(8)
    params = RvgParams()
    checked = 0
    for _ in range(200):
        q = random_config(rng)
        q_task = np.clip(q + rng.normal(0, 0.05, 7), ARM.q_lower, ARM.q_upper)
        branch = ARM.branch(q)
        lo, hi = branch_limits(ARM, branch, params)
        if not (np.all(q >= lo) and np.all(q <= hi)) or ARM.branch(q_task) != branch:
            continue
        current, task = pose_of(q), pose_of(q_task)
        base = update_target(current, Reaction.none(), task, 0.2)
        if not path_is_feasible(ARM, current, base, branch, q, lo, hi, params.path_points):
            continue
        pose, cut = feasible_by_component(
            ARM, branch, q, current, current, base, Reaction.none(), params, ARM.points(q)["S"]
        )
        assert cut == 0
        np.testing.assert_array_equal(pose[0], base[0])
        assert pose[2] == base[2]
        checked += 1
    assert checked >= 100, checked


# ---------------------------------------------------------------- near self-filter


def test_near_filter_keeps_an_obstacle_close_to_the_arm_and_drops_isolated_noise():
    """An upper-arm capsule, a sphere's surface points 1.5 cm from it and scattered noise
    points 1-3 cm from the capsule: the margin filter (3 cm) loses the sphere's near side,
    the near filter keeps every sphere point beyond 1 cm and none of the noise."""
    rng = np.random.default_rng(9)
    caps = ArmCapsules(np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.5]]), np.array([0.07]))
    plain = ExtractorParams()
    # The capsule is this arm's exact geometry here.
    near = NearFilter(0.01, 0.015, caps.surface_distance)
    for _ in range(50):
        gap, radius = rng.uniform(0.012, 0.025), 0.05
        c = np.array([0.07 + gap + radius, 0.0, rng.uniform(0.1, 0.4)])
        u = rng.normal(size=(800, 3))
        sphere = c + radius * u / np.linalg.norm(u, axis=1, keepdims=True)
        sphere = sphere[sphere[:, 0] <= c[0]]  # the half toward the arm, densely sampled
        phi = rng.uniform(np.pi / 2, 3 * np.pi / 2, 30)  # noise on the far side of the arm
        rr = 0.07 + rng.uniform(0.012, 0.028, 30)
        noise = np.column_stack([rr * np.cos(phi), rr * np.sin(phi), rng.uniform(0, 0.5, 30)])
        p = np.vstack([sphere, noise])
        d = caps.surface_distance(p)
        kept_plain = self_filter(p, d, plain)
        kept_near = self_filter(p, d, plain, near)
        s = slice(0, sphere.shape[0])
        assert not kept_plain[s][d[s] < 0.03].any()
        np.testing.assert_array_equal(kept_near[s], d[s] > 0.01)
        assert not kept_near[sphere.shape[0] :].any()
        # Off: exactly the margin rule.
        off = near._replace(margin=0.0)
        np.testing.assert_array_equal(self_filter(p, d, plain, off), d > plain.self_margin)


def test_the_near_filters_neighbour_search_is_every_pairs_test():
    """The chain step of the near filter (core.perception._near_any, a grid of cells)
    answers what testing every pair answers (the squared distance summed x, y, z, <= r²),
    on 4,000 random clouds: empty ones, ties exactly at the link distance, duplicates,
    coordinates far from the origin, and tight and loose link distances."""
    from srs_drake.core.perception import _near_any

    def every_pair(c, f, r2):
        if len(c) == 0 or len(f) == 0:
            return np.zeros((len(c), 1), bool)
        d = c[:, None, :] - f[None, :, :]
        return (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]) <= r2

    rng = np.random.default_rng(281)
    near_some = 0
    for k in range(4000):
        m, n = int(rng.integers(0, 50)), int(rng.integers(0, 50))
        scale = rng.choice([0.01, 0.1, 1.0])
        offset = rng.choice([0.0, 3.0, -250.0])
        c = offset + rng.uniform(-1, 1, (m, 3)) * scale
        f = offset + rng.uniform(-1, 1, (n, 3)) * scale
        r = float(rng.choice([0.002, 0.015, 0.05, 0.4]))
        if k % 4 == 0 and m and n:  # a pair exactly r apart along an axis
            f[0] = c[0] + np.array([r, 0.0, 0.0])
        if k % 7 == 0 and m and n:  # duplicates
            c[-1] = f[-1]
        got = _near_any(np.ascontiguousarray(c), np.ascontiguousarray(f), r * r)
        np.testing.assert_array_equal(got, every_pair(c, f, r * r).any(axis=1))
        near_some += bool(got.any())
    assert near_some > 1000


# ---------------------------------------------------------------- in the closed loop


@pytest.mark.slow
def test_obstacle_memory_keeps_the_arm_away_while_the_camera_is_blind_near_contact():
    """The paper's elbow experiment (lambda 0.2) with every frame blank from 1.9 to 2.4 s,
    while the obstacle closes in on the elbow: the paper's RVG sees no obstacle, its
    attraction pulls the arm back into it; with the memory alone it stays away."""
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.assembly.simulate import run_method

    s = load_scenario("elbow")
    s.reaction.attraction = 0.2
    s.camera.blind = [[1.9, 2.4]]
    clearance = {
        m: run_method(s, m, progress=False)[2]["min_clearance_m"] for m in ("rvg", "rvg+memory")
    }
    assert clearance["rvg"] < 0.0  # collides
    assert clearance["rvg+memory"] > 0.03, clearance


def _longest_frozen_target(s, method):
    """The longest run of RVG updates whose target did not move while |RV_T| > 0.1 m."""
    from srs_drake.assembly.simulate import run_method

    _, logs, _ = run_method(s, method, progress=False)
    t, target = logs["pose_target"]
    _, rv = logs["reaction"]
    period = s.reaction.period
    idx = [int(np.searchsorted(t, k * period + 0.005)) for k in range(int(s.duration / period))]
    idx = [i for i in idx if i < t.size]
    longest = run = 0
    for a, b in zip(idx, idx[1:]):
        same = np.array_equal(target[:, a], target[:, b])
        run = run + 1 if same and np.linalg.norm(rv[0:3, b]) > 0.1 else 0
        longest = max(longest, run)
    return longest


@pytest.mark.slow
def test_campaign_run_165_no_longer_freezes():
    """Run 165 of the campaign (a fast obstacle onto the hand, the arm near its reach): the
    paper's bisection keeps the previous target for 16 updates while RV_T grows; rvg-plus
    moves the target at every update."""
    from srs_drake.campaign import load_campaign, resolve_campaign_path, sample_run

    s, _ = sample_run(load_campaign(resolve_campaign_path("campaign")), 165)
    assert _longest_frozen_target(s, "rvg") >= 10
    assert _longest_frozen_target(s, "rvg-plus") == 0


@pytest.mark.slow
def test_rvg_plus_steps_do_not_hold_the_ik():
    """Large arm-angle steps with two obstacles: with the vOTG's groups independent the
    command left the straight path the feasibility step checked and the IK held for
    2,068 ticks; rvg-plus synchronises them, and the IK holds at most a few ticks."""
    from srs_drake.assembly.scenario import load_scenario, resolve_scenarios_path
    from srs_drake.assembly.simulate import run_method

    s = load_scenario("two-obstacles", resolve_scenarios_path("beyond"))
    built, _, metrics = run_method(s, "rvg-plus", progress=False)
    assert built.systems["command_stream"].config.synchronized
    assert metrics["ik_failures"] <= 5 and metrics["min_clearance_m"] > 0.0


def test_the_tracker_times_velocities_by_capture_time_and_remembers_lost_points():
    """An obstacle point at 0.3 m/s seen every frame, one frame repeated (the camera
    dropped it: same capture time, same image) and then lost: the velocity converges to
    0.3 m/s and the repeated frame leaves it unchanged; the lost point is remembered and
    moved with that velocity for at most extrapolation_time, then forgotten."""
    from srs_drake.systems.obstacle_tracker import ObstacleTracker

    params = FrontEndParams()
    period = 1.0 / 30.0
    tracker = ObstacleTracker(params, 1, period)
    ctx = tracker.CreateDefaultContext()
    v_true = np.array([0.3, 0.0, 0.0])
    ports = {n: tracker.GetInputPort(n) for n in ("obstacle_points", "obstacle_found")}
    velocity = []
    for k in range(40):
        t_capture = k * period if k != 20 else 19 * period  # frame 20 repeats frame 19
        p = np.array([0.5, 0.2, 0.6]) + v_true * t_capture
        found = 1.0 if k < 30 else 0.0
        ports["obstacle_points"].FixValue(ctx, p)
        ports["obstacle_found"].FixValue(ctx, [found])
        tracker.GetInputPort("capture_time").FixValue(ctx, [t_capture])
        ctx.SetDiscreteState(tracker.EvalUniquePeriodicDiscreteUpdate(ctx))
        velocity.append(tracker.GetOutputPort("velocity").Eval(ctx).copy())
        used = tracker.GetOutputPort("used").Eval(ctx)[0]
        remembered = tracker.GetOutputPort("remembered").Eval(ctx)[0]
        if k == 29:
            seen = tracker.GetOutputPort("points").Eval(ctx).copy()
        if 30 <= k:
            age = t_capture - 29 * period
            expect_remembered = age <= params.memory_time
            assert bool(remembered) == expect_remembered and bool(used) == expect_remembered
            if expect_remembered:
                moved = tracker.GetOutputPort("points").Eval(ctx) - seen
                assert np.allclose(
                    moved, velocity[29] * min(age, params.extrapolation_time), atol=1e-12
                )
    np.testing.assert_array_equal(velocity[20], velocity[19])  # the repeated frame
    assert np.allclose(velocity[29], v_true, atol=1e-3)


def test_with_the_known_world_every_target_keeps_off_the_floor_and_the_boxes():
    """rvg-plus with known_world (core.feasibility.WorldCheck): on random pushes toward a
    random box and the floor, every target handed on (paper's bisection and never-freeze
    alike) puts the arm no nearer to the floor, the base column or the box than the
    margin, or than it already was; without the check many of them would."""
    from srs_drake.core.damper_qp import ArmAxes
    from srs_drake.core.feasibility import WorldCheck
    from srs_drake.core.known_world import world_contacts
    from srs_drake.core.obstacle_path import BoxSpec

    rng = np.random.default_rng(17)
    params, cases = _hard_cases(rng, 300)
    axes = ArmAxes(ARM)
    radii = np.asarray(RADII)
    checked = blocked = 0
    for q, branch, _lo, _hi, current, rv in cases:
        P = axes.at(q)[2]
        box = BoxSpec(
            size=list(rng.uniform(0.1, 0.5, 3)),
            position=list(P[rng.integers(1, 4)] + rng.normal(0.0, 0.25, 3)),
        )
        world = WorldCheck.of(ARM, radii, [box], True, 0.03)

        def distances(qx, world=world):
            return world_contacts(axes.at(qx)[2], radii, np.asarray(ARM.p_WB), world.world)[2]

        floor = np.minimum(distances(q), 0.03) - 1e-6
        candidate = update_target(current, rv, current, 0.0)
        for pose in (
            feasible_target(ARM, branch, q, current, current, candidate, params, world)[0],
            feasible_by_component(
                ARM, branch, q, current, current, current, rv, params, ARM.points(q)["S"], world
            )[0],
        ):
            q_t = ARM.ik_on_branch(pose[1], pose[0], pose[2], branch, q)
            assert np.all(distances(np.asarray(q_t, float)) >= floor - 1e-9)
            checked += 1
        plain = feasible_target(ARM, branch, q, current, current, candidate, params)[0]
        q_p = np.asarray(ARM.ik_on_branch(plain[1], plain[0], plain[2], branch, q), float)
        blocked += bool(np.any(distances(q_p) < floor))
    print(f"blocked {blocked} of {len(cases)}")
    assert checked == 600 and blocked >= 100, blocked
