"""run_scenario(scenario): simulate with avoidance and the no-avoidance baseline, and
compute the metrics (srs_drake.assembly.metrics). METRIC_KEYS are the keys of
metrics.json (assembly.metric_keys: scripts rely on them, so they are fixed; new ones are
added at the end)."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

from pydrake.systems.analysis import Simulator

from srs_drake.assembly.diagram import BuiltDiagram, build_diagram
from srs_drake.assembly.metric_keys import METRIC_KEYS
from srs_drake.assembly.metrics import (
    ground_truth_metrics,
    reaction_latency,
    reaction_onset,
    read_logs,
    return_time,
)
from srs_drake.assembly.scenario import Scenario
from srs_drake.systems.depth_sensor import DepthSensorStatus
from srs_drake.systems.reaction_vector_generator import RvgStatus


@dataclass
class RunResult:
    metrics: dict
    logs: dict  # name -> (times, data) of the avoidance run
    baseline_logs: dict = field(default_factory=dict)
    built: BuiltDiagram | None = None
    baseline_built: BuiltDiagram | None = None
    extra: dict = field(default_factory=dict)  # checks beyond metrics.json (all_finite)


class Progress:
    """Progress of a simulation on a terminal (tqdm: simulated seconds, rate, time left);
    silent when not a terminal."""

    def __init__(self, label: str, total: float, stream=None, enabled=None):
        from tqdm import tqdm

        stream = stream or sys.stderr
        enabled = stream.isatty() if enabled is None else enabled
        self._bar = tqdm(
            total=total,
            desc=label,
            unit="sim s",
            file=stream,
            disable=not enabled,
            bar_format="{desc:<28} {bar} {n:.2f}/{total:.2f} sim s [{elapsed}<{remaining}, "
            "{rate_fmt}]",
        )
        self._t = 0.0

    def update(self, t: float) -> None:
        self._bar.update(t - self._t)
        self._t = t

    def done(self) -> None:
        self._bar.close()


def simulate(
    built: BuiltDiagram, label: str = "", progress: bool | None = None, realtime_rate=None
):
    """Runs one built diagram for the scenario's duration. Returns (logs, wall seconds).

    With a visualizer the run is recorded for a replay; realtime_rate (a number) also
    paces the simulation and draws it live, None runs as fast as it can."""
    sim = Simulator(built.diagram)
    if realtime_rate is not None:
        sim.set_target_realtime_rate(float(realtime_rate))
    if built.visualizer is not None:
        live = realtime_rate is not None
        built.visualizer.StartRecording(set_transforms_while_recording=live)
    sim.Initialize()
    duration = built.scenario.duration
    bar = Progress(label or built.scenario.name, duration, enabled=progress)
    t0 = time.perf_counter()
    t = 0.0
    while t < duration - 1e-12:
        t = min(duration, t + 0.1)
        sim.AdvanceTo(t)
        bar.update(t)
    wall = time.perf_counter() - t0
    bar.done()
    if built.visualizer is not None:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
    return read_logs(built, sim.get_context()), wall


def _last_count(logs, name: str, status_type, field: str) -> int:
    """The final value of a counter in a logged status port (0 if it was not logged)."""
    if name not in logs:
        return 0
    return int(logs[name][1][status_type._fields.index(field)].max())


def run_method(
    scenario: Scenario,
    method: str,
    progress: bool | None = None,
    meshcat=None,
    label="",
    realtime_rate=None,
) -> tuple[BuiltDiagram, dict, dict]:
    """Simulates one method on the scenario: (built, logs, metrics). The metrics are the
    METRIC_KEYS that describe one run, plus all_finite."""
    built = build_diagram(scenario, meshcat=meshcat, method=method)
    logs, wall = simulate(built, label or f"{scenario.name} [{method}]", progress, realtime_rate)
    shared, deviations = ground_truth_metrics(built, logs)
    onset = reaction_onset(built, logs)
    metrics = {
        "method": method,
        "duration_s": scenario.duration,
        **shared,
        "reaction_latency_s": reaction_latency(built, logs, onset),
        "return_time_s": return_time(built, logs, deviations, onset),
        "camera_frames": _last_count(logs, "camera_status", DepthSensorStatus, "captured"),
        "rvg_updates": _last_count(logs, "rvg_status", RvgStatus, "updates"),
        "realtime_factor": scenario.duration / wall,
    }
    return built, logs, metrics


def run_scenario(
    scenario: Scenario,
    baseline: bool = True,
    progress: bool | None = None,
    meshcat=None,
    realtime_rate=None,
) -> RunResult:
    """Simulates the scenario with its method (and its baseline method), returns logs and
    the METRIC_KEYS metrics (result.extra holds all_finite)."""
    built, logs, m = run_method(
        scenario, scenario.method, progress, meshcat, scenario.name, realtime_rate
    )
    metrics = dict(m, scenario=scenario.name, baseline=scenario.baseline)
    result = RunResult(metrics, logs, built=built)
    metrics["min_clearance_baseline_m"] = math.nan
    metrics["collided_baseline"] = None
    if baseline:
        b_built, b_logs, b = run_method(
            scenario, scenario.baseline, progress, label=f"{scenario.name} ({scenario.baseline})"
        )
        metrics["min_clearance_baseline_m"] = b["min_clearance_m"]
        metrics["collided_baseline"] = b["collided"]
        result.baseline_logs, result.baseline_built = b_logs, b_built
    result.metrics = {k: metrics[k] for k in METRIC_KEYS}
    result.extra = {"all_finite": m["all_finite"]}
    return result
