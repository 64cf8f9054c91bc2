"""The path barrier's kernels (core.barrier_qp) and its system (systems.path_barrier)."""

import math

import numpy as np
import pytest

from srs_drake.core.barrier_qp import (
    WORLD_ROWS,
    BarrierParams,
    DaqpBarrierQp,
    barrier_constants,
    barrier_tick,
    obstacle_paths,
    segment_closest,
    segment_distance,
)
from srs_drake.core.checks import ParameterError
from srs_drake.core.damper_qp import ArmAxes, qp_budget
from srs_drake.core.known_world import SEGMENTS
from srs_drake.core.pose import pack_pose
from srs_drake.core.pose_otg import VotgConfig

RADII = np.array([0.08, 0.07, 0.06, 0.05])


def _brute_segment_distance(p1, q1, p2, q2, n=2001):
    """min over a fine grid of s of the exact point-to-segment distance (convex in s)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    x = p1 + s * (q1 - p1)
    d2 = q2 - p2
    L2 = d2 @ d2
    t = np.clip(((x - p2) @ d2) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(n)
    y = p2 + t[:, None] * d2
    return np.linalg.norm(x - y, axis=1).min()


def test_segment_distance_matches_a_fine_search_on_random_segments():
    rng = np.random.default_rng(11)
    for case in range(3000):
        p1, q1, p2, q2 = rng.normal(size=(4, 3))
        if case % 10 == 0:  # parallel segments
            q2 = p2 + (q1 - p1) * rng.uniform(-2, 2)
        if case % 17 == 0:  # a degenerate one
            q1 = p1.copy()
        d = segment_distance(p1, q1, p2, q2)
        brute = _brute_segment_distance(p1, q1, p2, q2)
        # the grid overestimates by at most half a step of the first segment
        assert d <= brute + 1e-9
        assert brute - d <= 0.5 * np.linalg.norm(q1 - p1) / 2000 + 1e-9
        s, t = segment_closest(p1, q1, p2, q2)
        assert 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0


def test_paths_run_ahead_of_each_found_point_with_a_bounded_speed():
    points = np.array([[0.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
    v = np.array([[0.0, -10.0, 0.0], [1.0, 0.0, 0.0]])
    paths = obstacle_paths(points, np.array([True, False]), v, 3.0, 0.5)
    assert np.allclose(paths[0, 0], points[0])
    assert np.allclose(paths[0, 1], points[0] + [0.0, -1.5, 0.0])  # 3 m/s for 0.5 s
    assert not paths[1].any()


@pytest.fixture(scope="module")
def built():
    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import load_scenario

    return build_diagram(load_scenario("elbow"), method="path-barrier")


@pytest.fixture(scope="module")
def arm(built):
    return built.arm


def _problem(arm, params=None, k=2):
    params = params or BarrierParams()
    v_max, a_max = qp_budget(arm, params)
    votg = VotgConfig()
    c = barrier_constants(
        arm, RADII, v_max, a_max, params, (votg.position_v_max, votg.orientation_v_max)
    )
    return c, DaqpBarrierQp(k, 0.01, 0.05, 100.0, 1e4, 1e6), a_max, v_max


def test_barrier_rows_are_the_normal_speed_of_the_closest_points(arm):
    """Each active row g = n^T J_c: g v equals the finite-difference rate of the closest
    point along n, on random configurations and velocities."""
    rng = np.random.default_rng(5)
    c, qp, _, _ = _problem(arm)
    axes = ArmAxes(arm)
    checked = 0
    for _ in range(300):
        q = rng.uniform(arm.q_lower * 0.8, arm.q_upper * 0.8)
        v = rng.normal(scale=0.5, size=7)
        _, _, P, R = axes.at(q)
        task = pack_pose(P[3], R, 0.0)
        # a point near a random segment, still
        seg = rng.integers(3)
        a, b = P[seg], P[seg + 1]
        point = a + rng.uniform(0.2, 0.8) * (b - a) + rng.normal(scale=0.15, size=3)
        pts = np.array([point, point])
        found = np.array([True, False])
        f, A, bu, bl = qp.problem
        barrier_tick(q, v, task, q, pts, found, np.zeros((2, 3)), c, f, A, bu, bl)
        n = f.shape[0]
        for row in range(3):
            if bl[n + 6 + row] <= -1e29:
                continue
            g = A[6 + row, :7]
            h = 1e-6
            dist = []
            for sign in (1.0, -1.0):
                _, _, Ph, _ = axes.at(q + sign * h * v)
                dist.append(segment_distance(Ph[row], Ph[row + 1], point, point))
            rate = (dist[0] - dist[1]) / (2 * h)
            assert g @ v == pytest.approx(rate, abs=1e-5 * (1 + abs(rate)))
            checked += 1
    assert checked > 200


def test_the_qdd_box_keeps_acceleration_speed_and_braking_room(arm):
    rng = np.random.default_rng(8)
    p = BarrierParams()
    c, qp, a_max, v_max = _problem(arm, p)
    axes = ArmAxes(arm)
    for _ in range(2000):
        q = rng.uniform(arm.q_lower, arm.q_upper)
        v = rng.uniform(-v_max, v_max)
        _, _, P, R = axes.at(q)
        f, A, bu, bl = qp.problem
        barrier_tick(
            q,
            v,
            pack_pose(P[3], R, 0.0),
            q,
            np.zeros((2, 3)),
            np.zeros(2, bool),
            np.zeros((2, 3)),
            c,
            f,
            A,
            bu,
            bl,
        )
        lo, hi = bl[:7], bu[:7]
        assert np.all(lo <= hi + 1e-12)
        assert np.all(np.abs(lo) <= a_max + 1e-9) and np.all(np.abs(hi) <= a_max + 1e-9)
        # where the box has room, the speed after one period stays within the limits
        room = hi - lo > 1e-9
        assert np.all(v[room] + hi[room] * p.period <= v_max[room] + 1e-9)
        assert np.all(v[room] + lo[room] * p.period >= -v_max[room] - 1e-9)


def test_a_link_in_a_paths_way_is_pushed_across_the_path(arm):
    """An obstacle point coming straight at the elbow along -y: the solved acceleration
    moves the elbow away from the path, and every active barrier row holds."""
    p = BarrierParams()
    c, qp, _, _ = _problem(arm, p, k=1)
    q = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0])
    o, z, P, R = ArmAxes(arm).at(q)
    E = P[1]
    point = E + np.array([0.02, 0.35, 0.0])
    u = np.array([[0.0, -1.0, 0.0]])
    f, A, bu, bl = qp.problem
    count, d_obs, _ = barrier_tick(
        q,
        np.zeros(7),
        pack_pose(P[3], R, 0.0),
        q,
        point[None],
        np.array([True]),
        u,
        c,
        f,
        A,
        bu,
        bl,
    )
    assert count >= 1 and d_obs < p.influence_distance
    qdd, sigma, ok = qp.solve()
    assert ok and np.all(np.isfinite(qdd))
    # the elbow's acceleration: away from the path (which runs along y through x = E_x +
    # 0.02), i.e. toward -x
    h = 1e-3
    _, _, P2, _ = ArmAxes(arm).at(q + 0.5 * qdd * h * h)
    accel = (P2[1] - E) / (0.5 * h * h)
    assert accel[0] < -0.1
    assert sigma.shape == (6 + WORLD_ROWS,)


def test_bad_settings_name_the_field():
    with pytest.raises(ParameterError, match="braking_share"):
        BarrierParams(braking_share=0.0)
    with pytest.raises(ParameterError, match="safety_distance"):
        BarrierParams(safety_distance=0.5, influence_distance=0.4)
    with pytest.raises(ParameterError, match="horizon"):
        BarrierParams(horizon=math.nan)


@pytest.mark.slow
def test_on_the_elbow_experiment_the_elbow_swings_and_the_tip_keeps_its_pose():
    """The paper's elbow experiment: the obstacle parks on the elbow. The path barrier's
    arm-angle plan swings the elbow out of its way (no collision, at least 5 cm of
    clearance where the arm without avoidance is hit) while the tip stays within 2 cm of
    its task, and the command stays within the budget with every value finite."""
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.assembly.simulate import run_method

    built, logs, m = run_method(load_scenario("elbow"), "path-barrier", progress=False)
    assert m["all_finite"] and not m["collided"]
    assert m["min_clearance_m"] >= 0.05
    assert m["max_tip_position_deviation_m"] <= 0.02
    assert m["max_arm_angle_excursion_rad"] >= 0.3  # it is the arm angle that moved
    assert m["max_commanded_acceleration_ratio"] <= 1.0 + 1e-9
    assert m["max_joint_speed_ratio"] <= 1.0 + 1e-6


def test_a_swung_elbow_returns_to_the_tasks_arm_angle_while_an_obstacle_stays_in_view(arm):
    """The arm-angle plan with the obstacle still seen but far (a person back at rest):
    every plan from a swung arm angle comes back to the task's, where the change cost
    (larger than the pull to the task) used to hold it; without free_return it stays."""
    from srs_drake.core.barrier_plans import ArmAnglePlan

    q_task = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0])
    R, p = arm.tip_pose_matrix(q_task)
    psi_task = arm.arm_angle(q_task)
    task = pack_pose(p, R, psi_task)
    far = np.array([[0.24, 0.9, 0.5]])
    rng = np.random.default_rng(34)
    for free, back in ((True, 0), (False, 0)):
        plan = ArmAnglePlan(arm, RADII, BarrierParams(free_return=free))
        for _ in range(20):
            swing = rng.uniform(0.4, 1.9) * rng.choice([-1.0, 1.0])
            q = np.asarray(arm.ik_on_branch(R, p, psi_task + swing, arm.branch(q_task), q_task))
            psi_last = arm.arm_angle(q)
            for _ in range(40):  # the plan followed, as the QP would
                psi_last, q = plan.plan(q, task, far, np.array([True]), np.zeros((1, 3)), psi_last)
            back += abs(math.remainder(psi_last - psi_task, 2 * math.pi)) < 1e-9
        if free:
            assert back == 20
        else:
            assert back == 0


def test_the_plan_and_the_system_take_a_state_where_the_arm_angle_is_undefined(arm):
    """q = 0 (a real arm's processes before the first status) puts the wrist on joint 1's
    axis: the plan falls back to the task's arm angle instead of raising."""
    from srs_drake.core.barrier_plans import ArmAnglePlan

    q_task = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0])
    R, p = arm.tip_pose_matrix(q_task)
    task = pack_pose(p, R, arm.arm_angle(q_task))
    plan = ArmAnglePlan(arm, RADII, BarrierParams())
    near = np.array([[0.3, 0.2, 0.6]])
    psi, q_ref = plan.plan(np.zeros(7), task, near, np.array([True]), np.zeros((1, 3)), 0.0)
    assert np.isfinite(psi) and np.all(np.isfinite(q_ref))


