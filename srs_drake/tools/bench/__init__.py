"""`srs-drake bench`: speed figures, each measured next to its peer in the same run.

Every figure is the median over repeats of a timed batch (so one noisy moment on a shared
machine moves one repeat, not the figure), and a ratio is only ever formed between two
figures of the same run. Sections are independent functions returning flat dicts whose
keys are the JSON keys of `srs-drake bench --json` (stable: scripts rely on them; new keys
are added, none is renamed).

Sections: ik, votg, control (the RVG update too), qp (the QP peer's tick, compiled
against MathematicalProgram), perception (and the closed loop),
real-arm (robot-sim and control as two processes: the command loop's lateness and rates).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from srs_drake.tools.bench.control import bench_control, bench_rvg
from srs_drake.tools.bench.ik import bench_ik
from srs_drake.tools.bench.perception import bench_loop, bench_perception
from srs_drake.tools.bench.qp import bench_qp
from srs_drake.tools.bench.real_arm import bench_real_arm
from srs_drake.tools.bench.votg import bench_votg

SECTIONS: dict[str, Callable[[bool], dict[str, float]]] = {
    "loop": bench_loop,
    "perception": bench_perception,
    "ik": bench_ik,
    "votg": bench_votg,
    "rvg": bench_rvg,
    "control": bench_control,
    "qp": bench_qp,
    "real-arm": bench_real_arm,
}


def run(quick: bool = False, sections=None, progress=print) -> dict[str, float]:
    import sys

    from tqdm import tqdm

    results: dict[str, float] = {}
    chosen = [name for name in SECTIONS if not sections or name in sections]
    bar = tqdm(chosen, desc="bench", unit="section", disable=not sys.stderr.isatty())
    for name in bar:
        bar.set_postfix_str(name)
        t0 = time.perf_counter()
        results.update(SECTIONS[name](quick))
        if bar.disable:
            progress(f"bench: {name} done in {time.perf_counter() - t0:.1f} s")
    return results


def format_table(results: dict[str, float]) -> str:
    width = max(len(k) for k in results) if results else 10
    lines = [f"{'figure':<{width}}  value", f"{'-' * width}  ----------"]
    for k, v in results.items():
        lines.append(f"{k:<{width}}  {v:.4g}")
    return "\n".join(lines)
