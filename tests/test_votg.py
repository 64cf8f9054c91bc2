"""The corrected vOTG: its guarantees P1-P12 (stated test by test) as seeded randomised
property tests (>= 300 cases each), the printed Algorithm 1's defects, and bad input."""

import math

import numpy as np
import pytest

from srs_drake.core.pose_otg import PoseOtg, VotgConfig
from srs_drake.core.so3 import rotation_exp, rotation_log
from srs_drake.core.votg import vector_norm, votg_step
from srs_drake.core.votg_groups import LinearGroup, OrientationGroup, paper_algorithm1

CASES = 300
DT = 1e-3


def run_linear(g, targets=None, max_ticks=20000, limit_changes=None):
    """Steps a LinearGroup until it stops; targets / limit_changes: {tick: value}.
    Returns arrays P (ticks+1, n), V (ticks+1, n), a per tick, moving flags."""
    P, V, A, M = [list(g.P)], [list(g.V)], [], []
    for k in range(max_ticks):
        if targets and k in targets:
            g.set_target(targets[k])
        if limit_changes and k in limit_changes:
            g.set_limits(*limit_changes[k])
        A.append(g.a)
        p, v, moving = g.step()
        P.append(list(p))
        V.append(list(v))
        M.append(moving)
        if not moving and not (targets and any(t > k for t in targets)):
            break
    return np.array(P), np.array(V), np.array(A), np.array(M)


def random_case(rng, n=None):
    n = n or int(rng.choice([1, 2, 3, 7]))
    P0 = rng.uniform(-1, 1, n)
    target = P0 + rng.normal(0, 1, n) * rng.uniform(0.005, 0.3)
    a_max = rng.uniform(0.5, 5.0)
    v_max = rng.choice([math.inf, rng.uniform(0.05, 1.0)])
    return P0, target, a_max, v_max


def rest_to_rest_time(D, a_max, v_max):
    if v_max * v_max >= D * a_max:  # bang-bang
        return 2.0 * math.sqrt(D / a_max)
    return D / v_max + v_max / a_max


# ---------------------------------------------------------------- P1, P2 under stress


@pytest.mark.parametrize("period", [1, 120])
def test_p1_p2_acceleration_and_speed_bounds_with_changing_targets(period):
    """|V' - V| <= a (1 + 1e-9) every tick and |V'| <= max(v, |V| - a), with a new
    random target every `period` ticks, random initial velocity and mid-motion limit
    changes; the emitted command's own second difference obeys the same bound."""
    rng = np.random.default_rng(100 + period)
    worst_acc = worst_speed = 0.0
    for _ in range(CASES):
        P0, _, a_max, v_max = random_case(rng)
        n = P0.size
        g = LinearGroup(P0, a_max, DT, v_max)
        g.V = list(rng.normal(0, 1, n) * rng.uniform(0, 1.5) * DT)  # random initial V
        g.moving = True
        ticks = 600
        targets = {k: P0 + rng.normal(0, 0.2, n) for k in range(0, ticks, period)}
        changes = {
            int(rng.integers(1, ticks)): (rng.uniform(0.5, 5.0), rng.uniform(0.05, 2.0))
            for _ in range(2)
        }
        v_in_force = []
        P, V, A = [list(g.P)], [list(g.V)], []
        for k in range(ticks):
            if k in targets:
                g.set_target(targets[k])
            if k in changes:
                g.set_limits(*changes[k])
            A.append(g.a)
            v_in_force.append(g.v)
            p, v, _ = g.step()
            P.append(list(p))
            V.append(list(v))
        P, V, A = np.array(P), np.array(V), np.array(A)
        dV = np.linalg.norm(np.diff(V, axis=0), axis=1)
        worst_acc = max(worst_acc, (dV / A).max())
        # Over the speed limit the pursuit rule turns and brakes at once, so the speed
        # never grows there (|V'| <= max(v, |V|)); the strict P2 is tested collinearly.
        speed = np.linalg.norm(V, axis=1)
        allowed = np.maximum(np.array(v_in_force), speed[:-1])
        worst_speed = max(worst_speed, ((speed[1:] - allowed) / A).max())
        # Second difference of the emitted positions (round-off allowance 1e-15).
        d2 = np.linalg.norm(np.diff(P[1:], 2, axis=0), axis=1)
        assert np.all(d2 <= A[2:] * (1 + 1e-9) + 1e-15)
    assert worst_acc <= 1 + 1e-9, worst_acc
    assert worst_speed <= 1e-9, worst_speed


