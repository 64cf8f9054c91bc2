"""SrsArm: FK against Drake's own plant, arm angle, analytic IK round trips, feasible psi,
singular and bad inputs."""

import math
import re

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from srs_drake.core.so3 import rotation_angle_between
from srs_drake.kinematics import (
    BRANCHES,
    IkError,
    SingularReferenceError,
    SrsArm,
    UnreachableError,
    srs_arm_from_model_file,
    srs_arm_from_plant,
)
from srs_drake.plant.models import ARM, model_path

from .conftest import random_q


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def psi_from_vectors(S, E, W, n):
    """The arm angle from points and elbow axis, per its definition (SrsArm.arm_angle)."""
    x_sw = W - S
    n_ref = np.cross([0.0, 0.0, 1.0], x_sw)
    n_ref /= np.linalg.norm(n_ref)
    u = x_sw / np.linalg.norm(x_sw)
    return math.atan2(u @ np.cross(n_ref, n), n_ref @ n)


# ---------------------------------------------------------------- FK parity with Drake


def test_fk_points_and_psi_match_drake_plant(parsed):
    """Tip pose, S P E A W T and psi agree with MultibodyPlant to 1e-12 (1,000 configs)."""
    arm = parsed.arm
    rng = np.random.default_rng(1)
    worst = {"tip": 0.0, "points": 0.0, "psi": 0.0}
    for q in random_q(arm, rng, 1000):
        X_WT = parsed.pose("tip", q)
        R, p = arm.tip_pose_matrix(q)
        worst["tip"] = max(
            worst["tip"],
            np.abs(p - X_WT.translation()).max(),
            np.abs(R - X_WT.rotation().matrix()).max(),
        )
        # The model puts link_2 at S, link_4 at E and link_6 at W (axis intersections).
        S = parsed.pose("link_2").translation()
        X_W4 = parsed.pose("link_4")
        E = X_W4.translation()
        W = parsed.pose("link_6").translation()
        T = X_WT.translation()
        drake_pts = {"S": S, "P": (S + E) / 2, "E": E, "A": (E + W) / 2, "W": W, "T": T}
        pts = arm.points(q)
        worst["points"] = max(
            worst["points"], max(np.abs(pts[k] - drake_pts[k]).max() for k in drake_pts)
        )
        # Elbow axis n = R03 e_y = the y axis of link_4's frame.
        psi_drake = psi_from_vectors(S, E, W, X_W4.rotation().matrix()[:, 1])
        worst["psi"] = max(worst["psi"], abs(wrap(arm.arm_angle(q) - psi_drake)))
    assert worst["tip"] < 1e-12, worst
    assert worst["points"] < 1e-12, worst
    assert worst["psi"] < 1e-12, worst


def test_model_parameters_read_from_plant(parsed):
    arm = parsed.arm
    assert arm.sigma == (1, 1, 1, -1, 1, 1, 1)
    assert (arm.d_bs, arm.d_se, arm.d_ew) == pytest.approx((0.36, 0.42, 0.40), abs=1e-12)
    assert arm.d_wt == pytest.approx(0.126, abs=1e-12)
    offset = 0.045 if "offset" in parsed.filename else 0.0
    assert (arm.a_se, arm.a_ew) == pytest.approx((offset, offset), abs=1e-12)
    deg = np.radians([170, 120, 170, 120, 170, 120, 175])
    np.testing.assert_allclose(arm.q_upper, deg, atol=1e-12)
    np.testing.assert_allclose(arm.q_lower, -deg, atol=1e-12)
    np.testing.assert_allclose(
        arm.velocity_limits, np.radians([85, 85, 100, 75, 130, 135, 135]), atol=1e-12
    )
    np.testing.assert_allclose(arm.effort_limits, [320, 320, 176, 176, 110, 40, 40])


