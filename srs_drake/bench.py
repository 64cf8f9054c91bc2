"""`srs-drake bench`: speed figures, each measured next to its peer in the same run.

Every figure is the median over repeats of a timed batch (so one noisy moment on a shared
machine moves one repeat, not the figure), and a ratio is only ever formed between two
figures of the same run. Sections are independent functions returning flat dicts whose
keys are the JSON keys of ARCHITECTURE.md section 4 (more keys are welcome).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import numpy as np


def _median_time_per_call(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over `repeats` of the mean time of `calls` calls of fn, in seconds."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def _random_targets(arm, n: int, seed: int):
    rng = np.random.default_rng(seed)
    qs = rng.uniform(arm.q_lower * 0.95, arm.q_upper * 0.95, (n, 7))
    poses = [arm.tip_pose_matrix(q) for q in qs]
    psis = np.array([arm.arm_angle(q) for q in qs])
    return rng, qs, poses, psis


def bench_ik(quick: bool = False) -> dict[str, float]:
    """Analytic IK (all solutions, nearest, batch) next to Drake's InverseKinematics
    warm-started from q + 0.05 rad noise, on the same targets."""
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.solvers import SnoptSolver

    from .kinematics import SrsArm
    from .models import ARM, add_model_package, model_path

    n = 200 if quick else 500
    repeats = 5 if quick else 9
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    add_model_package(parser)
    (instance,) = parser.AddModels(str(model_path(ARM)))
    plant.Finalize()
    arm = SrsArm.from_plant(plant, instance)
    rng, qs, poses, psis = _random_targets(arm, n, seed=7)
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

    out["ik_all_us"] = 1e6 * _median_time_per_call(run_all, 1, repeats) / n
    out["ik_nearest_us"] = 1e6 * _median_time_per_call(run_nearest, 1, repeats) / n
    P = np.tile(np.array([p for _, p in poses]), (20, 1))
    R = np.tile(np.array([r for r, _ in poses]), (20, 1, 1))
    psi_b = np.tile(psis, 20)
    out["ik_batch_us"] = (
        1e6 * _median_time_per_call(lambda: arm.ik_batch(P, R, psi_b), 1, repeats) / len(psi_b)
    )
    out["ik_batch_one_branch_us"] = (
        1e6
        * _median_time_per_call(lambda: arm.ik_batch(P, R, psi_b, branch=(1, -1, 1)), 1, repeats)
        / len(psi_b)
    )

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
    n_drake = n if not quick else 100
    for (Rm, p), q in zip(poses[:n_drake], qs[:n_drake]):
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
    out["drake_ik_us"] = 1e6 * statistics.median(times)
    out["drake_ik_success_rate"] = ok / n_drake
    out["drake_ik_median_error_rad"] = statistics.median(errors) if errors else math.nan
    out["ik_nearest_speedup_vs_drake"] = out["drake_ik_us"] / out["ik_nearest_us"]
    out["ik_all_speedup_vs_drake"] = out["drake_ik_us"] / out["ik_all_us"]
    return out


SECTIONS: dict[str, Callable[[bool], dict[str, float]]] = {
    "ik": bench_ik,
}


def run(quick: bool = False, sections=None, progress=print) -> dict[str, float]:
    results: dict[str, float] = {}
    for name, fn in SECTIONS.items():
        if sections and name not in sections:
            continue
        progress(f"bench: {name} ...")
        t0 = time.perf_counter()
        results.update(fn(quick))
        progress(f"bench: {name} done in {time.perf_counter() - t0:.1f} s")
    return results


def format_table(results: dict[str, float]) -> str:
    width = max(len(k) for k in results) if results else 10
    lines = [f"{'figure':<{width}}  value", f"{'-' * width}  ----------"]
    for k, v in results.items():
        lines.append(f"{k:<{width}}  {v:.4g}")
    return "\n".join(lines)