def test_p2_a_lowered_speed_limit_brakes_at_full_deceleration():
    """Strict P2 on a straight motion: after v_max is cut mid-motion the speed falls by
    exactly a per tick until it is within the new limit: |V'| <= max(v, |V| - a)."""
    rng = np.random.default_rng(102)
    for _ in range(CASES):
        P0, target, a_max, _ = random_case(rng, n=3)
        target = P0 + (target - P0) / np.linalg.norm(target - P0) * rng.uniform(0.5, 1.5)
        g = LinearGroup(P0, a_max, DT, 1.0)
        g.set_target(target)
        for _ in range(int(rng.integers(200, 600))):
            g.step()
        g.set_limits(a_max, rng.uniform(0.01, 0.2))
        speeds = [np.linalg.norm(g.V)]
        for _ in range(3000):
            if not g.step()[2] or speeds[-1] <= g.v * (1 + 1e-9):  # braked down: done
                break
            speeds.append(np.linalg.norm(g.V))
        s = np.array(speeds)
        assert np.all(s[1:] <= np.maximum(g.v, s[:-1] - g.a) * (1 + 1e-9) + 1e-18)


# ---------------------------------------------------------------- P3, P4, P6, P7 from rest


def test_p3_p4_p6_p7_rest_to_rest():
    """Exact stop, arrival by ceil(T*/dt), stop 2 ticks later, no overshoot, no backwards
    step, the tangential acceleration changes sign at most once."""
    rng = np.random.default_rng(3)
    for _ in range(CASES):
        P0, target, a_max, v_max = random_case(rng)
        g = LinearGroup(P0, a_max, DT, v_max)
        g.set_target(target)
        P, V, A, M = run_linear(g)
        assert not M[-1]
        assert np.array_equal(P[-1], target) and not np.any(V[-1])
        D = np.linalg.norm(target - P0)
        arrival = int(np.flatnonzero(np.all(P == target, axis=1))[0])
        assert arrival <= math.ceil(rest_to_rest_time(D, a_max, v_max) / DT - 1e-9)
        assert len(M) <= arrival + 2
        u = (target - P0) / D
        progress = (P - P0) @ u
        assert progress.max() <= D * (1 + 1e-12)  # P6: no overshoot
        assert np.all(V @ u >= -1e-15)  # no step away from the target
        acc = np.diff(V, axis=0) @ u
        signs = np.sign(acc[np.abs(acc) > 1e-6 * g.a])
        assert np.count_nonzero(np.diff(signs)) <= 1  # P7


def test_p3_edge_cases_stop_without_nan():
    for P0, target, V0 in [
        ([0.0], [0.0], [0.0]),  # at rest on the target
        ([1.0, 2.0], [1.0, 2.0], [0.3, -0.2]),  # on the target but moving
        ([0.0, 0.0, 0.0], [1e-14, 0.0, 0.0], [0.0, 0.0, 0.0]),  # within tol
    ]:
        p, v = P0, V0
        for _ in range(2000):
            p, v, moving = votg_step(target, p, v, 2.0, DT, 0.5)
            assert all(math.isfinite(x) for x in p + v)
            if not moving:
                break
        assert not moving and p == list(target) and v == [0.0] * len(p)


# ---------------------------------------------------------------- P5 straightness


def test_p5_straight_line_from_rest():
    rng = np.random.default_rng(5)
    for _ in range(CASES):
        P0, target, a_max, v_max = random_case(rng, n=3)
        g = LinearGroup(P0, a_max, DT, v_max)
        g.set_target(target)
        P, *_ = run_linear(g)
        D = np.linalg.norm(target - P0)
        u = (target - P0) / D
        rel = P - P0
        perp = rel - np.outer(rel @ u, u)
        assert np.linalg.norm(perp, axis=1).max() <= 1e-12 * D + 1e-15