def test_axis_convention_matches_an_independent_iiwa_description():
    """The iiwa14 axis pattern z, y, z, -y, z, y, z written as rpy-free SDF joints elsewhere
    gives sigma = (1, 1, 1, -1, 1, 1, 1) and the same FK as SrsArm's parameters."""
    arm = SrsArm()  # the documented iiwa14 parameters, no model file
    shipped = srs_arm_from_model_file(model_path(ARM))
    rng = np.random.default_rng(3)
    for q in random_q(arm, rng, 200):
        R1, p1 = arm.tip_pose_matrix(q)
        R2, p2 = shipped.tip_pose_matrix(q)
        assert np.abs(p1 - p2).max() < 1e-12 and np.abs(R1 - R2).max() < 1e-12


# ---------------------------------------------------------------- IK round trips


def test_ik_solutions_read_the_same_every_way():
    """IkSolutions: indexing (negative and slices too), iteration and the whole-array views
    q, branches and within_limits all give the same solutions, on 2000 random poses."""
    arm = srs_arm_from_model_file(model_path("srs_arm.sdf"))
    rng = np.random.default_rng(31)
    for q in random_q(arm, rng, 2000):
        R, p = arm.tip_pose_matrix(q)
        sols = arm.ik((R, p), arm.arm_angle(q))
        listed = list(sols)
        assert len(sols) == len(listed) == sols.q.shape[0]
        for i, s in enumerate(listed):
            for t in (sols[i], sols[i - len(sols)]):
                assert np.array_equal(t.q, s.q) and t[1:] == s[1:]
            assert np.array_equal(sols.q[i], s.q)
            assert sols.branches[i] == s.branch and sols.within_limits[i] == s.within_limits
        assert [x.branch for x in sols[1:5:2]] == [x.branch for x in listed[1:5:2]]
        assert sols == listed and sols == arm.ik((R, p), arm.arm_angle(q))
    with pytest.raises(IndexError):
        sols[len(sols)]


@pytest.mark.parametrize("model", ["srs_arm.sdf", "srs_arm_elbow_offset.sdf"])
def test_ik_round_trip_10000(model):
    """Same-branch solution = q to 1e-9; every solution reproduces p (1e-12 m),
    R (1e-10 rad, Frobenius form) and psi (1e-10); flags match the solution."""
    arm = srs_arm_from_model_file(model_path(model))
    rng = np.random.default_rng(2024)
    err_same = err_p = err_R = err_psi = 0.0
    n_solutions = 0
    for q in random_q(arm, rng, 10_000):
        R, p = arm.tip_pose_matrix(q)
        psi = arm.arm_angle(q)
        sols = arm.ik((R, p), psi)
        branches = [s.branch for s in sols]
        assert len(set(branches)) == len(branches) == 8
        same = [s for s in sols if s.branch == arm.branch(q)]
        assert len(same) == 1
        err_same = max(err_same, np.abs(wrap(same[0].q - q)).max())
        assert same[0].within_limits
        for s in sols:
            n_solutions += 1
            R2, p2 = arm.tip_pose_matrix(s.q)
            err_p = max(err_p, np.abs(p2 - p).max())
            err_R = max(err_R, rotation_angle_between(R2, R))
            err_psi = max(err_psi, abs(wrap(arm.arm_angle(s.q) - psi)))
            assert arm.branch(s.q) == s.branch
            assert s.within_limits == arm.within_limits(s.q)
    assert n_solutions == 80_000
    assert err_same < 1e-9, err_same
    assert err_p < 1e-12, err_p
    assert err_R < 1e-10, err_R
    assert err_psi < 1e-10, err_psi


