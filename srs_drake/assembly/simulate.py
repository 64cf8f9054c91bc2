"""run_scenario(scenario): simulate with avoidance and the no-avoidance baseline, and
compute the metrics of ARCHITECTURE.md section 4 (keys fixed: scripts rely on them; this
adds method, baseline and return_time_s)."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator

from srs_drake.assembly.diagram import BuiltDiagram, build_diagram, rvg_params
from srs_drake.assembly.scenario import Scenario
from srs_drake.core.geometry import segment_distances, triangle_distances
from srs_drake.plant.arm_geometry import ArmGeometry

METRIC_KEYS = (
    "scenario",
    "method",
    "baseline",
    "duration_s",
    "min_clearance_m",
    "min_clearance_baseline_m",
    "collided",
    "collided_baseline",
    "max_tip_position_deviation_m",
    "max_tip_orientation_deviation_rad",
    "max_arm_angle_excursion_rad",
    "max_joint_speed_ratio",
    "joint_limit_violations",
    "ik_failures",
    "reaction_latency_s",
    "return_time_s",
    "camera_frames",
    "rvg_updates",
    "realtime_factor",
)


@dataclass
class RunResult:
    metrics: dict
    logs: dict  # name -> (times, data) of the avoidance run
    baseline_logs: dict = field(default_factory=dict)
    built: BuiltDiagram | None = None
    baseline_built: BuiltDiagram | None = None
    extra: dict = field(default_factory=dict)  # checks beyond metrics.json (all_finite)


class Progress:
    """A one-line progress bar on a terminal (silent when not a terminal)."""

    def __init__(self, label: str, total: float, stream=None, enabled=None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.label, self.total, self.t0 = label, total, time.perf_counter()

    def update(self, t: float) -> None:
        if not self.enabled:
            return
        frac = min(1.0, t / self.total)
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        wall = time.perf_counter() - self.t0
        self.stream.write(
            f"\r{self.label:<28} [{bar}] {t:5.2f}/{self.total:.2f} s  {wall:5.1f} s wall"
        )
        self.stream.flush()

    def done(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def simulate(built: BuiltDiagram, label: str = "", progress: bool | None = None):
    """Runs one built diagram for the scenario's duration. Returns (logs, wall seconds)."""
    sim = Simulator(built.diagram)
    if built.visualizer is not None:
        built.visualizer.StartRecording(set_transforms_while_recording=False)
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
    ctx = sim.get_context()
    logs = {}
    for name, logger in built.loggers.items():
        log = logger.FindLog(ctx)
        logs[name] = (log.sample_times().copy(), log.data().copy())
    return logs, wall


def _first(mask, times):
    idx = np.flatnonzero(mask)
    return float(times[idx[0]]) if idx.size else math.nan


def arm_metrics(built: BuiltDiagram, logs) -> dict:
    """Deviations from the task pose (the logged one: it may move), joint speeds and
    limits, IK failures, and whether every state is finite."""
    arm = built.arm
    t, x = logs["arm_state"]
    q, v = x[:7], x[7:]
    task = logs["task_pose"][1]
    n = min(q.shape[1], task.shape[1])
    dev_p, dev_R, dev_psi = tip_deviation(arm, q[:, :n], task[:, :n])
    lo, hi = arm.q_lower[:, None], arm.q_upper[:, None]
    return {
        "max_tip_position_deviation_m": float(dev_p.max()),
        "max_tip_orientation_deviation_rad": float(dev_R.max()),
        "max_arm_angle_excursion_rad": float(dev_psi.max()),
        "max_joint_speed_ratio": float((np.abs(v) / arm.velocity_limits[:, None]).max()),
        "joint_limit_violations": int(np.count_nonzero(np.any((q < lo) | (q > hi), axis=0))),
        "ik_failures": int(logs["ik_status"][1][0].max()),
        "finite": bool(np.all(np.isfinite(x))),
        "_deviations": (dev_p, dev_R, dev_psi),
    }


def tip_deviation(arm, q: np.ndarray, task: np.ndarray):
    """Per sample: tip position error (m), tool orientation error (rad) and arm-angle
    excursion (rad; pi where the arm angle is undefined) against the task poses (13, N)."""
    fk = arm.fk_batch(q.T)
    dev_p = np.linalg.norm(fk["T"] - task[:3].T, axis=1)
    R_task = task[3:12].T.reshape(-1, 3, 3)
    # The angle of R R_task^T from its trace and its skew part (accurate near 0 and pi).
    M = fk["R_WT"] @ np.transpose(R_task, (0, 2, 1))
    cos = 0.5 * (np.trace(M, axis1=1, axis2=2) - 1.0)
    sin = 0.5 * np.linalg.norm(
        np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], 1),
        axis=1,
    )
    dev_R = np.arctan2(sin, cos)
    dev_psi = np.abs(np.remainder(fk["psi"] - task[12] + np.pi, 2 * np.pi) - np.pi)
    dev_psi[np.isnan(dev_psi)] = np.pi
    return dev_p, dev_R, dev_psi


# Back at the task pose: within these of it (tip position m, orientation rad, arm angle rad).
RETURN_TOLERANCE = (0.01, 0.02, 0.02)


def return_time(built: BuiltDiagram, logs, deviations, onset=None) -> float:
    """Time from the obstacles last leaving the reaction range (ground truth) until the
    arm is back within RETURN_TOLERANCE of the task pose for good (s). NaN if the obstacles
    never came within range or never left it; inf if the arm had not returned by the end."""
    t = logs["arm_state"][0]
    onset = reaction_onset(built, logs) if onset is None else onset
    if not onset.any() or onset[-1]:
        return math.nan
    i_left = int(np.flatnonzero(onset)[-1]) + 1
    dev_p, dev_R, dev_psi = deviations
    tol_p, tol_R, tol_psi = RETURN_TOLERANCE
    away = (dev_p > tol_p) | (dev_R > tol_R) | (dev_psi > tol_psi)
    away = away[: t.size]
    if away[-1]:
        return math.inf
    later = np.flatnonzero(away[i_left:])
    i_back = i_left + (int(later[-1]) + 1 if later.size else 0)
    return float(t[i_back] - t[i_left])


