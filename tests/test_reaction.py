"""The RVG math: eq. (2), each rectification moves the point it
protects away, modes, no-obstacle, degenerate inputs, the paper's printed signs, the
feasibility step and bad input. Seeded, thousands of random cases."""

import math

import numpy as np
import pytest

from srs_drake.core.feasibility import branch_limits, feasible_target, path_is_feasible
from srs_drake.core.geometry import closest_point_on_triangle
from srs_drake.core.reaction import (
    RvgParams,
    RvgState,
    combine_reactions,
    reaction,
    repulsive_magnitude,
    update_target,
)
from srs_drake.core.so3 import axis_angle_matrix
from srs_drake.kinematics import SrsArm

ARM = SrsArm()


def random_config(rng, margin=0.25):
    while True:
        q = rng.uniform(ARM.q_lower + margin, ARM.q_upper - margin)
        if abs(q[1]) > 0.2 and abs(q[5]) > 0.2 and abs(q[3]) > 0.4:
            return q


def pose_of(q):
    R, p = ARM.tip_pose_matrix(q)
    return p, R, ARM.arm_angle(q)


# ---------------------------------------------------------------- eq. (2)


def test_repulsive_magnitude_values_cutoffs_and_monotonicity():
    D, rho = 0.8, 0.25
    p = lambda d: repulsive_magnitude(d, D, rho, "printed")  # noqa: E731
    n = lambda d: repulsive_magnitude(d, D, rho, "normalized")  # noqa: E731
    assert p(0.0) == pytest.approx(D * (0.5 + 0.5 * math.tanh(4 * rho)))
    assert p(rho / 2) == pytest.approx(D / 2)
    assert p(rho) == pytest.approx(0.0954, abs=1e-4)  # the printed eq. (2) at d = rho
    assert n(0.0) == pytest.approx(D, rel=1e-3) and n(rho / 2) == pytest.approx(D / 2)
    assert n(rho) == 0.0  # beyond its cut-off 7 rho / 8 (D_max tanh form: 2.7e-4 m)
    # The shapes agree at rho = 1 m, the only value the paper plots.
    d = np.linspace(0, 2, 401)
    np.testing.assert_allclose(
        repulsive_magnitude(d, 2.0, 1.0, "printed"),
        repulsive_magnitude(d, 2.0, 1.0, "normalized"),
        atol=1e-15,
    )
    # Cut-offs: exactly zero beyond rho/2 + 3/8 (printed) and 7 rho / 8 (normalized).
    assert p(rho / 2 + 3 / 8 + 1e-9) == 0.0 and p(rho / 2 + 3 / 8 - 1e-3) > 0.0
    assert n(7 * rho / 8 + 1e-9) == 0.0 and n(7 * rho / 8 - 1e-3) > 0.0
    assert RvgParams().cutoff_distance() == pytest.approx(0.5)
    for shape in ("printed", "normalized"):
        v = repulsive_magnitude(np.linspace(-0.1, 3, 5000), D, rho, shape)
        assert np.all(np.isfinite(v)) and np.all(np.diff(v) <= 0.0)


# ---------------------------------------------------------------- each rectification alone


def obstacle_near(rng, point, radius, inner=0.0):
    u = rng.normal(0, 1, 3)
    return point + u / np.linalg.norm(u) * rng.uniform(inner, radius)


def test_rv_t_always_moves_the_tip_away():
    rng = np.random.default_rng(1)
    for tip_point in ("segment", "tip"):
        params = RvgParams(tip_point=tip_point)
        for _ in range(3000):
            q = random_config(rng)
            pts = ARM.points(q)
            R, _ = ARM.tip_pose_matrix(q)
            O = obstacle_near(rng, pts["T"], 0.25)
            r = reaction(pts, R, O, params)
            T2 = pts["T"] + 1e-3 * r.dp_WT
            assert np.linalg.norm(T2 - O) > np.linalg.norm(pts["T"] - O)


def _wrist_after_rotation(pts, R_theta):
    """The wrist after turning the tool about the held tip position."""
    return pts["T"] - R_theta @ (pts["T"] - pts["W"])


def _small(r, fraction=1e-3):
    return axis_angle_matrix(r.axis, r.omega * fraction)


def _wrist_cases(rng, params, n):
    """Configurations and obstacle points with X in {A, W} and RV_T = 0."""
    cases = []
    while len(cases) < n:
        q = random_config(rng)
        pts = ARM.points(q)
        R, _ = ARM.tip_pose_matrix(q)
        O = obstacle_near(rng, pts["W"], 0.45, inner=0.36)  # RV_T = 0 needs |OT| > 0.5
        if np.linalg.norm(O - pts["T"]) <= params.cutoff_distance():
            continue
        r = reaction(pts, R, O, params)
        if r.nearest in ("A", "W") and r.omega > 0.0:
            cases.append((pts, R, O, r))
    return cases