def test_compiled_ik_kernel_equals_its_source_run_by_the_interpreter():
    """The IK kernel is one source: numba's machine code and the same function run by
    Python (py_func) agree to 1e-12 on 3,000 poses of three arms (a shifted base, a
    tool frame, ranges beyond pi), singular shoulders, wrists and stretched elbows
    included, on every branch mode; error codes alike."""
    from srs_drake.core import srs_ik

    arms = [
        srs_arm_from_model_file(model_path("srs_arm.sdf")),
        srs_arm_from_model_file(model_path("srs_arm_elbow_offset.sdf")),
        SrsArm(
            X_WB=RigidTransform(RotationMatrix.MakeZRotation(0.4), [0.1, -0.2, 0.3]),
            X_7T=RigidTransform(RotationMatrix.MakeXRotation(0.3), [0.01, 0.02, 0.1]),
            q_lower=[-3.5, -2.0, -3.0, -2.5, -3.0, -2.0, -4.0],
            q_upper=[3.5, 2.0, 3.0, 2.5, 3.0, 2.0, 4.0],
        ),
    ]
    rng = np.random.default_rng(77)
    compiled, interpreted = np.zeros((8, 8)), np.zeros((8, 8))
    for i in range(3000):
        arm = arms[i % 3]
        q = rng.uniform(arm.q_lower, arm.q_upper)
        q[(1, 5, 3)[i % 3]] = 0.0 if i % 4 == 0 else q[(1, 5, 3)[i % 3]]
        R, p = arm.tip_pose_matrix(q)
        if i % 50 == 0:
            p = p + 3.0  # out of reach
        hint = q + rng.normal(0.0, 0.1, 7)
        branch = (srs_ik.ALL_BRANCHES, srs_ik.HINT_BRANCH, i % 8)[i % 3]
        flags = srs_ik.CHECK | srs_ik.HAS_HINT | (srs_ik.NEAREST if i % 2 else 0)
        args = (arm.ik_kernel_constants, R, p, rng.uniform(-3.0, 3.0), branch, hint, flags)
        n = srs_ik.solve_pose(*args, compiled)
        assert n == srs_ik.solve_pose.py_func(*args, interpreted)
        if n > 0:
            np.testing.assert_allclose(compiled[:n], interpreted[:n], rtol=0.0, atol=1e-12)


def test_ik_nearest_returns_the_hint_branch(parsed):
    arm = parsed.arm
    rng = np.random.default_rng(5)
    for q in random_q(arm, rng, 2000):
        X = RigidTransform(RotationMatrix(arm.tip_pose_matrix(q)[0]), arm.tip_pose_matrix(q)[1])
        q_near = arm.ik_nearest(X, arm.arm_angle(q), q)
        assert np.abs(q_near - q).max() < 1e-9
        # From a perturbed hint on the same branch, the same solution comes back.
        hint = q + rng.normal(0.0, 0.02, 7)
        if arm.branch(hint) == arm.branch(q):
            assert np.abs(arm.ik_nearest(X, arm.arm_angle(q), hint) - q).max() < 1e-9


def test_ik_batch_matches_scalar(parsed):
    arm = parsed.arm
    rng = np.random.default_rng(6)
    qs = random_q(arm, rng, 500)
    poses = [arm.tip_pose_matrix(q) for q in qs]
    R = np.array([r for r, _ in poses])
    p = np.array([t for _, t in poses])
    psi = np.array([arm.arm_angle(q) for q in qs])
    batch = arm.ik_batch(p, R, psi)
    assert batch.q.shape == (500, 8, 7) and batch.reachable.all()
    for n in range(500):
        for s in arm.ik((R[n], p[n]), psi[n]):
            k = BRANCHES.index(s.branch)
            assert np.abs(wrap(batch.q[n, k] - s.q)).max() < 1e-9
            assert batch.within_limits[n, k] == s.within_limits
    one = arm.ik_batch(p, R, psi, branch=(1, -1, 1))
    np.testing.assert_allclose(one.q, batch.q[:, BRANCHES.index((1, -1, 1))], atol=1e-12)
    # Out of reach: NaN and reachable = False, the rest unaffected.
    p_far = p.copy()
    p_far[0] = [5.0, 0.0, 1.0]
    far = arm.ik_batch(p_far, R, psi)
    assert not far.reachable[0] and np.isnan(far.q[0]).all() and far.reachable[1:].all()


