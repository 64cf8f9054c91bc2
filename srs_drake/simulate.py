"""run_scenario(scenario): simulate with avoidance and the no-avoidance baseline, and
compute the metrics of ARCHITECTURE.md section 4 (keys fixed: scripts rely on them)."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator

from .clearance import ArmGeometry
from .diagram import BuiltDiagram, build_diagram, rvg_params
from .kinematics import rotation_angle_between
from .reaction import closest_point_on_segment, closest_point_on_triangle
from .scenario import Scenario

METRIC_KEYS = (
    "scenario",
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
    arm, s = built.arm, built.scenario
    q_task = np.asarray(s.arm.q_task, float)
    R_task, p_task = arm.tip_pose_matrix(q_task)
    psi_task = arm.arm_angle(q_task)
    t, x = logs["arm_state"]
    q, v = x[:7], x[7:]
    dev_p = dev_R = dev_psi = 0.0
    for k in range(q.shape[1]):
        R, p = arm.tip_pose_matrix(q[:, k])
        dev_p = max(dev_p, float(np.linalg.norm(p - p_task)))
        dev_R = max(dev_R, rotation_angle_between(R, R_task))
        try:
            dev_psi = max(
                dev_psi, abs(math.remainder(arm.arm_angle(q[:, k]) - psi_task, 2 * math.pi))
            )
        except ValueError:
            dev_psi = math.pi
    lo, hi = arm.q_lower[:, None], arm.q_upper[:, None]
    return {
        "max_tip_position_deviation_m": dev_p,
        "max_tip_orientation_deviation_rad": dev_R,
        "max_arm_angle_excursion_rad": dev_psi,
        "max_joint_speed_ratio": float((np.abs(v) / arm.velocity_limits[:, None]).max()),
        "joint_limit_violations": int(np.count_nonzero(np.any((q < lo) | (q > hi), axis=0))),
        "ik_failures": int(logs["ik_status"][1][0].max()),
        "finite": bool(np.all(np.isfinite(x))),
    }


def true_clearance(built: BuiltDiagram, logs) -> np.ndarray:
    """The exact clearance at every logged plant step (m)."""
    spec = built.systems["scripted_obstacle"].specs[0]
    if spec.shape != "sphere":  # capsules: the monitor's 10 ms samples
        return logs["clearance"][1][0]
    if "_geometry" not in built.systems:
        built.systems["_geometry"] = ArmGeometry(
            built.plant, built.scene_graph, built.instance, built.arm
        )
    q = logs["arm_state"][1][:7].T
    centers = logs["obstacle_center"][1][:3].T
    return built.systems["_geometry"].clearance(q, centers, spec.radius)


def reaction_onset(built: BuiltDiagram, logs) -> np.ndarray:
    """Per sample, whether the obstacle (ground truth: its surface) is within the range
    where the RVG's active modes react (rv > 0 below the cut-off of eq. (2)): the hand
    segment W-T for RV_T, the nearest of P, E, A, W for R_theta, and
    sqrt(|OX|^2 + |OQ|^2) (Q on the triangle S, E, W) for delta psi."""
    params = rvg_params(built.scenario)
    d_cut = params.cutoff_distance()
    spec = built.systems["scripted_obstacle"].specs[0]
    q = logs["arm_state"][1][:7]
    centers = logs["obstacle_center"][1][:3]
    onset = np.zeros(q.shape[1], bool)
    for k in range(q.shape[1]):
        pts = built.arm.points(q[:, k])
        c = centers[:, k]
        d_T = np.linalg.norm(c - closest_point_on_segment(pts["W"], pts["T"], c)) - spec.radius
        d_X = min(np.linalg.norm(c - pts[n]) for n in ("P", "E", "A", "W")) - spec.radius
        d_Q = np.linalg.norm(c - closest_point_on_triangle(pts["S"], pts["E"], pts["W"], c))
        d_Q = max(d_Q - spec.radius, 0.0)
        onset[k] = (
            ("tip" in params.modes and d_T < d_cut)
            or ("wrist" in params.modes and min(d_T, d_X) < d_cut)
            or ("arm" in params.modes and np.hypot(max(d_X, 0.0), d_Q) < d_cut)
        )
    return onset


def reaction_latency(built: BuiltDiagram, logs) -> float:
    """Time from the obstacle first entering the RVG's reaction range (ground truth) to
    the first change of the pose command: one camera frame, the extraction and up to one
    RVG period. NaN if it never came within range; inf if the command never changed."""
    t = logs["arm_state"][0]
    t_enter = _first(reaction_onset(built, logs), t)
    if math.isnan(t_enter):
        return math.nan
    tc, cmd = logs["pose_command"]
    changed = np.any(np.abs(cmd - cmd[:, :1]) > 1e-12, axis=0) & (tc >= t_enter)
    t_change = _first(changed, tc)
    return t_change - t_enter if not math.isnan(t_change) else math.inf


def run_scenario(
    scenario: Scenario, baseline: bool = True, progress: bool | None = None, meshcat=None
) -> RunResult:
    """Simulates the scenario with avoidance (and the baseline), returns logs and the
    metrics of ARCHITECTURE.md (metrics_extra holds a few more)."""
    built = build_diagram(scenario, avoidance=True, meshcat=meshcat)
    logs, wall = simulate(built, f"{scenario.name}", progress)
    m = arm_metrics(built, logs)
    clearance = true_clearance(built, logs)
    logs["true_clearance"] = (logs["arm_state"][0], clearance[None, :])
    metrics = {
        "scenario": scenario.name,
        "duration_s": scenario.duration,
        "min_clearance_m": float(clearance.min()),
        "collided": bool(clearance.min() < 0.0),
        "reaction_latency_s": reaction_latency(built, logs),
        "camera_frames": int(logs["camera_status"][1][0].max()),
        "rvg_updates": int(logs["rvg_status"][1][0].max()),
        "realtime_factor": scenario.duration / wall,
    }
    metrics.update({k: m[k] for k in m if k != "finite"})
    result = RunResult(metrics, logs, built=built)
    metrics["min_clearance_baseline_m"] = math.nan
    metrics["collided_baseline"] = None
    if baseline:
        b_built = build_diagram(scenario, avoidance=False)
        b_logs, _ = simulate(b_built, f"{scenario.name} (baseline)", progress)
        b_clear = true_clearance(b_built, b_logs)
        b_logs["true_clearance"] = (b_logs["arm_state"][0], b_clear[None, :])
        metrics["min_clearance_baseline_m"] = float(b_clear.min())
        metrics["collided_baseline"] = bool(b_clear.min() < 0.0)
        result.baseline_logs, result.baseline_built = b_logs, b_built
    result.metrics = {k: metrics[k] for k in METRIC_KEYS}
    result.extra = {"all_finite": m["finite"]}
    return result