def _least_obstacle_distance(arm, hidden_depth, cameras, q, point):
    p = BarrierParams(hidden_depth=hidden_depth)
    v_max, a_max = qp_budget(arm, p)
    votg = VotgConfig()
    v_tip = (votg.position_v_max, votg.orientation_v_max)
    c = barrier_constants(arm, RADII, v_max, a_max, p, v_tip, cameras)
    qp = DaqpBarrierQp(1, 0.01, 0.05, 100.0, 1e4, 1e6)
    _, _, P, R = ArmAxes(arm).at(q)
    f, A, bu, bl = qp.problem
    _, d_obs, _ = barrier_tick(
        q,
        np.zeros(7),
        pack_pose(P[3], R, 0.0),
        q,
        point[None],
        np.array([True]),
        np.zeros((1, 3)),
        c,
        f,
        A,
        bu,
        bl,
    )
    return d_obs


def test_a_link_behind_a_seen_point_counts_as_closer_by_the_hidden_depth(arm):
    """A camera sees an obstacle's near side: with hidden_depth h, a link lying at least
    h behind the perceived point along the ray of every camera counts h closer; a link in
    front of it (for any one camera) or h = 0 leaves the perceived distance; in between
    the share ramps with the depth behind, continuously. Random configurations, points
    and cameras."""
    rng = np.random.default_rng(11)
    axes = ArmAxes(arm)
    checked = 0
    for _ in range(200):
        q = rng.uniform(arm.q_lower * 0.8, arm.q_upper * 0.8)
        _, _, P, _ = axes.at(q)
        E = P[1]
        away = rng.normal(size=3)
        away /= np.linalg.norm(away)
        point = E + 0.25 * away  # well clear of the upper arm's and forearm's capsules
        plain = _least_obstacle_distance(arm, 0.0, [], q, point)
        # The closest link point, from the plain distance's geometry: the cameras are
        # placed on the line through it and the point.
        best, link = np.inf, None
        for first, last, _, part in SEGMENTS[:3]:
            s = np.linspace(0, 1, 2001)[:, None]
            x = P[first] + s * (P[last] - P[first])
            dist = np.linalg.norm(x - point, axis=1) - RADII[part]
            j = int(np.argmin(dist))
            if dist[j] < best:
                best, link = dist[j], x[j]
        assert plain == pytest.approx(best, abs=1e-3)
        ray = (point - link) / np.linalg.norm(point - link)  # from the link to the point
        behind_cam = point + 1.5 * ray  # the link is behind the point for this camera
        front_cam = link - 1.5 * ray  # the link is in front of the point for this one
        depth = np.linalg.norm(point - link)  # how far behind, along the ray
        for h in (0.05, 0.1):
            hidden = _least_obstacle_distance(arm, h, [behind_cam], q, point)
            # the closest row may change as the others are shifted less: <= the row's shift
            assert hidden <= plain - min(1.0, depth / h) * h + 1e-6
            assert hidden >= plain - h - 1e-9
            assert _least_obstacle_distance(arm, h, [front_cam], q, point) == plain
            both = _least_obstacle_distance(arm, h, [behind_cam, front_cam], q, point)
            assert both == pytest.approx(plain, abs=h * 0.05 + 1e-9)
        assert _least_obstacle_distance(arm, 0.0, [behind_cam], q, point) == plain
        checked += 1
    assert checked == 200