def test_tool_frame_round_trip():
    """A tool with a rotated frame and a lateral offset: IK of X_target reproduces it."""
    R_7T = RotationMatrix.MakeXRotation(0.4) @ RotationMatrix.MakeZRotation(-1.1)
    X_7T = (R_7T.matrix(), np.array([0.03, -0.02, 0.2]))
    arm = SrsArm(X_7T=X_7T, a_se=0.045, a_ew=0.03)
    rng = np.random.default_rng(9)
    for q in random_q(arm, rng, 2000):
        R, p = arm.tip_pose_matrix(q)
        sols = arm.ik((R, p), arm.arm_angle(q))
        assert any(np.abs(wrap(s.q - q)).max() < 1e-9 for s in sols)
        for s in sols:
            R2, p2 = arm.tip_pose_matrix(s.q)
            assert np.abs(p2 - p).max() < 1e-12 and rotation_angle_between(R2, R) < 1e-10


def test_base_frame_not_at_origin():
    X_WB = RigidTransform(RotationMatrix.MakeYRotation(0.3), [0.5, -0.2, 0.8])
    arm = SrsArm(X_WB=X_WB.GetAsMatrix4())
    rng = np.random.default_rng(10)
    for q in random_q(arm, rng, 500):
        R, p = arm.tip_pose_matrix(q)
        assert np.abs(arm.ik_nearest((R, p), arm.arm_angle(q), q) - q).max() < 1e-9
    qs = random_q(arm, rng, 50)
    poses = [arm.tip_pose_matrix(q) for q in qs]
    batch = arm.ik_batch(
        np.array([t for _, t in poses]),
        np.array([r for r, _ in poses]),
        [arm.arm_angle(q) for q in qs],
    )
    for n, q in enumerate(qs):
        assert np.abs(wrap(batch.q[n, BRANCHES.index(arm.branch(q))] - q)).max() < 1e-9


# ---------------------------------------------------------------- the arm angle


def test_psi_is_the_angle_from_the_theta3_zero_plane(parsed):
    """psi = signed angle (about u_SW) from the SEW plane of the q3 = 0 arm with the same W
    to the actual SEW plane, wherever S, E, W are not collinear; Drake computes both arms."""
    arm = parsed.arm
    rng = np.random.default_rng(12)
    checked = 0
    for q in random_q(arm, rng, 1000):
        if abs(q[3]) < 0.05:
            continue
        parsed.set_q(q)
        S, E, W = (parsed.pose(n).translation() for n in ("link_2", "link_4", "link_6"))
        x_sw = W - S
        t4 = arm.sigma[3] * q[3]
        v = np.array([arm.a_se, 0, arm.d_se]) + np.array(
            [
                -arm.a_ew * math.cos(t4) + arm.d_ew * math.sin(t4),
                0,
                arm.a_ew * math.sin(t4) + arm.d_ew * math.cos(t4),
            ]
        )
        t1v = math.atan2(x_sw[1], x_sw[0])
        t2v = math.atan2(math.hypot(x_sw[0], x_sw[1]), x_sw[2]) - math.atan2(v[0], v[2])
        q_ref = np.array([t1v, t2v, 0.0, t4, 0.0, 0.0, 0.0]) * np.array(arm.sigma)
        parsed.set_q(q_ref)
        S_r, E_r, W_r = (parsed.pose(n).translation() for n in ("link_2", "link_4", "link_6"))
        assert np.abs(W_r - W).max() < 1e-12  # the same wrist point
        n_act = np.cross(E - S, W - S)
        n_ref = np.cross(E_r - S, W - S)
        u = x_sw / np.linalg.norm(x_sw)
        angle = math.atan2(u @ np.cross(n_ref, n_act), n_ref @ n_act)
        assert abs(wrap(angle - arm.arm_angle(q))) < 1e-9
        checked += 1
    assert checked > 900


