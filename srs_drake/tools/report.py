"""Outputs of `srs-drake run` and `srs-drake diagram`: metrics.json, figures, summary.md,
and the graphviz export of the diagram (log.npz: outputs.write_log)."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from srs_drake.assembly.simulate import METRIC_KEYS, RunResult
from srs_drake.tools.outputs import write_json


def write_metrics(result: RunResult, folder: Path) -> None:
    """metrics.json: the METRIC_KEYS (strict JSON: a non-finite value is null with its
    reason in `<key>_why`) and the provenance block."""
    scenario = result.built.scenario if result.built is not None else None
    write_json(folder / "metrics.json", {k: result.metrics[k] for k in METRIC_KEYS}, scenario)


def _commanded_points(result: RunResult, stride: int):
    """Commanded tip, wrist and elbow positions from the pose command (IK on the arm's
    branch, hinted by the measured joints), every `stride` samples."""
    arm = result.built.arm
    _, cmd = result.logs["pose_command"]
    _, x = result.logs["arm_state"]
    out = {"T": [], "W": [], "E": []}
    for k in range(0, cmd.shape[1], stride):
        q_hint = x[:7, min(k, x.shape[1] - 1)]
        try:
            q = arm.ik_nearest((cmd[3:12, k].reshape(3, 3), cmd[0:3, k]), cmd[12, k], q_hint)
        except ValueError:
            continue
        pts = arm.points(q)
        for key in out:
            out[key].append(pts[key])
    return {k: np.array(v) for k, v in out.items()}


def plot_trajectories(result: RunResult, path: Path) -> None:
    """The paper's Fig. 9: commands as hollow circles, trajectories as lines (tip red,
    wrist blue, elbow green), and the obstacle point seen by the camera (light blue)."""
    from matplotlib.figure import Figure

    arm = result.built.arm
    _, x = result.logs["arm_state"]
    actual = {"T": [], "W": [], "E": []}
    for k in range(0, x.shape[1], 10):
        pts = arm.points(x[:7, k])
        for key in actual:
            actual[key].append(pts[key])
    commanded = _commanded_points(result, 120)
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    colors = {"T": "red", "W": "blue", "E": "green"}
    names = {"T": "tip", "W": "wrist", "E": "elbow"}
    for key in ("T", "W", "E"):
        a = np.array(actual[key])
        ax.plot(a[:, 0], a[:, 1], a[:, 2], color=colors[key], label=f"{names[key]} trajectory")
        c = commanded[key]
        if c.size:
            ax.scatter(
                c[:, 0],
                c[:, 1],
                c[:, 2],
                facecolors="none",
                edgecolors=colors[key],
                label=f"{names[key]} command",
            )
    seen = np.zeros((3, 0))
    if "obstacle_found" in result.logs:  # methods with the camera
        found = result.logs["obstacle_found"][1][0] > 0.5
        seen = result.logs["obstacle_points"][1][:3, found]
    if seen.size:
        step = max(1, seen.shape[1] // 60)
        ax.scatter(
            seen[0, ::step],
            seen[1, ::step],
            seen[2, ::step],
            facecolors="none",
            edgecolors="deepskyblue",
            label="closest obstacle point",
        )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{result.metrics['scenario']}: commands (o) and trajectories")
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_clearance(result: RunResult, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3.5))

    ax = fig.subplots()
    t, c = result.logs["true_clearance"]
    ax.plot(t, 100 * c[0], label=f"{result.metrics['method']}")
    if result.baseline_logs:
        tb, cb = result.baseline_logs["true_clearance"]
        ax.plot(tb, 100 * cb[0], "--", label=f"{result.metrics['baseline']} (baseline)")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("clearance (cm)")
    ax.set_title(f"{result.metrics['scenario']}: ground-truth clearance arm - obstacle")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _collided(m) -> str:
    """False, or what the arm touched (obstacle, floor, self)."""
    return m["collided_with"] if m["collided"] else "False"


def summary_table(results: list[RunResult]) -> str:
    rows = [
        "| scenario | method / baseline | min clearance (cm) | baseline (cm) | "
        "collided / baseline | tip dev (mm) | tool dev (mrad) | psi excursion (rad) | "
        "max joint speed / limit | max joint accel / limit | IK failures | latency (ms) | "
        "return (s) | real-time factor |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        m = r.metrics
        ret = m["return_time_s"]
        rows.append(
            f"| {m['scenario']} | {m['method']} / {m['baseline']} | "
            f"{100 * m['min_clearance_m']:+.1f} | "
            f"{100 * m['min_clearance_baseline_m']:+.1f} | {_collided(m)} / "
            f"{m['collided_baseline']} | {1e3 * m['max_tip_position_deviation_m']:.3g} | "
            f"{1e3 * m['max_tip_orientation_deviation_rad']:.3g} | "
            f"{m['max_arm_angle_excursion_rad']:.2f} | {m['max_joint_speed_ratio']:.3f} | "
            f"{m['max_commanded_acceleration_ratio']:.3f} | "
            f"{m['ik_failures']} | {1e3 * m['reaction_latency_s']:.0f} | "
            f"{'n/a' if math.isnan(ret) else f'{ret:.2f}'} | {m['realtime_factor']:.2f} |"
        )
    return "\n".join(rows) + "\n"


# ---------------------------------------------------------------- the diagram picture


def normalized_dot(diagram) -> str:
    """Drake's graphviz text with system ids renumbered in order of appearance and the
    edges sorted, so that the text does not depend on how many systems the process
    created before."""
    text = diagram.GetGraphvizString(max_depth=1)
    mapping = {}

    def renumber(m):
        key = m.group(2)
        if key not in mapping:
            mapping[key] = str(len(mapping))
        return m.group(1) + mapping[key]

    text = re.sub(r"\b(digraph _|cluster|s)(\d+)", renumber, text)
    # Drake emits the edges in an order that varies between processes: sort them.
    lines = text.split("\n")
    edge_rows = [i for i, line in enumerate(lines) if "->" in line]
    for i, line in zip(edge_rows, sorted(lines[i] for i in edge_rows)):
        lines[i] = line
    return "\n".join(lines)


def graphviz_program() -> str | None:
    """A graphviz renderer: a system `dot`, or the graphviz-pure package's."""
    found = shutil.which("dot") or shutil.which("graphviz-pure")
    if found:
        return found
    candidate = Path(sys.executable).parent / "graphviz-pure"
    return str(candidate) if candidate.exists() else None


def export_diagram(diagram, folder: Path, stem: str = "srs_drake") -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    dot = normalized_dot(diagram)
    paths = [folder / f"{stem}.dot"]
    paths[0].write_text(dot)
    program = graphviz_program()
    if program is None:
        raise RuntimeError("no graphviz renderer: install graphviz-pure (pip) or graphviz")
    for fmt in ("svg", "png"):
        out = folder / f"{stem}.{fmt}"
        subprocess.run([program, f"-T{fmt}", "-o", str(out)], input=dot.encode(), check=True)
        paths.append(out)
    return paths