def test_r_theta_moves_the_wrist_away_and_the_printed_axis_moves_it_closer():
    """Tip held, tip_point = 'tip', RV_T = 0, X in {A, W}, small steps: with X = W the
    fixed axis increases |W - O| in every case and the printed axis decreases it in every
    case. With X = A, mu points at the forearm's midpoint and W moves along mu's part
    normal to the tool axis, which need not lead away from O: measured 92 % here."""
    rng = np.random.default_rng(2)
    fixed = RvgParams(tip_point="tip")
    printed = RvgParams(tip_point="tip", signs="paper")
    away = {"A": 0, "W": 0}
    toward = {"A": 0, "W": 0}
    total = {"A": 0, "W": 0}
    for pts, R, O, r in _wrist_cases(rng, fixed, 2000):
        d0 = np.linalg.norm(pts["W"] - O)
        total[r.nearest] += 1
        away[r.nearest] += np.linalg.norm(_wrist_after_rotation(pts, _small(r)) - O) > d0
        rp = reaction(pts, R, O, printed)
        toward[r.nearest] += np.linalg.norm(_wrist_after_rotation(pts, _small(rp)) - O) < d0
    assert total["W"] > 1000 and total["A"] > 300
    assert away["W"] == total["W"] and toward["W"] == total["W"]
    assert away["A"] >= 0.9 * total["A"] and toward["A"] >= 0.9 * total["A"]


def _elbow_after(q, dpsi):
    R, p = ARM.tip_pose_matrix(q)
    q2 = ARM.ik_nearest((R, p), ARM.arm_angle(q) + dpsi, q)
    R2, p2 = ARM.tip_pose_matrix(q2)
    assert np.abs(p2 - p).max() < 1e-12  # tip pose held
    return ARM.points(q2)["E"]


def test_dpsi_moves_the_elbow_away_and_the_printed_sign_moves_it_closer():
    rng = np.random.default_rng(3)
    fixed, printed = RvgParams(), RvgParams(signs="paper")
    n_away = n_toward = n = 0
    while n < 2000:
        q = random_config(rng)
        pts = ARM.points(q)
        R, _ = ARM.tip_pose_matrix(q)
        O = obstacle_near(rng, pts["E"], 0.25)
        r = reaction(pts, R, O, fixed)
        if r.dpsi == 0.0:
            continue
        # Away from the degenerate in-arm-plane band, where the sign is kept (hysteresis).
        m = np.cross(pts["W"] - pts["S"], pts["E"] - pts["S"])
        cos = m @ (pts["E"] - O) / np.linalg.norm(m) / np.linalg.norm(pts["E"] - O)
        if abs(cos) < 0.05:
            continue
        n += 1
        d0 = np.linalg.norm(pts["E"] - O)
        eps = 1e-4
        n_away += np.linalg.norm(_elbow_after(q, eps * np.sign(r.dpsi)) - O) > d0
        rp = reaction(pts, R, O, printed)
        n_toward += np.linalg.norm(_elbow_after(q, eps * np.sign(rp.dpsi)) - O) < d0
    assert n_away == n
    assert n_toward >= 0.95 * n  # the printed eq. (8) picks the opposite sign


# ---------------------------------------------------------------- modes, no obstacle


def test_arm_only_mode_keeps_the_tip_pose_bit_for_bit_over_1000_updates():
    rng = np.random.default_rng(4)
    params = RvgParams(modes=("arm",))
    q = random_config(rng)
    task = pose_of(q)
    target = task
    state = RvgState()
    O = ARM.points(q)["E"] + np.array([0.05, 0.12, 0.02])
    d_start = np.linalg.norm(ARM.points(q)["E"] - O)
    for _ in range(1000):
        pts = ARM.points(q)
        r = reaction(pts, target[1], O, params, state)
        new = update_target(target, r, task, 0.0)
        assert np.array_equal(new[0], target[0]) and np.array_equal(new[1], target[1])
        target = new
        try:
            q_new = ARM.ik_nearest((target[1], target[0]), target[2], q)
        except ValueError:
            break
        if not ARM.within_limits(q_new):
            break
        q = q_new
    assert np.array_equal(target[0], task[0]) and np.array_equal(target[1], task[1])
    assert np.linalg.norm(ARM.points(q)["E"] - O) > d_start + 0.05