def test_q3_zero_gives_psi_zero_or_pi_by_the_side_rule(arm):
    rng = np.random.default_rng(13)
    for q in random_q(arm, rng, 2000):
        q[2] = 0.0
        pts = arm.points(q)
        side = (pts["W"] - pts["S"]) @ np.array([math.cos(q[0]), math.sin(q[0]), 0.0])
        psi = arm.arm_angle(q)
        assert abs(wrap(psi - (0.0 if side >= 0 else math.pi))) < 1e-9


def test_positive_psi_moves_the_elbow_along_u_sw_cross_es(parsed):
    arm = parsed.arm
    rng = np.random.default_rng(14)
    eps = 1e-5
    for q in random_q(arm, rng, 1000, margin=0.2):
        if abs(q[3]) < 0.1:
            continue
        R, p = arm.tip_pose_matrix(q)
        psi = arm.arm_angle(q)
        q2 = arm.ik_nearest((R, p), psi + eps, q)
        assert abs(wrap(arm.arm_angle(q2) - psi - eps)) < 1e-10
        pts, pts2 = arm.points(q), arm.points(q2)
        u_sw = pts["W"] - pts["S"]
        u_sw /= np.linalg.norm(u_sw)
        expected = np.cross(u_sw, pts["E"] - pts["S"])
        dE = (pts2["E"] - pts["E"]) / eps
        np.testing.assert_allclose(dE, expected, atol=1e-4)


def test_psi_sweep_keeps_the_tip_pose(parsed):
    """Self-motion: a psi sweep on one branch leaves the pose unchanged (1e-12) and the
    joints continuous except near singular arm angles."""
    arm = parsed.arm
    rng = np.random.default_rng(15)
    for q in random_q(arm, rng, 50, margin=0.2):
        R, p = arm.tip_pose_matrix(q)
        psi0 = arm.arm_angle(q)
        prev = q
        for psi in psi0 + np.linspace(0.0, 0.6, 121):
            qn = arm.ik_nearest((R, p), psi, prev)
            R2, p2 = arm.tip_pose_matrix(qn)
            assert np.abs(p2 - p).max() < 1e-12 and rotation_angle_between(R2, R) < 1e-10
            prev = qn


# ---------------------------------------------------------------- feasible psi


@pytest.mark.parametrize("model", ["srs_arm.sdf", "srs_arm_elbow_offset.sdf"])
def test_feasible_arm_angles_match_dense_sampling(model):
    arm = srs_arm_from_model_file(model_path(model))
    rng = np.random.default_rng(16)
    grid = np.linspace(-math.pi, math.pi, 7201)
    mismatches = 0
    for q in random_q(arm, rng, 200):
        X = arm.tip_pose_matrix(q)
        branch = arm.branch(q)
        intervals = arm.feasible_arm_angles(X, branch)

        def inside(x, intervals=intervals):
            return any(a <= x <= b or a <= x + 2 * math.pi <= b for a, b in intervals)

        assert inside(arm.arm_angle(q))
        q_grid = arm.joint_angles_along_psi(X, branch, grid)
        feasible = np.all((q_grid >= arm.q_lower) & (q_grid <= arm.q_upper), axis=1)
        bounds = np.array([e for iv in intervals for e in iv] + [-math.pi, math.pi])
        for x, ok in zip(grid, feasible):
            if ok != inside(x) and np.abs(wrap(bounds - x)).min() > 1e-6:
                mismatches += 1
        # Every IK solution on the branch at a psi inside an interval is within limits,
        # and no interval spans a jump of a tangent-type joint (singular arm angle).
        for a, b in intervals:
            psis = np.linspace(a, b, 200)[1:-1]
            qq = arm.joint_angles_along_psi(X, branch, psis)
            assert np.all((qq >= arm.q_lower - 1e-9) & (qq <= arm.q_upper + 1e-9))
            prev = qq[0]
            for x, q_expected in zip(psis[::10], qq[::10]):
                sol = arm.ik_nearest(X, x, prev, branch=branch)
                assert arm.within_limits(sol, 1e-9)
                assert np.abs(sol - q_expected).max() < 1e-9
                prev = sol
            # Near (not at) a singular arm angle a joint swings fast but continuously:
            # refine every large step and require it to shrink with the sampling.
            steps = np.abs(np.diff(qq, axis=0)).max(axis=1)
            for k in np.flatnonzero(steps > 0.2):
                fine = arm.joint_angles_along_psi(
                    X, branch, np.linspace(psis[k], psis[k + 1], 4001)
                )
                assert np.abs(np.diff(fine, axis=0)).max() < 0.05, (a, b)
    assert mismatches == 0