# ---------------------------------------------------------------- P8, P9, P10


def test_p8_resending_the_same_target_is_bit_identical():
    rng = np.random.default_rng(8)
    for _ in range(CASES):
        P0, target, a_max, v_max = random_case(rng)
        a = LinearGroup(P0, a_max, DT, v_max)
        b = LinearGroup(P0, a_max, DT, v_max)
        a.set_target(target)
        b.set_target(target)
        Pa, *_ = run_linear(a)
        Pb, *_ = run_linear(b, targets={k: target.copy() for k in range(0, len(Pa), 120)})
        assert np.array_equal(Pa, Pb[: len(Pa)])


def test_p9_scale_invariance():
    rng = np.random.default_rng(9)
    for _ in range(CASES):
        P0, target, a_max, v_max = random_case(rng)
        V0 = rng.normal(0, 0.3, P0.size)
        k = float(rng.uniform(0.1, 10.0))
        runs = []
        for s in (1.0, k):
            g = LinearGroup(P0 * s, a_max * s, DT, v_max * s)
            g.V = list(V0 * DT * s)
            g.moving = True
            g.set_target(target * s)
            runs.append(run_linear(g)[0])
        assert runs[0].shape == runs[1].shape
        scale = np.abs(runs[0]).max()
        assert np.abs(runs[1] / k - runs[0]).max() <= 1e-12 * scale


def test_p10_collinear_backwards_jump_is_near_the_1d_optimum():
    rng = np.random.default_rng(10)
    worst = 0.0
    for _ in range(CASES):
        a_max = rng.uniform(1.0, 4.0)
        v0 = rng.uniform(0.1, 0.6)
        D = rng.uniform(0.05, 0.3)
        u = rng.normal(0, 1, 3)
        u /= np.linalg.norm(u)
        g = LinearGroup(np.zeros(3), a_max, DT)
        g.V = list(v0 * DT * u)
        g.moving = True
        g.set_target(-D * u)  # behind the current velocity
        P, *_ = run_linear(g)
        arrival = int(np.flatnonzero(np.all(P == -D * u, axis=1))[0])
        t_brake = v0 / a_max
        t_opt = t_brake + 2.0 * math.sqrt((D + v0 * v0 / (2 * a_max)) / a_max)
        worst = max(worst, arrival * DT / t_opt)
    assert worst <= 1.005, worst


# ---------------------------------------------------------------- P11 orientation


def random_rotation(rng):
    q = rng.normal(0, 1, 4)
    q /= np.linalg.norm(q)
    return np.array(
        rotation_exp(
            2 * np.arccos(np.clip(q[0], -1, 1)) * q[1:] / max(np.linalg.norm(q[1:]), 1e-300)
        )
    ).reshape(3, 3)


def test_rotation_log_exp_round_trip_at_every_angle():
    rng = np.random.default_rng(110)
    for angle in list(rng.uniform(0, math.pi, 2000)) + [0.0, 1e-12, math.pi - 1e-9, math.pi]:
        axis = rng.normal(0, 1, 3)
        axis /= np.linalg.norm(axis)
        w = angle * axis
        w2 = np.array(rotation_log(rotation_exp(w)))
        R1, R2 = np.array(rotation_exp(w)), np.array(rotation_exp(w2))
        assert np.abs(R1 - R2).max() < 1e-12
        assert abs(np.linalg.norm(w2) - angle) < 1e-9


def run_orientation(g, max_ticks=20000):
    R, W, M = [np.array(g.R)], [list(g.V)], []
    for _ in range(max_ticks):
        r, w, moving = g.step()
        R.append(np.array(r))
        W.append(list(w))
        M.append(moving)
        if not moving:
            break
    return np.array(R), np.array(W), np.array(M)