def test_no_obstacle_within_the_cutoff_changes_nothing():
    rng = np.random.default_rng(5)
    params = RvgParams()
    for _ in range(2000):
        q = random_config(rng)
        pts = ARM.points(q)
        R, _ = ARM.tip_pose_matrix(q)
        # A point farther than the cut-off from every point of the arm.
        u = rng.normal(0, 1, 3)
        O = pts["S"] + u / np.linalg.norm(u) * 3.0
        r = reaction(pts, R, O, params)
        assert not r.dp_WT.any() and r.omega == 0.0 and r.dpsi == 0.0
        target = pose_of(q)
        new = update_target(target, r, target, 0.0)
        assert np.array_equal(new[0], target[0]) and new[2] == target[2]
        np.testing.assert_allclose(new[1], target[1], atol=1e-15)
    # With attraction, the target only moves toward the task.
    task = pose_of(random_config(rng))
    target = pose_of(random_config(rng))
    new = update_target(target, combine_reactions([], [], params), task, 0.2)
    assert np.linalg.norm(new[0] - task[0]) == pytest.approx(
        0.8 * np.linalg.norm(target[0] - task[0])
    )


def test_degenerate_inputs_stay_finite():
    rng = np.random.default_rng(6)
    params = RvgParams()
    for _ in range(500):
        q = random_config(rng)
        pts = ARM.points(q)
        R, _ = ARM.tip_pose_matrix(q)
        for key in ("T", "E", "W", "S", "P", "A"):
            r = reaction(pts, R, pts[key].copy(), params)
            for v in (r.dp_WT, r.R_theta, r.axis, [r.dpsi, r.omega]):
                assert np.all(np.isfinite(v))
        # In the arm plane: on the S-W line's side.
        r = reaction(pts, R, 0.5 * (pts["S"] + pts["W"]), params)
        assert r.dpsi != 0.0 and np.isfinite(r.dpsi)
    stretched = np.array([0.3, 0.7, -0.4, 0.0, 0.5, 0.9, 0.2])
    pts = ARM.points(stretched)
    R, _ = ARM.tip_pose_matrix(stretched)
    r = reaction(pts, R, pts["E"] + [0.0, 0.1, 0.0], params)
    assert np.isfinite(r.dpsi) and r.dpsi != 0.0  # never 0 in the band: +1 by default


def test_psi_sign_is_latched_while_the_obstacle_is_within_reach():
    params = RvgParams()
    q = np.array([0.0, 0.7, 0.0, -1.5, 0.0, 0.8, 0.0])
    pts = ARM.points(q)
    R, _ = ARM.tip_pose_matrix(q)
    state = RvgState()
    n = np.cross(pts["W"] - pts["S"], pts["E"] - pts["S"])
    n /= np.linalg.norm(n)
    s1 = reaction(pts, R, pts["E"] - 0.1 * n, params, state).psi_sign
    s2 = reaction(pts, R, pts["E"] + 0.1 * n, params, state).psi_sign  # crossed the plane
    assert s1 == s2  # latched
    reaction(pts, R, pts["E"] + 5.0 * n, params, state)  # out of reach: unlatched
    s3 = reaction(pts, R, pts["E"] + 0.1 * n, params, state).psi_sign
    assert s3 == -s1


def test_several_points_with_weights_are_summed_and_capped():
    params = RvgParams(weights=(1.0, 0.5))
    q = np.array([0.2, 0.6, 0.1, -1.4, 0.2, 0.9, 0.1])
    pts = ARM.points(q)
    R, _ = ARM.tip_pose_matrix(q)
    O1, O2 = pts["T"] + [0.05, 0, 0], pts["T"] + [0, 0.05, 0]
    r1, r2 = reaction(pts, R, O1, params), reaction(pts, R, O2, params, index=1)
    c = combine_reactions([r1, r2], params.weights_for(2), params)
    expected = r1.dp_WT + 0.5 * r2.dp_WT
    n = np.linalg.norm(expected)
    np.testing.assert_allclose(c.dp_WT, expected * min(1.0, params.d_max / n))
    assert c.omega <= params.omega_max and abs(c.dpsi) <= params.psi_step_max
    with pytest.raises(ValueError, match="weights has 2 entries for 3"):
        params.weights_for(3)


def test_closest_point_on_triangle_against_sampling():
    rng = np.random.default_rng(7)
    for _ in range(300):
        a, b, c = rng.normal(0, 1, (3, 3))
        p = rng.normal(0, 1.5, 3)
        q = closest_point_on_triangle(a, b, c, p)
        uv = rng.uniform(0, 1, (4000, 2))
        uv[uv.sum(1) > 1] = 1 - uv[uv.sum(1) > 1]
        samples = a + uv[:, :1] * (b - a) + uv[:, 1:] * (c - a)
        assert np.linalg.norm(q - p) <= np.linalg.norm(samples - p, axis=1).min() + 1e-12