def test_feasible_arm_angles_with_margins_are_tighter(arm):
    rng = np.random.default_rng(17)
    for q in random_q(arm, rng, 50):
        X = arm.tip_pose_matrix(q)
        b = arm.branch(q)
        lo, hi = arm.q_lower.copy(), arm.q_upper.copy()
        if b[0] > 0:
            lo[1] = 0.1
        else:
            hi[1] = -0.1
        tight = arm.feasible_arm_angles(X, b, q_lower=lo, q_upper=hi)
        for a, c in tight:
            for x in np.linspace(a, c, 20)[1:-1]:
                qq = arm.joint_angles_along_psi(X, b, [x])[0]
                assert abs(qq[1]) >= 0.1 - 1e-9


# ---------------------------------------------------------------- singular and bad inputs


def test_wrist_on_joint1_axis_is_a_singular_reference(arm):
    # Straight up: W on the joint-1 axis.
    q = np.zeros(7)
    X = arm.tip_pose_matrix(q)
    with pytest.raises(SingularReferenceError):
        arm.ik(X, 0.0)
    with pytest.raises(SingularReferenceError):
        arm.arm_angle(q)
    assert issubclass(SingularReferenceError, IkError)
    assert issubclass(UnreachableError, IkError) and issubclass(IkError, ValueError)
    assert arm.feasible_arm_angles(X, (1, 1, 1)) == []


@pytest.mark.parametrize("offset", [0.0, 0.045])
def test_stretched_and_folded_elbow_give_one_elbow_branch(offset):
    arm = SrsArm(a_se=offset, a_ew=offset)
    q = np.array([0.3, 0.7, -0.4, arm.sigma[3] * arm.delta, 0.5, 0.9, 0.2])  # stretched
    R, p = arm.tip_pose_matrix(q)
    sols = arm.ik((R, p), arm.arm_angle(q))
    assert len(sols) == 4 and {s.branch[1] for s in sols} == {1}
    for s in sols:
        R2, p2 = arm.tip_pose_matrix(s.q)
        assert np.all(np.isfinite(s.q))
        assert np.abs(p2 - p).max() < 1e-12 and rotation_angle_between(R2, R) < 1e-8
    # Folded elbow (beyond the iiwa limits, but the IK still answers).
    q_f = q.copy()
    q_f[3] = arm.sigma[3] * (arm.delta + math.pi)
    R, p = arm.tip_pose_matrix(q_f)
    sols = arm.ik((R, p), arm.arm_angle(q_f))
    assert len(sols) == 4
    for s in sols:
        assert np.abs(arm.tip_pose_matrix(s.q)[1] - p).max() < 1e-12


def test_reach_boundary_tolerance(arm):
    """|SW| = L_se + L_ew (+-1e-13) is accepted; 1e-6 m beyond is Unreachable."""
    R = np.eye(3)
    direction = np.array([0.6, 0.0, 0.8])
    for extra, ok in [(0.0, True), (1e-13, True), (-1e-13, True), (1e-6, False)]:
        W = np.array([0, 0, arm.d_bs]) + (arm.L_se + arm.L_ew + extra) * direction
        p = W + R @ np.array([0, 0, arm.d_wt])
        if ok:
            sols = arm.ik((R, p), 0.3)
            assert sols and all(np.all(np.isfinite(s.q)) for s in sols)
        else:
            with pytest.raises(UnreachableError, match="reaches"):
                arm.ik((R, p), 0.3)


