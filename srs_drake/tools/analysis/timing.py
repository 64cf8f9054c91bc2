"""Timing analysis (`srs-drake analyze timing`): from one run, the actual period and jitter of
each periodic system (from its event times), the compute time per callback per system
(mean, p99; exclusive of nested callbacks), the distribution of the sensing-to-command
latency, the ground-truth reaction latency, and the real-time factor."""

from __future__ import annotations

import time

import numpy as np

from srs_drake.assembly.diagram import build_diagram
from srs_drake.assembly.metrics import reaction_latency
from srs_drake.assembly.simulate import simulate
from srs_drake.systems.callback_timing import recording

# The 1 kHz tick is CommandStream's leaf, command_tick.
PERIODIC = ("command_tick", "reaction_vector_generator", "depth_sensor", "obstacle_extractor")


def timing_report(scenario) -> dict:
    built = build_diagram(scenario)
    with recording() as records:
        t0 = time.perf_counter()
        logs, _ = simulate(built, progress=False)
        wall = time.perf_counter() - t0
    by_system: dict[str, list] = {}
    for name, t, dt in records:
        by_system.setdefault(name, []).append((float(t), dt))
    periods, jitter, nominal, callback = {}, {}, {}, {}
    declared = {
        "command_tick": scenario.votg.period,
        "reaction_vector_generator": scenario.reaction.period,
        "depth_sensor": scenario.camera.period,
        "obstacle_extractor": scenario.camera.period,
    }
    for name, rows in by_system.items():
        d = np.array([dt for _, dt in rows]) * 1e6
        callback[name] = {
            "mean": float(d.mean()),
            "p99": float(np.percentile(d, 99)),
            "calls": len(rows),
        }
        if name in PERIODIC:
            times = np.unique([t for t, _ in rows])
            p = np.diff(times)
            periods[name] = float(p.mean())
            jitter[name] = float(np.abs(p - declared[name]).max())
            nominal[name] = declared[name]
    # Sensing to command: an RVG update at t_r acts on the newest frame the extractor had
    # processed (captured at t_c = its update time - its offset); the vOTG takes the new
    # target on its next tick.
    ex_times = np.unique([t for t, _ in by_system.get("obstacle_extractor", [])])
    rvg_times = np.unique([t for t, _ in by_system.get("reaction_vector_generator", [])])
    offset = 1e-3
    ages = []
    for t_r in rvg_times:
        done = ex_times[ex_times <= t_r - 1e-12]
        if done.size:
            ages.append(t_r - (done[-1] - offset) + scenario.votg.period)
    ages = np.array(ages) if ages else np.array([np.nan])
    return {
        "scenario": scenario.name,
        "periods_s": periods,
        "nominal_periods_s": nominal,
        "jitter_s": jitter,
        "callback_us": callback,
        "reaction_latency_s": reaction_latency(built, logs),
        "sensing_to_command_latency_s": {
            "mean": float(np.mean(ages)),
            "p50": float(np.median(ages)),
            "p99": float(np.percentile(ages, 99)),
            "max": float(np.max(ages)),
        },
        "realtime_factor": scenario.duration / wall,
    }


def format_report(rep: dict) -> str:
    lines = [
        f"timing of '{rep['scenario']}' (real-time factor {rep['realtime_factor']:.2f}):",
        "  system                       period (s)   nominal    max jitter   callback mean"
        " / p99 (us)   calls",
    ]
    for name, c in sorted(
        rep["callback_us"].items(), key=lambda kv: -kv[1]["mean"] * kv[1]["calls"]
    ):
        p = rep["periods_s"].get(name)
        ps = f"{p:.6f}" if p is not None else "  (output)"
        nom = rep["nominal_periods_s"].get(name)
        ns = f"{nom:.6f}" if nom is not None else "         "
        js = f"{rep['jitter_s'][name]:.1e}" if name in rep["jitter_s"] else "         "
        lines.append(
            f"  {name:<28} {ps:>10}  {ns:>9}  {js:>9}    {c['mean']:9.1f} / "
            f"{c['p99']:9.1f}   {c['calls']}"
        )
    s = rep["sensing_to_command_latency_s"]
    lines.append(
        f"sensing to command: mean {1e3 * s['mean']:.1f} ms, p99 {1e3 * s['p99']:.1f} "
        f"ms, max {1e3 * s['max']:.1f} ms; reaction latency (ground truth) "
        f"{1e3 * rep['reaction_latency_s']:.0f} ms"
    )
    return "\n".join(lines)


def plot(rep: dict, path) -> None:
    from matplotlib.figure import Figure

    names = sorted(rep["callback_us"], key=lambda n: -rep["callback_us"][n]["mean"])
    fig = Figure(figsize=(7, 3.5))
    ax = fig.subplots()
    ax.barh(names, [rep["callback_us"][n]["mean"] for n in names], label="mean")
    ax.barh(names, [rep["callback_us"][n]["p99"] for n in names], alpha=0.3, label="p99")
    ax.set_xscale("log")
    ax.set_xlabel("compute time per callback (us, exclusive)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