# ---------------------------------------------------------------- feasibility


def test_feasibility_keeps_targets_near_limits_and_reach_ik_feasible():
    """Large reactions near joint limits and the reach boundary: every target handed on
    has an in-limits IK solution on the branch, with the margins, along its path."""
    rng = np.random.default_rng(8)
    params = RvgParams()
    shrunk = 0
    for _ in range(300):
        q = random_config(rng, margin=0.15)
        q[rng.integers(7)] = rng.choice([-1, 1]) * (ARM.q_upper[0] - 0.12)  # near a limit
        q = np.clip(q, ARM.q_lower + 0.12, ARM.q_upper - 0.12)
        branch = ARM.branch(q)
        lo, hi = branch_limits(ARM, branch, params)
        if not (np.all(q >= lo) and np.all(q <= hi)):
            continue
        current = pose_of(q)
        # A big push outward (toward the reach limit) and a big arm-angle step.
        p, R, psi = current
        out = p / np.linalg.norm(p) * rng.uniform(0.2, 0.8)
        dpsi = rng.uniform(-2, 2)
        candidate = (p + out, R, psi + dpsi)
        pose, factor = feasible_target(ARM, branch, q, current, current, candidate, params)
        shrunk += factor < 1.0
        assert 0.0 <= factor <= 1.0
        # A shrunk target lies on the way to the candidate, by the same factor in position
        # and arm angle (not clamped in one coordinate).
        assert np.allclose(pose[0], p + factor * out, atol=1e-12)
        assert abs(pose[2] - (psi + factor * dpsi)) < 1e-12
        assert path_is_feasible(ARM, current, pose, branch, q, lo, hi, params.path_points)
    assert shrunk > 50


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rho": 0.0}, "rho"),
        ({"rho": -1.0}, "rho"),
        ({"d_max": -0.1}, "d_max"),
        ({"modes": ("tip", "elbow")}, "unknown mode"),
        ({"shape": "logistic"}, "shape"),
        ({"weights": (1.0, float("nan"))}, "weights"),
        ({"attraction": 1.5}, "attraction"),
    ],
)
def test_bad_parameters_are_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RvgParams(**kwargs)


def test_nan_obstacle_point_is_refused():
    q = np.array([0.2, 0.6, 0.1, -1.4, 0.2, 0.9, 0.1])
    with pytest.raises(ValueError, match="p_WO"):
        reaction(ARM.points(q), ARM.tip_pose_matrix(q)[0], [np.nan, 0, 0], RvgParams())


def test_compiled_path_check_equals_the_check_point_by_point():
    """path_is_feasible (compiled) against its definition written out here with the public
    IK, point by point on the straight path (position line, orientation geodesic, psi
    line): the same verdict on 1,500 random paths of two arms, about half of them
    feasible, long and short, across limits and singular arm angles."""
    from srs_drake.core.so3 import exp_matrix, log_matrix
    from srs_drake.kinematics import IkError

    params = RvgParams()
    rng = np.random.default_rng(12)
    arms = [SrsArm(), SrsArm(a_se=0.02, a_ew=-0.015)]
    verdicts = []
    for k in range(1500):
        arm = arms[k % 2]
        q = rng.uniform(arm.q_lower * 0.9, arm.q_upper * 0.9)
        branch = arm.branch(q)
        R0, p0 = arm.tip_pose_matrix(q)
        s0 = arm.arm_angle(q)
        p1 = p0 + rng.normal(0.0, 0.05 * (1 + k % 4), 3)
        R1 = exp_matrix(rng.normal(0.0, 0.2, 3)) @ R0
        s1 = s0 + rng.normal(0.0, 0.3 * (1 + k % 3))
        lo, hi = branch_limits(arm, branch, params)
        n = params.path_points
        expected, q_prev = True, q
        w = log_matrix(R1 @ R0.T)
        for i in range(1, n + 2):
            f = i / (n + 1)
            R = exp_matrix(f * w) @ R0
            try:
                qi = np.array(
                    arm.ik_on_branch(R, p0 + f * (p1 - p0), s0 + f * (s1 - s0), branch, q_prev)
                )
            except IkError:
                expected = False
                break
            if not (np.all(qi >= lo) and np.all(qi <= hi)) or np.abs(qi - q_prev).max() > 1.0:
                expected = False
                break
            q_prev = qi
        got = path_is_feasible(arm, (p0, R0, s0), (p1, R1, s1), branch, q, lo, hi, n)
        assert got == expected, k
        verdicts.append(got)
    assert 0.3 < np.mean(verdicts) < 0.7