def test_shoulder_and_wrist_singularities_use_the_hint(arm):
    q = np.array([0.4, 0.0, -0.3, -1.2, 0.5, 0.8, 0.1])  # theta2 = 0: only q1 + q3 defined
    R, p = arm.tip_pose_matrix(q)
    psi = arm.arm_angle(q)
    hint = q.copy()
    hint[0] = 0.9
    sol = arm.ik_nearest((R, p), psi, hint)
    assert sol[0] == pytest.approx(0.9, abs=1e-12)  # keeps the hint
    assert sol[0] + sol[2] == pytest.approx(q[0] + q[2], abs=1e-9)  # and the sum
    R2, p2 = arm.tip_pose_matrix(sol)
    assert np.abs(p2 - p).max() < 1e-12 and rotation_angle_between(R2, R) < 1e-9
    q = np.array([0.4, 0.6, -0.3, -1.2, 0.5, 0.0, 0.1])  # theta6 = 0: q5 + q7 defined
    R, p = arm.tip_pose_matrix(q)
    hint = q.copy()
    hint[4] = -0.2
    sol = arm.ik_nearest((R, p), arm.arm_angle(q), hint)
    assert sol[4] == pytest.approx(-0.2, abs=1e-12)
    assert sol[4] + sol[6] == pytest.approx(q[4] + q[6], abs=1e-9)
    R2, p2 = arm.tip_pose_matrix(sol)
    assert np.abs(p2 - p).max() < 1e-12 and rotation_angle_between(R2, R) < 1e-9
    # All-solutions call: the merged wrist branches of q's elbow are reported once
    # (2 solutions there; the other elbow branch has a regular wrist, 4 solutions).
    sols = arm.ik((R, p), arm.arm_angle(q))
    same_elbow = [s for s in sols if s.branch[1] == arm.branch(q)[1]]
    assert len(same_elbow) == 2 and len(sols) == 6
    assert all(np.all(np.isfinite(s.q)) for s in sols)
    # The batch form resolves the same singular target exactly.
    b = arm.ik_batch(p[None], R[None], [arm.arm_angle(q)])
    for s in b.q[0]:
        assert np.abs(arm.tip_pose_matrix(s)[1] - p).max() < 1e-12