def test_across_the_shoulder_singularity_the_plan_keeps_a_candidate_with_nearest_branch(arm):
    """Joint 2 measured just below 0 while the task's configuration has it just above:
    the measured branch's shoulder sign is the other one, on which the task pose needs
    joints 1 and 3 turned by about pi. Without nearest_branch the plan then finds no
    candidate on 200 random such states often and holds the measured configuration;
    with it, never: its planned configuration holds the task's tip pose and stays near
    the measured one."""
    from srs_drake.core.barrier_plans import ArmAnglePlan

    rng = np.random.default_rng(35)
    obstacle, found, still = np.array([[0.35, 0.35, 0.7]]), np.array([True]), np.zeros((1, 3))
    gave_up = {True: 0, False: 0}
    for _ in range(200):
        q_task = np.array(
            [rng.uniform(-0.5, 0.5), 0.02, rng.uniform(-0.5, 0.5), -1.7, 0.0, 0.8, 0.0]
        )
        R, p = arm.tip_pose_matrix(q_task)
        task = pack_pose(p, R, arm.arm_angle(q_task))
        q = q_task.copy()
        q[1] = -0.02
        for nearest in (True, False):
            plan = ArmAnglePlan(arm, RADII, BarrierParams(nearest_branch=nearest))
            _, q_ref = plan.plan(q, task, obstacle, found, still, arm.arm_angle(q_task))
            gave_up[nearest] += bool(np.array_equal(q_ref, q))
            if nearest:
                np.testing.assert_allclose(arm.tip_pose_matrix(q_ref)[1], p, atol=1e-6)
                assert np.all(np.abs(q_ref[:3] - q[:3]) < 1.5)  # not the pi-turned shoulder
    assert gave_up[True] == 0 and gave_up[False] >= 40


