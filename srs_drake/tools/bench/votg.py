"""The vOTG next to Ruckig: per-tick cost, rest-to-rest time and straightness."""

from __future__ import annotations

import math

import numpy as np

from srs_drake.tools.bench.timing import median_time_per_call


def ruckig_rest_to_rest(e, a_max, dt, box: bool):
    """Ruckig (second order, phase synchronised) from rest at 0 to rest at e, with
    per-axis limits a_max |e_i| / |e| (projected: the same straight-line problem) or
    a_max / sqrt(n) (box limits feasible for the vOTG's norm ball).
    Returns (duration ticks, positions (ticks, n))."""
    from ruckig import InputParameter, OutputParameter, Result, Ruckig, Synchronization

    n = len(e)
    inp = InputParameter(n)
    inp.current_position = [0.0] * n
    inp.target_position = list(e)
    norm = float(np.linalg.norm(e))
    if box:
        inp.max_acceleration = [a_max / math.sqrt(n)] * n
        inp.synchronization = Synchronization.Time
    else:
        inp.max_acceleration = [max(a_max * abs(x) / norm, 1e-12) for x in e]
        inp.synchronization = Synchronization.Phase
    inp.max_velocity = [1e6] * n
    inp.max_jerk = [math.inf] * n
    otg, out = Ruckig(n, dt), OutputParameter(n)
    path = []
    while otg.update(inp, out) == Result.Working:
        out.pass_to_input(inp)
        path.append(list(out.new_position))
    path.append(list(out.new_position))
    return len(path) - 1, np.array(path)


def straightness(path, e) -> float:
    """Largest distance of the path from the segment 0 -> e, relative to |e|."""
    u = np.asarray(e) / np.linalg.norm(e)
    rel = np.asarray(path)
    perp = rel - np.outer(rel @ u, u)
    return float(np.linalg.norm(perp, axis=1).max() / np.linalg.norm(e))


def bench_votg(quick: bool = False) -> dict[str, float]:
    """vOTG per-tick cost next to Ruckig's 7-DoF update, and rest-to-rest time and
    straightness next to Ruckig on the same start, target and limits."""
    repeats = 5 if quick else 9
    ticks = 2000 if quick else 5000
    rng = np.random.default_rng(3)
    out = _votg_tick_costs(rng, ticks, repeats)
    out.update(_ruckig_tick_costs(rng, ticks, repeats))
    out["votg_step_vs_ruckig"] = out["votg_step_us"] / out["ruckig_update_us"]
    out["votg_pose_step_vs_ruckig"] = out["votg_pose_step_us"] / out["ruckig_update_us"]
    out.update(_rest_to_rest(rng, 40 if quick else 150))
    return out


DT = 1e-3


def _votg_tick_costs(rng, ticks: int, repeats: int) -> dict[str, float]:
    """Microseconds per tick of votg_step, a 3-vector group and the pose generator, with
    a new target every tick (never the cheap stopped case)."""
    from srs_drake.core.pose_otg import PoseOtg
    from srs_drake.core.so3 import exp_matrix
    from srs_drake.core.votg import votg_step
    from srs_drake.core.votg_groups import LinearGroup

    targets = rng.uniform(-0.3, 0.3, (ticks, 3)).tolist()

    def run_votg_step():  # SI arguments, validated on every call
        p, v = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for t in targets:
            p, v, _ = votg_step(t, p, v, 2.0, DT, 0.5)

    def run_group():
        g = LinearGroup([0.0, 0.0, 0.0], 2.0, DT, 0.5)
        for t in targets:
            g.set_target(t)
            g.step()

    poses = [(t, exp_matrix(rng.normal(0.0, 0.3, 3)), float(rng.normal(0.0, 0.5))) for t in targets]

    def run_pose():
        otg = PoseOtg([0.0, 0.0, 0.0], np.eye(3), 0.0)
        for p, R, psi in poses:
            otg.set_target(p, R, psi)
            otg.step()

    us = 1e6 / ticks
    return {
        "votg_step_us": us * median_time_per_call(run_votg_step, 1, repeats),
        "votg_group3_step_us": us * median_time_per_call(run_group, 1, repeats),
        "votg_pose_step_us": us * median_time_per_call(run_pose, 1, repeats),
    }


def _ruckig_tick_costs(rng, ticks: int, repeats: int) -> dict[str, float]:
    """Ruckig 7 DoF, a new target every cycle: jerk-limited (its default), second order."""
    from ruckig import InputParameter, OutputParameter, Ruckig

    targets7 = rng.uniform(-1.0, 1.0, (ticks, 7)).tolist()

    def make_ruckig(jerk):
        def run():
            otg, inp, res = Ruckig(7, DT), InputParameter(7), OutputParameter(7)
            inp.max_velocity = [1.0] * 7
            inp.max_acceleration = [2.0] * 7
            inp.max_jerk = [jerk] * 7
            for t in targets7:
                inp.target_position = t
                otg.update(inp, res)
                res.pass_to_input(inp)

        return run

    us = 1e6 / ticks
    return {
        "ruckig_update_us": us * median_time_per_call(make_ruckig(50.0), 1, repeats),
        "ruckig_update_second_order_us": us
        * median_time_per_call(make_ruckig(math.inf), 1, repeats),
    }


def _rest_to_rest(rng, cases: int) -> dict[str, float]:
    """Rest to rest, same start, target and limits: arrival ticks and straightness."""
    from srs_drake.core.votg_groups import LinearGroup

    diffs, ratios_box, straight_votg, straight_box = [], [], [], []
    for _ in range(cases):
        e = rng.normal(0.0, 1.0, 3) * rng.uniform(0.02, 0.4)
        a_max = float(rng.uniform(1.0, 4.0))
        g = LinearGroup([0.0, 0.0, 0.0], a_max, DT)
        g.set_target(e.tolist())
        path = [[0.0, 0.0, 0.0]]
        while g.step()[2]:
            path.append(list(g.P))
        arrival = next(k for k, p in enumerate(path) if p == list(e))
        ticks_proj, _ = ruckig_rest_to_rest(e, a_max, DT, box=False)
        ticks_box, path_box = ruckig_rest_to_rest(e, a_max, DT, box=True)
        diffs.append(arrival - ticks_proj)
        ratios_box.append(arrival / ticks_box)
        straight_votg.append(straightness(path, e))
        straight_box.append(straightness(path_box, e))
    return {
        "votg_arrival_minus_ruckig_projected_ticks_max": float(max(diffs)),
        "votg_arrival_minus_ruckig_projected_ticks_min": float(min(diffs)),
        "votg_time_vs_ruckig_box_mean": float(np.mean(ratios_box)),
        "votg_straightness_max": float(max(straight_votg)),
        "ruckig_box_straightness_max": float(max(straight_box)),
    }