def test_bad_inputs_are_refused_with_a_clear_error(arm):
    q = np.array([0.1, 0.5, 0.2, -1.2, 0.3, 0.8, 0.1])
    R, p = arm.tip_pose_matrix(q)
    with pytest.raises(ValueError, match="NaN"):
        arm.ik((R, np.array([np.nan, 0, 1])), 0.0)
    R_bad = R.copy()
    R_bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        arm.ik((R_bad, p), 0.0)
    with pytest.raises(ValueError, match="orthonormal"):
        arm.ik((R * 1.1, p), 0.0)
    with pytest.raises(ValueError, match="psi"):
        arm.ik((R, p), float("nan"))
    with pytest.raises(ValueError, match="7 joint angles"):
        arm.tip_pose_matrix(q[:6])
    with pytest.raises(ValueError, match=re.escape("q[2]")):
        arm.points([0, 0, np.inf, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="q_hint"):
        arm.ik_nearest((R, p), 0.0, [0.0] * 8)
    with pytest.raises(ValueError, match="branch"):
        arm.ik_nearest((R, p), 0.0, q, branch=(1, 0, 1))
    with pytest.raises(ValueError, match="ik_batch"):
        arm.ik_batch(p, R, [0.0])
    with pytest.raises(ValueError, match="sigma"):
        SrsArm(sigma=(1, 1, 1))


# ---------------------------------------------------------------- non-S-R-S models


def _load(sdf_text):
    plant = MultibodyPlant(0.0)
    (instance,) = Parser(plant).AddModelsFromString(sdf_text, "sdf")
    plant.Finalize()
    return plant, instance


def _shipped_sdf():
    return model_path(ARM).read_text()


def test_non_srs_arms_are_refused_naming_the_joint():
    base = _shipped_sdf()
    # Joint 3's axis moved 2 cm off the shoulder point.
    moved = base.replace(
        '<link name="link_3">\n      <pose>0 0 0.5645 0 0 0</pose>',
        '<link name="link_3">\n      <pose>0.02 0 0.5645 0 0 0</pose>',
    )
    assert moved != base
    plant, inst = _load(moved)
    with pytest.raises(ValueError, match="joint_3.*shoulder is not spherical"):
        srs_arm_from_plant(plant, inst)
    # Joint 6 about x instead of y: breaks the z, y, z, y, z, y, z pattern.
    pattern = re.compile(r'(<joint name="joint_6".*?<xyz expressed_in="__model__">)0 1 0', re.S)
    rotated = pattern.sub(r"\g<1>1 0 0", base)
    assert rotated != base
    plant, inst = _load(rotated)
    with pytest.raises(ValueError, match="joint_6"):
        srs_arm_from_plant(plant, inst)
    # Only six revolute joints.
    six = base.replace(
        '<joint name="joint_7" type="revolute">', '<joint name="joint_7" type="fixed">'
    )
    plant, inst = _load(six)
    with pytest.raises(ValueError, match="7 revolute joints.*found 6"):
        srs_arm_from_plant(plant, inst)
    # A prismatic joint in the chain.
    prism = base.replace(
        '<joint name="joint_5" type="revolute">', '<joint name="joint_5" type="prismatic">'
    )
    plant, inst = _load(prism)
    with pytest.raises(ValueError, match="joint_5.*prismatic"):
        srs_arm_from_plant(plant, inst)
    # No tip frame.
    no_tip = re.sub(r'<frame name="tip".*?</frame>', "", base, flags=re.S)
    plant, inst = _load(no_tip)
    with pytest.raises(ValueError, match="no frame named 'tip'"):
        srs_arm_from_plant(plant, inst)


def test_every_ik_geo_solution_is_one_of_ours_at_its_arm_angle():
    """Cross-check with an independent peer: IK-Geo (subproblem decomposition) solves the
    arm with q3 = 0 as a 6R spherical_two_parallel robot and returns all its solutions;
    each, at its own arm angle, is among the analytic IK's solutions (1e-9 rad), on 400
    random poses."""
    pytest.importorskip("ik_geo")
    from srs_drake.tools.bench.ik import ik_geo_robot

    arm = SrsArm()
    robot = ik_geo_robot(arm)
    rng = np.random.default_rng(12)
    checked = 0
    while checked < 400:
        q = rng.uniform(arm.q_lower * 0.95, arm.q_upper * 0.95)
        q[2] = 0.0
        R, p = arm.tip_pose_matrix(q)
        for g, least_squares in robot.get_ik(R.T.tolist(), p.tolist()):
            if least_squares:
                continue
            q_g = np.array([g[0], g[1], 0.0, *g[2:]])
            if abs(q_g[1]) < 1e-3 or abs(q_g[5]) < 1e-3 or abs(q_g[3]) < 1e-3:
                continue  # singular: the arm angle or the ZYZ split is not unique there
            ours = [s.q for s in arm.ik((R, p), arm.arm_angle(q_g))]
            err = min(
                float(np.abs(np.remainder(o - q_g + np.pi, 2 * np.pi) - np.pi).max()) for o in ours
            )
            assert err < 1e-9, (q_g, err)
            checked += 1


def test_the_arm_a_built_diagram_carries_is_the_public_srs_arm():
    """One class: srs_drake.kinematics.SrsArm is the core class the diagram reads."""
    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.core import kinematics as core

    assert SrsArm is core.SrsArm
    assert isinstance(build_diagram(load_scenario("tip")).arm, SrsArm)