def test_the_late_tier_asks_no_more_than_its_row_and_holds_when_the_early_one_yields(arm):
    """With late_share, each obstacle row has a twin after the world rows: the same
    normal, a bound from the later braking parabola (a larger share, a steeper gain, a
    smaller d_s) and so never above its row's, on random states; the rest of the problem
    is the one the path barrier has without the tier. So with the early rows free, the
    QP's optimum never costs more than with the rows at full weight."""
    rng = np.random.default_rng(21)
    base = BarrierParams(braking_share=0.1)
    late = BarrierParams(
        braking_share=0.1, late_share=1.0, late_gain=30.0, late_safety_distance=0.03
    )
    v_max, a_max = qp_budget(arm, base)
    votg = VotgConfig()
    v_tip = (votg.position_v_max, votg.orientation_v_max)
    c0 = barrier_constants(arm, RADII, v_max, a_max, base, v_tip)
    c1 = barrier_constants(arm, RADII, v_max, a_max, late, v_tip)
    k = 2
    qp0 = DaqpBarrierQp(k, 0.01, 0.05, 100.0, 1e4, 1e6)
    qp1 = DaqpBarrierQp(k, 0.01, 0.05, 100.0, 1e4, 1e6, early_slack_cost=1e-3)
    m0 = 6 * k + WORLD_ROWS
    axes = ArmAxes(arm)
    compared, solved = 0, 0
    for _ in range(400):
        q = rng.uniform(arm.q_lower * 0.8, arm.q_upper * 0.8)
        v = rng.normal(scale=0.3, size=7)
        _, _, P, R = axes.at(q)
        task = pack_pose(P[3], R, 0.0)
        seg = rng.integers(3)
        point = P[seg] + rng.uniform(0.2, 0.8) * (P[seg + 1] - P[seg])
        pts = point + rng.normal(scale=0.2, size=(k, 3))
        found = np.array([True, rng.random() < 0.5])
        v_o = rng.normal(scale=0.5, size=(k, 3))
        out = []
        for c, qp in ((c0, qp0), (c1, qp1)):
            f, A, bu, bl = qp.problem
            barrier_tick(q, v, task, q, pts, found, v_o, c, f, A, bu, bl)
            out.append((f.copy(), A.copy(), bl.copy(), bu.copy()))
        (f0, A0, bl0, bu0), (f1, A1, bl1, bu1) = out
        n0, n1 = f0.shape[0], f1.shape[0]
        assert n1 == n0 + 6 * k
        # the early rows and the world rows are the problem without the tier
        assert np.array_equal(A1[: 6 + m0, :7], A0[:, :7])
        assert np.array_equal(bl1[n1 : n1 + 6 + m0], bl0[n0:])
        assert np.array_equal(bl1[:7], bl0[:7]) and np.array_equal(bu1[:7], bu0[:7])
        for row in range(6 * k):
            early, twin = bl1[n1 + 6 + row], bl1[n1 + 6 + m0 + row]
            if early <= -1e29:
                assert twin <= -1e29
                continue
            assert np.array_equal(A1[6 + m0 + row, :7], A1[6 + row, :7])
            assert twin <= early + 1e-9
            compared += 1
        costs = []
        for qp, (f, A, bl, _) in ((qp0, out[0]), (qp1, out[1])):
            qdd, sigma, ok = qp.solve()
            assert ok and np.all(np.isfinite(qdd))
            n = f.shape[0]
            y = np.r_[qdd, bl[n : n + 6] - A[:6, :7] @ qdd, sigma]
            costs.append(0.5 * (np.diag(qp._H) * y) @ y + f @ y)
        # rows weaker than the rows (the twins) cost no more to hold, the early rows free
        assert costs[1] <= costs[0] + 1e-6 * (1.0 + abs(costs[0]))
        solved += 1
    assert compared > 300 and solved == 400


