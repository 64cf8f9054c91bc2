"""`srs-drake bench --section qp`: one tick of the QP peer (NEO) by its compiled route
(systems.qp_controller.DamperQp: rows from the arm's own kinematics, DAQP warm-started)
beside the general route it replaced (tools.bench.qp_route: a pydrake pose and Jacobian
call per damper row, MathematicalProgram, OSQP), on the same recorded states.

The states are recorded from simulations of qp-vel (tuned settings of the held-out
campaigns) on the paper's four experiments with 12 obstacle points (up to 36 damper
rows: the stress case; the campaigns run 1), every QP tick's inputs as the system saw
them. Each state is solved once by each route, in turns, and timed; the figures are the
median, p99 and max per tick, their ratios, and the largest difference between the two
routes' qdot."""

from __future__ import annotations

import time

import numpy as np

# The held-out campaigns' tuned qp-vel settings (diagrams/tuning/frozen.yaml).
TUNED_QP = (
    "qp.damper_gain=0.824230100118927",
    "qp.influence_distance=0.5230975222462603",
    "qp.null_gain=1.5996710023115677",
    "qp.safety_distance=0.08514566027579193",
    "qp.task_gain=1.439536430356549",
)
NUM_POINTS = 12


def record_states(names=("tip", "wrist", "elbow", "minor-risk")):
    """(the built diagram of the last run, [(q, qdot_prev, task_pose, points, found, v_o),
    ...]) from qp-vel simulations of the paper's scenarios."""
    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import Overrides, load_scenario
    from srs_drake.assembly.simulate import simulate

    settings = Overrides([*TUNED_QP, f"reaction.num_points={NUM_POINTS}"])
    states, built = [], None
    for name in names:
        built = build_diagram(load_scenario(name, None, settings), method="qp-vel")
        qp = built.systems["qp_velocity_damper"].qp
        qp.solve = _recorder(qp.solve, states)  # on this instance only
        simulate(built, name, False)
    return built, states


def _recorder(solve, states):
    def recording(q, qdot_prev, task_pose, points, found, v_obstacle=None):
        states.append(
            tuple(
                None if x is None else np.array(x, copy=True)
                for x in (q, qdot_prev, task_pose, points, found, v_obstacle)
            )
        )
        return solve(q, qdot_prev, task_pose, points, found, v_obstacle)

    return recording


def reference_route(built):
    """Today's general route for the QP of a built qp diagram."""
    from srs_drake.plant.arm_plant import make_controller_plant
    from srs_drake.tools.bench.qp_route import MathematicalProgramDamperQp

    s = built.scenario
    plant = make_controller_plant(built.model)
    tip = plant.GetFrameByName(built.model.tip_frame_name)
    radii = built.geometry.capsule_radii()
    return MathematicalProgramDamperQp(
        plant, built.arm, tip, s.qp, radii, s.reaction.num_points, s.votg
    )


def compare_routes(fast, reference, states):
    """Per state: (fast seconds, reference seconds, |qdot difference| max, rows)."""
    out = []
    for q, qdot_prev, task, points, found, v_o in states:
        t0 = time.perf_counter()
        a = fast.solve(q, qdot_prev, task, points, found, v_o)
        t1 = time.perf_counter()
        b = reference.solve(q, qdot_prev, task, points, found, v_o)
        t2 = time.perf_counter()
        diff = float(np.abs(a.qdot - b.qdot).max()) if a.ok and b.ok else np.nan
        out.append((t1 - t0, t2 - t1, diff, len(a.ub)))
    return np.array(out)


def bench_qp(quick: bool = False) -> dict[str, float]:
    from srs_drake.systems.qp_controller import DamperQp

    built, states = record_states(("elbow",) if quick else ("tip", "wrist", "elbow", "minor-risk"))
    s = built.scenario
    fast = DamperQp(built.arm, s.qp, built.geometry.capsule_radii(), s.reaction.num_points, s.votg)
    reference = reference_route(built)
    compare_routes(fast, reference, states[:20])  # warm: compiled kernels, first solves
    r = compare_routes(fast, reference, states)
    t_fast, t_ref, diff, rows = (r * [1e6, 1e6, 1.0, 1.0]).T
    out = {"qp_states": float(len(states)), "qp_rows_mean": float(rows.mean())}
    for suffix, t in (("", t_fast), ("_mathematical_program", t_ref)):
        out[f"qp_tick_median_us{suffix}"] = float(np.median(t))
        out[f"qp_tick_p99_us{suffix}"] = float(np.percentile(t, 99))
        out[f"qp_tick_max_us{suffix}"] = float(t.max())
    out["qp_tick_p99_speedup"] = out["qp_tick_p99_us_mathematical_program"] / out["qp_tick_p99_us"]
    out["qp_tick_median_speedup"] = (
        out["qp_tick_median_us_mathematical_program"] / out["qp_tick_median_us"]
    )
    out["qp_qdot_max_difference"] = float(np.nanmax(diff))
    out["qp_both_solved_share"] = float(np.mean(np.isfinite(diff)))
    # The known world's rows (the floor, the base column and a table beside the arm) on
    # the same states, timed against the plain tick in turns.
    world = _known_world_route(built)
    compare_routes(fast, world, states[:20])
    t_plain, t_world = (compare_routes(fast, world, states)[:, :2] * 1e6).T
    out["qp_tick_p99_us_known_world"] = float(np.percentile(t_world, 99))
    out["qp_known_world_p99_ratio"] = float(np.percentile(t_world, 99) / np.percentile(t_plain, 99))
    return out


def _known_world_route(built):
    """The compiled tick with qp.known_world and one declared box (a table at the arm's
    side, as the human-reach scenario's)."""
    import dataclasses as dc

    from srs_drake.core.obstacle_path import BoxSpec
    from srs_drake.systems.qp_controller import DamperQp

    s = built.scenario
    table = BoxSpec(size=[0.6, 0.5, 0.04], position=[0.45, -0.8, 0.43])
    params = dc.replace(s.qp, known_world=True)
    radii = built.geometry.capsule_radii()
    return DamperQp(built.arm, params, radii, s.reaction.num_points, s.votg, [table])