def test_p11_orientation_bound_stop_time_and_geodesic():
    rng = np.random.default_rng(11)
    for _ in range(CASES):
        R0 = random_rotation(rng)
        R_t = random_rotation(rng)
        a_max = rng.uniform(4.0, 30.0)  # fast moves: the properties do not depend on it
        v_max = rng.choice([math.inf, rng.uniform(1.0, 6.0)])
        g = OrientationGroup(R0, a_max, DT, v_max)
        g.set_target(R_t)
        e0 = np.array(rotation_log(tuple((R_t @ R0.T).ravel())))
        angle = np.linalg.norm(e0)
        axis = e0 / angle
        R, W, M = run_orientation(g)
        assert not M[-1] and np.array_equal(R[-1], R_t.ravel())  # P3: exact stop
        dW = np.linalg.norm(np.diff(W, axis=0), axis=1)
        assert dW.max() <= g.a * (1 + 1e-9)  # P1
        arrival = int(np.flatnonzero(np.all(R == R_t.ravel(), axis=1))[0])
        assert arrival <= math.ceil(rest_to_rest_time(angle, a_max, v_max) / DT - 1e-9)
        for Rk in R[:: max(1, len(R) // 50)]:  # P5: on the geodesic
            w = np.array(rotation_log(tuple((Rk.reshape(3, 3) @ R0.T).ravel())))
            assert np.linalg.norm(np.cross(w, axis)) <= 1e-12 * max(1.0, angle) + 1e-15


@pytest.mark.parametrize("angle", [math.pi, math.pi - 1e-9])
def test_p11_half_turn_converges_without_axis_flips(angle):
    rng = np.random.default_rng(111)
    for _ in range(CASES):
        axis = rng.normal(0, 1, 3)
        axis /= np.linalg.norm(axis)
        R0 = random_rotation(rng)
        R_t = np.array(rotation_exp(angle * axis)).reshape(3, 3) @ R0
        g = OrientationGroup(R0, 40.0, DT)
        g.set_target(R_t)
        g.step()
        first = np.array(g.remaining())
        first /= np.linalg.norm(first)
        for _ in range(5000):
            rem = np.array(g.remaining())
            if np.linalg.norm(rem) > 1e-6:
                assert rem @ first / np.linalg.norm(rem) > 1 - 1e-9  # same axis
            if not g.step()[2]:
                break
        assert not g.moving and np.array_equal(np.array(g.R), R_t.ravel())


# ---------------------------------------------------------------- P12 and the pose generator


def random_pose(rng):
    return rng.uniform(-0.5, 0.5, 3), random_rotation(rng), rng.uniform(-2, 2)


def test_p12_synchronized_mode_arrives_together_within_each_limit():
    rng = np.random.default_rng(12)
    for _ in range(CASES):
        p0, R0, psi0 = random_pose(rng)
        p1, R1, psi1 = random_pose(rng)
        lim = VotgConfig(18.0, 1.5, 36.0, 4.5, 36.0, 4.5)  # 9x the defaults: fewer ticks
        otg = PoseOtg(p0, R0, psi0, lim, DT, synchronized=True)
        otg.set_target(p1, R1, psi1)
        stops = {}
        Vs = {"p": [list(otg.position.V)], "R": [list(otg.orientation.V)], "psi": [[0.0]]}
        for k in range(20000):
            otg.step()
            Vs["p"].append(list(otg.position.V))
            Vs["R"].append(list(otg.orientation.V))
            Vs["psi"].append(list(otg.arm_angle.V))
            for name, grp in (("p", otg.position), ("R", otg.orientation), ("psi", otg.arm_angle)):
                if not grp.moving and name not in stops:
                    stops[name] = k
            if not otg.moving:
                break
        assert len(set(stops.values())) == 1, stops
        for name, grp in (("p", otg.position), ("R", otg.orientation), ("psi", otg.arm_angle)):
            dV = np.linalg.norm(np.diff(np.array(Vs[name]), axis=0), axis=1)
            assert dV.max() <= grp.a * (1 + 1e-9), name
        assert otg.position.P == list(p1) and otg.arm_angle.P == [psi1]
        assert np.array_equal(np.array(otg.orientation.R), R1.ravel())


def test_independent_groups_keep_their_own_limits_and_arrive_at_different_times():
    rng = np.random.default_rng(13)
    spreads = []
    for _ in range(50):
        p0, R0, psi0 = random_pose(rng)
        p1, R1, psi1 = random_pose(rng)
        otg = PoseOtg(p0, R0, psi0)
        otg.set_target(p1, R1, psi1)
        stop = {}
        for k in range(20000):
            otg.step()
            for name, grp in (("p", otg.position), ("R", otg.orientation), ("psi", otg.arm_angle)):
                if not grp.moving:
                    stop.setdefault(name, k)
            if not otg.moving:
                break
        spreads.append(max(stop.values()) - min(stop.values()))
        assert np.linalg.norm(otg.position.velocity) == 0.0
    assert np.mean(spreads) > 10  # the paper's groups are not synchronised


def test_speed_scale_slows_every_group_and_is_reported():
    p0, R0, psi0 = np.zeros(3), np.eye(3), 0.0
    full = PoseOtg(p0, R0, psi0)
    slow = PoseOtg(p0, R0, psi0)
    for o in (full, slow):
        o.set_target([0.3, 0.0, 0.0], np.array(rotation_exp([0, 0, 1.0])).reshape(3, 3), 1.0)
    for _ in range(300):
        full.step()
        slow.step(0.5)
    assert np.linalg.norm(slow.position.velocity) <= 0.5 * 0.5 + 1e-12
    assert abs(slow.arm_angle.velocity[0]) <= 0.5 * 1.5 + 1e-12
    assert slow.position.P[0] < full.position.P[0]
    assert slow.scaled_ticks == 300 and full.scaled_ticks == 0
    # With the scale, the bound holds relative to the scaled velocity.
    V_before = np.array(slow.position.V)
    slow.step(0.8)
    assert np.linalg.norm(np.array(slow.position.V) - 0.8 * V_before) <= slow.position.a * (
        1 + 1e-9
    )


# ---------------------------------------------------------------- the compiled norm


def test_vector_norm_is_math_hypot_bit_for_bit():
    """The synchronised step's norm (compiled) must equal CPython's correctly rounded
    math.hypot, which the Python step used: 30,000 vectors of 2, 3 and 7 components over
    400 decades, with components of mixed size, plus the special values."""
    rng = np.random.default_rng(17)
    for n in (2, 3, 7):
        size = 10.0 ** rng.uniform(-200.0, 200.0, (10000, 1))
        spread = rng.uniform(0.0, 1.0, (10000, n)) ** rng.integers(1, 12, (10000, 1))
        for row in rng.normal(0.0, 1.0, (10000, n)) * size * spread:
            assert vector_norm(row) == math.hypot(*row.tolist()), row
    specials = [
        [3.0, 4.0],
        [0.0, 0.0, 0.0],
        [-0.0, 2.5],
        [1e-310, 3e-310, 2e-320],
        [1e308, 1e308],
        [math.inf, math.nan],
        [math.nan, 1.0],
        [7.0],
    ]
    for row in specials:
        a, b = vector_norm(np.array(row)), math.hypot(*row)
        assert a == b or (math.isnan(a) and math.isnan(b)), row


# ---------------------------------------------------------------- the printed Algorithm 1


def test_paper_algorithm1_overshoots_and_takes_twice_the_acceleration():
    """Why the algorithm was corrected: with only line 25 repaired, a 0.1 m move at
    2 m/s^2 overshoots by ~98 %, its line-26 update makes the command's second difference
    2 a_limit, and after 30 s it still has not settled; the corrected rule stops exactly
    within ceil(T*/dt) ticks with a second difference of a."""
    a = 2.0 * DT * DT
    P, V, moving, trace = [0.0], [0.0], True, [0.0]
    for _ in range(30000):
        P, V, moving = paper_algorithm1([0.1], P, V, a)
        trace.append(P[0])
        if not moving:
            break
    trace = np.array(trace)
    assert (trace.max() - 0.1) / 0.1 > 0.9  # overshoot of more than 90 %
    assert np.abs(np.diff(trace, 2)).max() / a > 1.99  # 2 a_limit
    assert moving and np.ptp(trace[-5000:]) > 0.01  # still oscillating after 25 s
    g = LinearGroup([0.0], 2.0, DT)
    g.set_target([0.1])
    fixed, *_ = run_linear(g)
    assert fixed.max() == 0.1 and np.abs(np.diff(fixed[:, 0], 2)).max() <= a * (1 + 1e-9)
    assert len(fixed) - 1 <= math.ceil(2 * math.sqrt(0.1 / 2.0) / DT) + 2


def test_paper_algorithm1_as_printed_would_divide_by_zero_at_rest():
    """Line 25 as printed, V_i / |V_i|, is NaN on the first tick from rest."""
    with np.errstate(invalid="ignore"):
        V = np.zeros(3)
        direction = V / np.linalg.norm(V)
    assert np.isnan(direction).all()


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"a_max": 0.0}, "a_max"),
        ({"a_max": -1.0}, "a_max"),
        ({"a_max": float("nan")}, "a_max"),
        ({"v_max": -0.1}, "v_max"),
        ({"v_max": float("nan")}, "v_max"),
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"position": [0.0, float("nan"), 0.0]}, "position"),
        ({"target": [0.0, 0.0]}, "target"),
        ({"velocity": [float("inf"), 0, 0]}, "velocity"),
    ],
)
def test_votg_step_refuses_bad_arguments_by_name(kwargs, name):
    args = {
        "target": [1.0, 0, 0],
        "position": [0.0] * 3,
        "velocity": [0.0] * 3,
        "a_max": 2.0,
        "dt": DT,
        "v_max": 0.5,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        votg_step(**args)


def test_groups_refuse_bad_limits_at_construction():
    with pytest.raises(ValueError, match="a_max"):
        LinearGroup([0.0], 0.0)
    with pytest.raises(ValueError, match="dt"):
        OrientationGroup(np.eye(3), 1.0, dt=-1.0)
    with pytest.raises(ValueError, match="not a rotation"):
        OrientationGroup(np.eye(3) * 2.0, 1.0)
    with pytest.raises(ValueError, match="orientation_v_max"):
        VotgConfig(orientation_v_max=-1.0)
    with pytest.raises(ValueError, match="tol"):
        LinearGroup([0.0], 1e-9, dt=1e-3)  # a = 1e-15 per tick is below 1000 tol


def test_compiled_pose_step_equals_its_source_run_by_the_interpreter():
    """vector_otg_tick and pose_step compiled against the same functions run by the
    interpreter (py_func; they call the compiled group steps), bit for bit, over random
    targets, bad targets, speed scales and holds, in both modes: 2 x 3000 ticks."""
    from srs_drake.core.pose_otg import VotgConfig, pose_step, vector_otg_tick

    rng = np.random.default_rng(41)
    for sync in (False, True):
        otg = PoseOtg([0.1, 0.2, 0.3], np.eye(3), 0.2, VotgConfig(synchronized=sync))
        states = [(otg.command.copy(), otg.rest.copy()) for _ in range(2)]
        target = np.r_[otg.command]
        for k in range(3000):
            if k % 150 == 0:
                R = np.array(rotation_exp(rng.normal(0.0, 1.0, 3))).ravel()
                target = np.r_[rng.normal(0.0, 0.2, 3), R, rng.normal(0.0, 1.0)]
                if k % 750 == 0:
                    target[5] = np.nan
            scale = float(rng.choice([1.0, 1.0, 0.7, 0.0, 1.3, np.nan]))
            for fn, (command, rest) in zip((vector_otg_tick, vector_otg_tick.py_func), states):
                fn(command, rest, otg.settings, target, True, scale, 1e-6)
            (c1, r1), (c2, r2) = states
            assert np.array_equal(c1, c2) and np.array_equal(r1, r2), k
            pose_step.py_func(c2, r2, otg.settings, 0.5)  # the step alone, interpreted
            pose_step(c1, r1, otg.settings, 0.5)
            assert np.array_equal(c1, c2) and np.array_equal(r1, r2), k