def test_a_longer_sighted_plan_swings_the_elbow_for_an_obstacle_still_far(arm):
    """An obstacle 0.6-0.9 m from the elbow coming at it at 1 m/s: with the rows' short
    horizon (0.1 s) the arm-angle plan sees nothing near and keeps the task's arm angle;
    with plan_horizon 0.8 s the predicted path reaches the elbow and the plan swings it,
    on random directions of approach, holding the task pose either way."""
    from srs_drake.core.barrier_plans import ArmAnglePlan

    q_task = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0])
    R, p = arm.tip_pose_matrix(q_task)
    psi_task = arm.arm_angle(q_task)
    task = pack_pose(p, R, psi_task)
    _, _, P, _ = ArmAxes(arm).at(q_task)
    rng = np.random.default_rng(55)
    swung = {0.0: 0, 0.8: 0}
    for _ in range(30):
        u = rng.normal(size=3)
        u[2] = abs(u[2])  # from above the arm's plane, away from the floor
        u /= np.linalg.norm(u)
        start = P[1] + rng.uniform(0.6, 0.9) * u
        for ahead in swung:
            plan = ArmAnglePlan(arm, RADII, BarrierParams(horizon=0.1, plan_horizon=ahead))
            psi, q_ref = plan.plan(q_task, task, start[None], np.array([True]), -u[None], psi_task)
            swung[ahead] += abs(math.remainder(psi - psi_task, 2 * math.pi)) > 0.1
            R_ref, p_ref = arm.tip_pose_matrix(q_ref)
            assert np.allclose(p_ref, p, atol=1e-6) and np.allclose(R_ref, R, atol=1e-6)
    assert swung[0.0] == 0 and swung[0.8] >= 20