def true_clearance(built: BuiltDiagram, logs) -> np.ndarray:
    """The exact clearance at every logged plant step (m): the least over the obstacles."""
    specs = built.systems["scripted_obstacle"].specs
    if any(spec.shape != "sphere" for spec in specs):  # capsules: the monitor's 10 ms samples
        return logs["clearance"][1][0]
    if "_geometry" not in built.systems:
        built.systems["_geometry"] = ArmGeometry(
            built.plant, built.scene_graph, built.instance, built.arm
        )
    q = logs["arm_state"][1][:7].T
    centers = logs["obstacle_center"][1].T
    geometry = built.systems["_geometry"]
    return np.min(
        [
            geometry.clearance(q, centers[:, 3 * i : 3 * i + 3], sp.radius)
            for i, sp in enumerate(specs)
        ],
        axis=0,
    )


def reaction_onset(built: BuiltDiagram, logs) -> np.ndarray:
    """Per sample, whether an obstacle (ground truth: its surface) is within the range
    where the RVG's active modes react (rv > 0 below the cut-off of eq. (2)): the hand
    segment W-T for RV_T, the nearest of P, E, A, W for R_theta, and
    sqrt(|OX|^2 + |OQ|^2) (Q on the triangle S, E, W) for delta psi. A method without the
    RVG uses the scenario's modes (its range is where the RVG would react)."""
    params = rvg_params(built.scenario, built.method)
    d_cut = params.cutoff_distance()
    specs = built.systems["scripted_obstacle"].specs
    fk = built.arm.fk_batch(logs["arm_state"][1][:7].T)
    centers = logs["obstacle_center"][1].T
    onset = np.zeros(centers.shape[0], bool)
    for i, spec in enumerate(specs):
        c = centers[:, 3 * i : 3 * i + 3]
        d_T = segment_distances(fk["W"], fk["T"], c) - spec.radius
        d_X = np.min([np.linalg.norm(c - fk[n], axis=1) for n in ("P", "E", "A", "W")], axis=0)
        d_X = d_X - spec.radius
        d_Q = np.maximum(triangle_distances(fk["S"], fk["E"], fk["W"], c) - spec.radius, 0.0)
        if "tip" in params.modes:
            onset |= d_T < d_cut
        if "wrist" in params.modes:
            onset |= np.minimum(d_T, d_X) < d_cut
        if "arm" in params.modes:
            onset |= np.hypot(np.maximum(d_X, 0.0), d_Q) < d_cut
    return onset


def reaction_latency(built: BuiltDiagram, logs, onset=None) -> float:
    """Time from an obstacle first entering the RVG's reaction range (ground truth) to
    the first RVG update with a non-zero reaction: one camera frame, the extraction and up
    to one RVG period (a camera frame with trigger = "event"). NaN if it never came within
    range (or the method has no RVG); inf if the RVG never reacted."""
    if "reaction" not in logs:
        return math.nan
    t = logs["arm_state"][0]
    onset = reaction_onset(built, logs) if onset is None else onset
    t_enter = _first(onset, t)
    if math.isnan(t_enter):
        return math.nan
    tr, rv = logs["reaction"]
    reacting = (np.any(rv[:3] != 0.0, axis=0) | (rv[3] > 0.0) | (rv[7] != 0.0)) & (tr >= t_enter)
    t_react = _first(reacting, tr)
    return t_react - t_enter if not math.isnan(t_react) else math.inf


def run_method(
    scenario: Scenario, method: str, progress: bool | None = None, meshcat=None, label=""
) -> tuple[BuiltDiagram, dict, dict]:
    """Simulates one method on the scenario: (built, logs, metrics). The metrics are
    those of ARCHITECTURE.md section 4 that describe one run, plus return_time_s and
    all_finite."""
    built = build_diagram(scenario, meshcat=meshcat, method=method)
    logs, wall = simulate(built, label or f"{scenario.name} [{method}]", progress)
    m = arm_metrics(built, logs)
    clearance = true_clearance(built, logs)
    logs["true_clearance"] = (logs["arm_state"][0], clearance[None, :])
    onset = reaction_onset(built, logs)
    metrics = {
        "method": method,
        "duration_s": scenario.duration,
        "min_clearance_m": float(clearance.min()),
        "collided": bool(clearance.min() < 0.0),
        "reaction_latency_s": reaction_latency(built, logs, onset),
        "return_time_s": return_time(built, logs, m["_deviations"], onset),
        "camera_frames": int(logs["camera_status"][1][0].max()) if "camera_status" in logs else 0,
        "rvg_updates": int(logs["rvg_status"][1][0].max()) if "rvg_status" in logs else 0,
        "realtime_factor": scenario.duration / wall,
        "all_finite": m["finite"],
    }
    metrics.update({k: v for k, v in m.items() if k not in ("finite", "_deviations")})
    return built, logs, metrics


def run_scenario(
    scenario: Scenario, baseline: bool = True, progress: bool | None = None, meshcat=None
) -> RunResult:
    """Simulates the scenario with its method (and its baseline method), returns logs and
    the metrics of ARCHITECTURE.md (result.extra holds all_finite)."""
    built, logs, m = run_method(scenario, scenario.method, progress, meshcat, scenario.name)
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
