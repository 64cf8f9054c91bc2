"""The path barrier's escape plan (core.escape_plan, core.barrier_plans.EscapePlan)."""

import math

import numpy as np
import pytest

from srs_drake.core.barrier_qp import BarrierParams, barrier_constants
from srs_drake.core.damper_qp import SEGMENTS, ArmAxes, qp_budget
from srs_drake.core.escape_plan import (
    arm_points_into,
    escape_candidates,
    escape_directions,
    retreat_goals,
    rollout_clearance,
)
from srs_drake.core.ik_common import BRANCHES
from srs_drake.core.pose import pack_pose
from srs_drake.core.pose_otg import VotgConfig

RADII = np.array([0.08, 0.07, 0.06, 0.05])
Q_TASK = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0])


@pytest.fixture(scope="module")
def arm():
    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import load_scenario

    return build_diagram(load_scenario("elbow"), method="path-barrier").arm


def _constants(arm, params):
    v_max, a_max = qp_budget(arm, params)
    votg = VotgConfig()
    c = barrier_constants(
        arm, RADII, v_max, a_max, params, (votg.position_v_max, votg.orientation_v_max)
    )
    return c, v_max, a_max


def _point_segment(x, a, b):
    d = b - a
    s = np.clip((x - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(x - (a + s * d))


def test_the_rollouts_points_are_the_chains(arm):
    """arm_points_into (no allocations) against the chain's joint_axes on 3,000 random
    configurations, the S-R-S offsets of the arm included."""
    from srs_drake.core.barrier_qp import chain_axes

    rng = np.random.default_rng(12)
    c, _, _ = _constants(arm, BarrierParams())
    work, P = np.empty((3, 3)), np.empty((4, 3))
    for case in range(3000):
        q = rng.uniform(-math.pi, math.pi, size=7)
        if case % 2:  # elbow offsets a_se, a_ew as an offset S-R-S arm has them
            c = c.copy()
            c[8], c[10] = rng.uniform(-0.08, 0.08, size=2)
        arm_points_into(q, c, work, P)
        _, _, expected, R = chain_axes(q, c)
        assert np.allclose(P, expected, atol=1e-12)


def test_the_rollout_is_the_budgeted_closed_loop_against_the_moving_points(arm):
    """rollout_clearance against a plain re-implementation: the clipped PD law integrated
    step by step, each step's arm capsules measured against every found point moved at
    its tracked velocity and at the scaled one (the speed bounded), and the floor."""
    rng = np.random.default_rng(7)
    params = BarrierParams()
    c, v_max, a_max = _constants(arm, params)
    axes = ArmAxes(arm)
    kp, kd, step, horizon, latency, speed_max, scale = 200.0, 30.0, 0.025, 0.3, 0.06, 3.0, 2.0
    discount = 0.2
    pr = np.array([kp, kd, step, horizon, latency, speed_max, scale, discount])
    floor_z, after, enough = 0.02, 0.05, 0.15
    for _ in range(300):
        q = rng.uniform(arm.q_lower * 0.8, arm.q_upper * 0.8)
        v = rng.normal(scale=0.5, size=7)
        goal = np.clip(q + rng.normal(scale=0.6, size=7), arm.q_lower, arm.q_upper)
        points = rng.uniform([-0.2, -0.8, 0.2], [0.8, 0.8, 1.2], size=(3, 3))
        velocity = rng.normal(scale=1.5, size=(3, 3))
        found = rng.random(3) < 0.7
        least, short = rollout_clearance(
            q, v, goal, c, points, found, velocity, pr, floor_z, after, enough
        )
        speed = np.linalg.norm(velocity, axis=1, keepdims=True)
        u = np.where(speed > speed_max, velocity * speed_max / np.maximum(speed, 1e-12), velocity)
        qk, vk, t, values, times = q.copy(), v.copy(), 0.0, [], []
        for _ in range(int(math.ceil(horizon / step))):
            a = np.clip(kp * (goal - qk) - kd * vk, -a_max, a_max)
            vk = np.clip(vk + a * step, -v_max, v_max)
            qk = qk + vk * step
            t += step
            if t < after:
                continue
            _, _, P, _ = axes.at(qk)
            d = [
                _point_segment(points[i] + (latency + t) * f * u[i], P[s0], P[s1]) - RADII[part]
                for i in range(3)
                if found[i]
                for f in (1.0, scale)
                for s0, s1, _, part in SEGMENTS
            ]
            d += [P[m, 2] - max(RADII[m], RADII[min(m + 1, 3)]) - floor_z for m in (1, 2, 3)]
            values.append(min(d))
            times.append(t)
        values, times = np.array(values), np.array(times)
        assert least == pytest.approx(values.min(), abs=1e-9)
        w = np.exp(-times / discount)
        expected = math.sqrt(np.sum(w * np.maximum(enough - values, 0.0) ** 2) / w.sum())
        assert short == pytest.approx(expected, abs=1e-9)


def test_candidates_hold_the_offset_tip_pose_at_their_arm_angle(arm):
    """Every valid candidate of escape_candidates puts the tip at p + offset with the
    task's orientation, at its own arm angle, on the given branch."""
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        q = Q_TASK + rng.normal(scale=0.2, size=7)
        R, p = arm.tip_pose_matrix(q)
        branch = BRANCHES.index(arm.branch(q))
        psis = rng.uniform(-math.pi, math.pi, size=6)
        offsets = np.vstack([np.zeros(3), rng.normal(scale=0.1, size=(4, 3))])
        Q, ok = escape_candidates(arm.ik_kernel_constants, branch, q, R, p, psis, offsets)
        assert Q.shape == (30, 7) and ok.any()
        for c in np.flatnonzero(ok):
            R_c, p_c = arm.tip_pose_matrix(Q[c])
            assert np.allclose(p_c, p + offsets[c // 6], atol=1e-9)
            assert np.allclose(R_c, R, atol=1e-9)
            assert abs(math.remainder(arm.arm_angle(Q[c]) - psis[c % 6], 2 * math.pi)) < 1e-7
            assert arm.branch(Q[c]) == BRANCHES[branch]
            checked += 1
    assert checked > 500


def test_escape_directions_are_across_along_and_against_the_motion():
    points = np.array([[0.5, 0.0, 1.2], [9.0, 9.0, 9.0]])
    velocity = np.array([[0.0, 0.0, -1.0], [5.0, 0.0, 0.0]])
    D = escape_directions(points, np.array([True, False]), velocity, np.array([0.3, 0.0, 0.6]))
    assert np.allclose(D[0], 0.0)
    assert np.allclose(D[1], [-1.0, 0.0, 0.0])  # from the line through the point to the tip
    assert np.allclose(D[2], -D[1])
    assert np.allclose(D[3], [0, 0, -1]) and np.allclose(D[4], [0, 0, 1])
    assert np.allclose(D[5], [0, 0, 1]) and np.allclose(D[6], [0, 0, -1])


def test_a_retreat_moves_the_threatened_point_away_from_the_path(arm):
    """retreat_goals on random configurations with a point flying at a random point of
    the arm: each goal is within the limits, and the link point nearest the predicted
    path (the same material point, at the goal) is farther from the path by about each
    length (damped least squares, six steps); nothing found gives no goal."""
    from srs_drake.core.barrier_qp import segment_closest
    from srs_drake.tools.campaign.sampling import skeleton_point

    rng = np.random.default_rng(21)
    c, _, _ = _constants(arm, BarrierParams())
    axes = ArmAxes(arm)
    lo, hi = np.asarray(arm.q_lower) + 0.05, np.asarray(arm.q_upper) - 0.05
    lengths = np.array([0.15, 0.3])
    gained = []
    for _ in range(300):
        q = np.clip(Q_TASK + rng.normal(scale=0.3, size=7), lo, hi)
        target = skeleton_point(arm.points(q), rng.uniform(0.3, 0.95))
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        point = target + 0.4 * direction
        velocity = -direction * rng.uniform(0.5, 1.5)
        end = point + 0.5 * velocity
        goals = retreat_goals(
            q, c, point[None], np.array([True]), velocity[None], 0.5, 3.0, lengths, lo, hi
        )
        assert goals.shape == (2, 7) and np.isfinite(goals).all()
        assert np.all(goals >= lo - 1e-12) and np.all(goals <= hi + 1e-12)
        P = axes.at(q)[2]
        near = []
        for a, b, _, part in SEGMENTS:
            s_, t_ = segment_closest(P[a], P[b], point, end)
            x = point + t_ * (end - point)
            near.append((np.linalg.norm(P[a] + s_ * (P[b] - P[a]) - x) - RADII[part], a, b, s_))
        _, a, b, s_ = min(near)

        def distance(qq, a=a, b=b, s_=s_, point=point, end=end):  # the material point's
            Pq = axes.at(qq)[2]  # distance from the path
            return _point_segment(Pq[a] + s_ * (Pq[b] - Pq[a]), point, end)

        before = distance(q)
        gained.append([distance(g) - before for g in goals])
    gained = np.array(gained)
    # Most retreats gain at least 80 % of their length (a joint limit, the path's end or
    # a point near the shoulder may take the rest); none brings the point closer.
    assert np.mean(gained >= 0.8 * lengths) >= 0.8, np.mean(gained >= 0.8 * lengths)
    assert gained.min() >= -1e-6
    nothing = retreat_goals(
        Q_TASK,
        c,
        np.zeros((1, 3)),
        np.array([False]),
        np.zeros((1, 3)),
        0.5,
        3.0,
        lengths,
        lo,
        hi,
    )
    assert np.isnan(nothing).all()


def _plan(arm, **settings):
    from srs_drake.core.barrier_plans import EscapePlan

    params = BarrierParams(plan="escape", **settings)
    c, _, _ = _constants(arm, params)
    return EscapePlan(arm, c, params)


def test_with_nothing_in_view_or_far_and_still_the_plan_is_the_task(arm):
    R, p = arm.tip_pose_matrix(Q_TASK)
    task = pack_pose(p, R, arm.arm_angle(Q_TASK))
    plan = _plan(arm)
    none = np.zeros((1, 3))
    psi, q_ref, pose, escaping = plan.plan(Q_TASK, np.zeros(7), task, none, [False], none)
    assert not escaping and np.allclose(pose, task)
    assert np.allclose(q_ref, Q_TASK, atol=1e-9)
    far = np.array([[0.3, 1.2, 0.6]])
    for _ in range(5):
        psi, q_ref, pose, escaping = plan.plan(Q_TASK, np.zeros(7), task, far, [True], none)
        assert not escaping and np.allclose(q_ref, Q_TASK, atol=1e-9)


def test_an_obstacle_flying_at_the_arm_is_escaped_from(arm):
    """A point flying at a random point of the arm at 0.5-1.5 m/s, seen 0.3-0.5 m away:
    the plan moves (an arm angle or a tip offset other than the task's) to a goal whose
    rollout keeps more clearance than staying, in most such draws, and never to a goal
    with less."""
    from srs_drake.tools.campaign.sampling import skeleton_point

    rng = np.random.default_rng(35)
    R, p = arm.tip_pose_matrix(Q_TASK)
    task = pack_pose(p, R, arm.arm_angle(Q_TASK))
    params = BarrierParams(plan="escape")
    c, _, _ = _constants(arm, params)
    pr = np.array([200.0, 30.0, 0.025, 0.5, params.latency, 3.0, 2.0, 0.0])
    moved = 0
    for _ in range(40):
        plan = _plan(arm)
        target = skeleton_point(arm.points(Q_TASK), rng.uniform(0.3, 0.9))
        direction = rng.normal(size=3)
        direction[2] = abs(direction[2])
        direction /= np.linalg.norm(direction)
        point = target + rng.uniform(0.3, 0.5) * direction
        velocity = -rng.uniform(0.5, 1.5) * direction
        found = np.array([True])
        _, q_ref, _, escaping = plan.plan(
            Q_TASK, np.zeros(7), task, point[None], found, velocity[None]
        )
        args = (c, point[None], found, velocity[None], pr, 0.02, 0.05, 0.15)
        _, stay = rollout_clearance(Q_TASK, np.zeros(7), Q_TASK, *args)
        _, go = rollout_clearance(Q_TASK, np.zeros(7), q_ref, *args)
        assert go <= stay + 1e-12
        moved += escaping and go < stay
    assert moved >= 30


@pytest.mark.slow
def test_on_the_elbow_experiment_the_escape_plan_avoids_within_the_budget():
    from srs_drake.assembly.scenario import Overrides, Scenario, load_scenario
    from srs_drake.assembly.simulate import run_method

    scenario = Overrides(["barrier.plan=escape"]).apply(
        load_scenario("elbow"), Scenario, "test", ValueError
    )
    _, _, m = run_method(scenario, "path-barrier", progress=False)
    assert m["all_finite"] and not m["collided"]
    assert m["min_clearance_m"] >= 0.05
    assert m["max_commanded_acceleration_ratio"] <= 1.0 + 1e-9
    assert m["max_joint_speed_ratio"] <= 1.0 + 1e-6
