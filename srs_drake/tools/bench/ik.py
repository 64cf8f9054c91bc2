"""The analytic IK next to Drake's InverseKinematics, on the same targets."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from srs_drake.tools.bench.timing import median_time_per_call, random_targets


def bench_ik(quick: bool = False) -> dict[str, float]:
    """Analytic IK (all solutions, nearest, batch) next to Drake's InverseKinematics
    warm-started from q + 0.05 rad noise, on the same targets."""
    from pydrake.math import RigidTransform, RotationMatrix

    from srs_drake.plant.arm_plant import make_controller_plant
    from srs_drake.plant.arm_reader import read_srs_arm

    n = 200 if quick else 500
    repeats = 5 if quick else 9
    plant = make_controller_plant()
    instance = plant.GetModelInstanceByName("srs_arm")
    arm = read_srs_arm(plant, instance)
    rng, qs, poses, psis = random_targets(arm, n, seed=7)
    transforms = [RigidTransform(RotationMatrix(R), p) for R, p in poses]

    # Accuracy and success of the analytic IK on these targets.
    worst = 0.0
    for X, psi, q in zip(transforms, psis, qs):
        worst = max(worst, float(np.abs(arm.ik_nearest(X, psi, q) - q).max()))
    out: dict[str, float] = {"ik_targets": float(n), "ik_nearest_max_error_rad": worst}

    def run_all():
        for X, psi in zip(transforms, psis):
            arm.ik(X, psi)

    def run_nearest():
        for X, psi, q in zip(transforms, psis, qs):
            arm.ik_nearest(X, psi, q)

    out["ik_all_us"] = 1e6 * median_time_per_call(run_all, 1, repeats) / n
    out["ik_nearest_us"] = 1e6 * median_time_per_call(run_nearest, 1, repeats) / n
    P = np.tile(np.array([p for _, p in poses]), (20, 1))
    R = np.tile(np.array([r for r, _ in poses]), (20, 1, 1))
    psi_b = np.tile(psis, 20)
    out["ik_batch_us"] = (
        1e6 * median_time_per_call(lambda: arm.ik_batch(P, R, psi_b), 1, repeats) / len(psi_b)
    )
    out["ik_batch_one_branch_us"] = (
        1e6
        * median_time_per_call(lambda: arm.ik_batch(P, R, psi_b, branch=(1, -1, 1)), 1, repeats)
        / len(psi_b)
    )

    n_drake = n if not quick else 100
    out.update(_drake_ik(plant, instance, arm, poses[:n_drake], qs[:n_drake], rng))
    out.update(_ik_geo(arm, n, repeats))
    out["ik_nearest_speedup_vs_drake"] = out["drake_ik_us"] / out["ik_nearest_us"]
    out["ik_all_speedup_vs_drake"] = out["drake_ik_us"] / out["ik_all_us"]
    return out


def _drake_ik(plant, instance, arm, poses, qs, rng) -> dict[str, float]:
    """Drake's InverseKinematics on the same targets, warm-started from q + 0.05 rad."""
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import SnoptSolver

    # Drake: tip position, two extra tip points for the orientation, the elbow point for
    # psi; SNOPT; the program is built once and its bounds updated per target.
    context = plant.CreateDefaultContext()
    ik = InverseKinematics(plant, context)
    tip = plant.GetFrameByName("tip", instance)
    elbow = plant.GetFrameByName("link_4", instance)  # its origin is the elbow point E
    offsets = [np.zeros(3), np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.1, 0.0])]
    world = plant.world_frame()
    tip_constraints = [
        ik.AddPositionConstraint(tip, o, world, np.zeros(3), np.zeros(3)).evaluator()
        for o in offsets
    ]
    elbow_constraint = ik.AddPositionConstraint(
        elbow, np.zeros(3), world, np.zeros(3), np.zeros(3)
    ).evaluator()
    prog, q_var = ik.prog(), ik.q()
    solver = SnoptSolver()
    times, errors, ok = [], [], 0
    for (Rm, p), q in zip(poses, qs):
        for c, o in zip(tip_constraints, offsets):
            target = p + Rm @ o
            c.UpdateLowerBound(target)
            c.UpdateUpperBound(target)
        E = arm.points(q)["E"]
        elbow_constraint.UpdateLowerBound(E)
        elbow_constraint.UpdateUpperBound(E)
        q0 = q + rng.normal(0.0, 0.05, 7)
        t0 = time.perf_counter()
        result = solver.Solve(prog, q0, None)
        times.append(time.perf_counter() - t0)
        if result.is_success():
            ok += 1
            errors.append(float(np.abs(result.GetSolution(q_var) - q).max()))
    return {
        "drake_ik_us": 1e6 * statistics.median(times),
        "drake_ik_success_rate": ok / len(poses),
        "drake_ik_median_error_rad": statistics.median(errors) if errors else math.nan,
    }


def ik_geo_robot(arm):
    """The arm with q3 held at 0 as IK-Geo's spherical_two_parallel 6R robot (joints 1,
    2, 4, 5, 6, 7: axes 2 and 4 parallel, a spherical wrist), or None where that model
    does not apply (elbow offsets, a rotated tool frame). IK-Geo takes the axes and the
    offsets between joint origins in the base frame at q = 0."""
    import ik_geo

    if arm.a_se or arm.a_ew or not arm.tool_identity_rotation:
        return None
    s = arm.sigma
    z, y = (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
    axes = [[s[i] * c for c in a] for i, a in ((0, z), (1, y), (3, y), (4, z), (5, y), (6, z))]
    offsets = [
        [0.0, 0.0, arm.d_bs],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, arm.d_se],
        [0.0, 0.0, arm.d_ew],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [float(x) for x in arm.p_7T],
    ]
    return ik_geo.Robot.spherical_two_parallel(axes, offsets)


def _ik_geo(arm, n: int, repeats: int) -> dict[str, float]:
    """IK-Geo (Elias and Wen's subproblem decomposition, Rust; all solutions of the 6R arm
    with q3 = 0) and the analytic IK (all solutions at the arm angle of the same
    configuration) on the same poses: n random configurations with q3 = 0. Both are
    checked to contain the configuration the pose came from."""
    try:
        robot = ik_geo_robot(arm)
    except ImportError:
        return {}
    if robot is None:
        return {}
    rng = np.random.default_rng(11)
    qs = []
    while len(qs) < n:
        q = rng.uniform(arm.q_lower * 0.95, arm.q_upper * 0.95)
        q[2] = 0.0
        if abs(q[1]) > 0.1 and abs(q[5]) > 0.1 and abs(q[3]) > 0.1:
            qs.append(q)
    poses = [arm.tip_pose_matrix(q) for q in qs]
    psis = [arm.arm_angle(q) for q in qs]
    # IK-Geo takes and returns rotation matrices as lists of columns.
    geo_args = [(R.T.tolist(), p.tolist()) for R, p in poses]
    geo_worst = ours_worst = 0.0
    for (R, p), psi, q, args in zip(poses, psis, qs, geo_args):
        six = np.r_[q[:2], q[3:]]
        geo = [np.asarray(x) for x, _ in robot.get_ik(*args)]
        geo_worst = max(geo_worst, min(float(np.abs(_wrap(g - six)).max()) for g in geo))
        ours = [s.q for s in arm.ik((R, p), psi)]
        ours_worst = max(ours_worst, min(float(np.abs(_wrap(o - q)).max()) for o in ours))

    def run_geo():
        for args in geo_args:
            robot.get_ik(*args)

    def run_ours():  # every solution in hand: the (n, 7) array of all of them
        for pose, psi in zip(poses, psis):
            _ = arm.ik(pose, psi).q

    def run_ours_tuples():  # every solution as its own IkSolution tuple
        for pose, psi in zip(poses, psis):
            list(arm.ik(pose, psi))

    geo_us = 1e6 * median_time_per_call(run_geo, 1, repeats) / n
    ours_us = 1e6 * median_time_per_call(run_ours, 1, repeats) / n
    tuples_us = 1e6 * median_time_per_call(run_ours_tuples, 1, repeats) / n
    return {
        "ik_geo_all_us": geo_us,
        "ik_all_same_poses_us": ours_us,
        "ik_all_vs_ik_geo": ours_us / geo_us,
        "ik_all_tuples_same_poses_us": tuples_us,
        "ik_all_tuples_vs_ik_geo": tuples_us / geo_us,
        "ik_geo_max_error_rad": geo_worst,
        "ik_all_same_poses_max_error_rad": ours_worst,
    }


def _wrap(x):
    return np.remainder(np.asarray(x) + math.pi, 2.0 * math.pi) - math.pi
