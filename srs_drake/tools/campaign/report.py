"""The campaign report: the summary table, the breakdown by targeted part and speed, and
the plots (drawn on matplotlib Figures, without touching the global backend)."""

import math
from pathlib import Path

import numpy as np

from srs_drake.assembly.methods import ABLATION
from srs_drake.assembly.methods import label as method_label
from srs_drake.tools.campaign.config import CampaignConfig
from srs_drake.tools.campaign.sampling import campaign_arm
from srs_drake.tools.campaign.statistics import DEPTH_BANDS, paired_counts, summarize
from srs_drake.tools.campaign.table import read_rows
from srs_drake.tools.outputs import write_json


def _pct(x) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.1f} %"


def _cm(x) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:+.1f}"


def _ms(x) -> str:
    return "n/a" if not math.isfinite(x) else f"{1000 * x:.0f}"


def format_summary(summary: dict) -> str:
    """The per-method table (Markdown)."""
    lines = [
        "| method | runs | failed | collisions | rate | Wilson 95 % | clearance median / p5 / "
        "min (cm) | latency median / p95 / max (ms) | max joint speed / limit | limit "
        "violations | IK-hold runs | non-finite |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m, s in summary.items():
        lo, hi = s["collision_rate_ci95"]
        lines.append(
            f"| {method_label(m)} | {s['runs']} | {s['failed']} | {s['collisions']} | "
            f"{_pct(s['collision_rate'])} | {_pct(lo)} - {_pct(hi)} | "
            f"{_cm(s['min_clearance_median_m'])} / {_cm(s['min_clearance_p05_m'])} / "
            f"{_cm(s['min_clearance_min_m'])} | {_ms(s['reaction_latency_median_s'])} / "
            f"{_ms(s['reaction_latency_p95_s'])} / {_ms(s['reaction_latency_max_s'])} | "
            f"{s['max_joint_speed_ratio']:.3f} | {s['joint_limit_violations']} | "
            f"{s['ik_failure_runs']} | {s['non_finite_runs']} |"
        )
    return "\n".join(lines) + "\n"


def format_depth_and_cost(summary: dict) -> str:
    """Collision depth bands and the task's cost of avoiding, per method (Markdown)."""
    bands = [round(b * 100) for b in DEPTH_BANDS]
    lines = [
        "| method | collisions | "
        + " | ".join(f"> {b} cm" for b in bands)
        + " | tip deviation median / max (mm) | return median (s) | never returned |",
        "|---|---|" + "---|" * len(bands) + "---|---|---|",
    ]
    for m, s in summary.items():
        deeper = " | ".join(str(s[f"collisions_deeper_than_{b}cm"]) for b in bands)
        ret = s["return_time_median_s"]
        lines.append(
            f"| {method_label(m)} | {s['collisions']} | {deeper} | "
            f"{1e3 * s['tip_deviation_median_m']:.0f} / {1e3 * s['tip_deviation_max_m']:.0f} | "
            f"{'n/a' if not math.isfinite(ret) else f'{ret:.2f}'} | {s['never_returned_runs']} |"
        )
    return "\n".join(lines) + "\n"


def plot_campaign(rows: list[dict], summary: dict, out_dir) -> list[Path]:
    """collision_rate.png (rates with Wilson 95 % intervals), clearance.png (the
    distribution of each run's minimum clearance) and latency.png (reaction latency of
    the RVG methods)."""
    out_dir = Path(out_dir)
    methods = list(summary)
    if not methods:  # no row yet (--limit 0): nothing to draw
        return []
    labels = [method_label(m) for m in methods]
    figures = [
        ("collision_rate.png", _plot_rates(summary, methods, labels)),
        ("clearance.png", _plot_clearance(rows, methods, labels)),
        ("latency.png", _plot_latency(rows, methods)),
    ]
    paths = []
    for name, fig in figures:
        if fig is not None:
            fig.tight_layout()
            paths.append(out_dir / name)
            fig.savefig(paths[-1], dpi=120)
    return paths


def _plot_rates(summary, methods, labels):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(7.0, 0.8 * len(methods)), 4.4))
    ax = fig.subplots()
    rate = np.array([summary[m]["collision_rate"] for m in methods]) * 100
    ci = np.array([summary[m]["collision_rate_ci95"] for m in methods]) * 100
    ax.bar(labels, rate, color="#4c72b0")
    ax.errorbar(labels, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate], fmt="none", c="k", capsize=4)
    for x, (r, m) in enumerate(zip(rate, methods)):
        n = summary[m]["runs"] - summary[m]["failed"]
        ax.text(x, ci[x, 1] + 1.5, f"{r:.1f} %\n(n={n})", ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("collision rate (%)")
    ax.set_ylim(0, max(10.0, float(np.nanmax(ci[:, 1]))) * 1.18)
    ax.set_title("Collisions per method, Wilson 95 % intervals")
    ax.tick_params(axis="x", labelsize=8)
    for label in ax.get_xticklabels():  # long names: slanted, ending under their bar
        label.set_rotation(30)
        label.set_horizontalalignment("right")
    return fig


def _plot_clearance(rows, methods, labels):
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3.6))
    ax = fig.subplots()
    colors = colormaps["tab20" if len(methods) > 10 else "tab10"].colors
    for i, (m, label) in enumerate(zip(methods, labels)):
        c = np.sort(
            [r["min_clearance_m"] * 100 for r in rows if r["method"] == m and not r["error"]]
        )
        if c.size:
            style = "--" if m in ABLATION else "-"
            y = np.arange(1, c.size + 1) / c.size
            ax.step(c, y, where="post", label=label, color=colors[i % len(colors)], ls=style)
    ax.axvline(0.0, c="r", lw=0.8, ls="--")
    ax.set_xlabel("minimum clearance of a run (cm; < 0 is a collision)")
    ax.set_ylabel("fraction of runs")
    ax.set_title("Distribution of the minimum clearance (ECDF)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _plot_latency(rows, methods):
    """The RVG methods' reaction latency histogram, or None without them."""
    from matplotlib.figure import Figure

    rvg = [m for m in methods if m in ("rvg", "rvg-event")]
    if not rvg:
        return None
    fig = Figure(figsize=(7, 3.2))
    ax = fig.subplots()
    bins = np.linspace(0.0, 300.0, 61)
    for m in rvg:
        lat = np.array(
            [r["reaction_latency_s"] for r in rows if r["method"] == m and not r["error"]]
        )
        lat = lat[np.isfinite(lat)] * 1000
        if lat.size:
            beyond = int(np.sum(lat > bins[-1]))
            ax.hist(
                np.minimum(lat, bins[-1] - 1e-9),
                bins=bins,
                histtype="step",
                lw=1.5,
                label=f"{method_label(m)} (n={lat.size}; {beyond} beyond "
                f"{bins[-1]:.0f} ms, in the last bin)",
            )
    ax.axvline(1000 / 30, c="grey", ls=":", lw=1)
    ax.text(1000 / 30 + 2, ax.get_ylim()[1] * 0.9, "one frame", fontsize=7, color="grey")
    ax.set_xlabel("reaction latency (ms): obstacle in range -> first non-zero reaction")
    ax.set_ylabel("runs")
    ax.legend(fontsize=8)
    return fig


def breakdown(config: CampaignConfig, rows: list[dict], methods) -> str:
    """Collisions by where the obstacle aimed (upper arm, forearm, hand: the segments of
    S-E-W-T at the task configuration) and by its speed (CampaignConfig.speed_band), per
    method."""
    pts = campaign_arm(config.scenario.arm).points(config.scenario.arm.q_task)
    L = [float(np.linalg.norm(pts[b] - pts[a])) for a, b in (("S", "E"), ("E", "W"), ("W", "T"))]
    cuts = np.cumsum(L)[:2] / sum(L)
    head = ["upper arm", "forearm", "hand", *config.speed_band_names()]
    lines = [
        "| method | " + " | ".join(head) + " |",
        "|---|" + "---|" * len(head),
    ]
    for m in methods:
        ok = [r for r in rows if r["method"] == m and not r["error"]]
        part = np.searchsorted(cuts, [r["target_fraction"] for r in ok], side="right")
        vbin = [config.speed_band(r["speed_mps"]) for r in ok]
        cells = []
        for groups in (part, vbin):
            for g in range(3):
                sel = [r for r, x in zip(ok, groups) if x == g]
                k = sum(bool(r["collided"]) for r in sel)
                cells.append(f"{k}/{len(sel)}" + (f" ({100 * k / len(sel):.0f} %)" if sel else ""))
        lines.append(f"| {method_label(m)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def format_paired(pairs: dict, reference: str) -> str:
    """Paired counts against `reference` (Markdown)."""
    name = method_label(reference)
    lines = [
        f"| vs | runs | only {name} | only the other | exact McNemar p |",
        "|---|---|---|---|---|",
    ]
    for m, p in pairs.items():
        lines.append(
            f"| {method_label(m)} | {p['runs']} | {p[f'only_{reference}']} | {p[f'only_{m}']} "
            f"| {p['mcnemar_p']:.3g} |"
        )
    return "\n".join(lines) + "\n"


def format_budget_and_contacts(summary: dict) -> str:
    """Peak joint speed and acceleration over the limits, and collisions by what the arm
    touched, per method (Markdown)."""
    boxes = any(s.get("collisions_box", 0) for s in summary.values())  # a table was hit
    kinds = (
        "the obstacle / the floor / a box / itself"
        if boxes
        else "the obstacle / the floor / itself"
    )
    lines = [
        f"| method | collisions | with {kinds} | max joint speed / "
        "limit | max joint accel / limit, commanded / measured |",
        "|---|---|---|---|---|",
    ]
    for m, s in summary.items():
        a, b = s["max_commanded_acceleration_ratio"], s["max_measured_acceleration_ratio"]
        box = f"{s.get('collisions_box', 0)} / " if boxes else ""
        lines.append(
            f"| {method_label(m)} | {s['collisions']} | {s['collisions_obstacle']} / "
            f"{s['collisions_floor']} / {box}{s['collisions_self']} | "
            f"{s['max_joint_speed_ratio']:.3f} | {a:.3f} / {b:.3f} |"
        )
    return "\n".join(lines) + "\n"


def best_two(summary: dict) -> list[str]:
    """The two methods (not the baseline none) with the fewest collisions per run."""
    ranked = sorted(
        (s["collision_rate"], m)
        for m, s in summary.items()
        if m != "none" and math.isfinite(s["collision_rate"])
    )
    return [m for _, m in ranked[:2]]


def format_ablation(summary: dict, pairs: dict) -> str:
    """Each fix of rvg-plus alone on the paper's RVG, against the RVG on the same draws."""
    lines = [
        "| method | collisions | rate | Wilson 95 % | only RVG | only this one |",
        "|---|---|---|---|---|---|",
    ]
    for m in ("rvg", *ABLATION, "rvg-plus"):
        if m not in summary:
            continue
        s, p = summary[m], pairs.get(m)
        lo, hi = s["collision_rate_ci95"]
        paired = f"{p['only_rvg']} | {p[f'only_{m}']}" if p else "- | -"
        lines.append(
            f"| {method_label(m)} | {s['collisions']}/{s['runs'] - s['failed']} | "
            f"{_pct(s['collision_rate'])} | {_pct(lo)} - {_pct(hi)} | {paired} |"
        )
    return "\n".join(lines) + "\n"


def visibility_breakdown(config: CampaignConfig, rows: list[dict], methods) -> tuple[str, dict]:
    """Collisions on the draws whose approach the camera sees (visible share >=
    OCCLUDED_BELOW) and on the occluded ones (campaign.visibility), per method; and the
    share per run."""
    from srs_drake.tools.campaign.sampling import sample_run
    from srs_drake.tools.campaign.visibility import OCCLUDED_BELOW, visible_share

    arm = campaign_arm(config.scenario.arm)
    share = {}
    for run in sorted({r["run"] for r in rows if not r["error"]}):
        scenario, _ = sample_run(config, run)
        share[run] = visible_share(arm, scenario)
    occluded = {run for run, v in share.items() if v < OCCLUDED_BELOW}
    lines = [
        f"| method | visible draws | occluded draws (< {100 * OCCLUDED_BELOW:.0f} % seen) |",
        "|---|---|---|",
    ]
    for m in methods:
        ok = [r for r in rows if r["method"] == m and not r["error"]]
        cells = []
        for hidden in (False, True):
            sel = [r for r in ok if (r["run"] in occluded) == hidden]
            k = sum(bool(r["collided"]) for r in sel)
            cells.append(f"{k}/{len(sel)}" + (f" ({100 * k / len(sel):.0f} %)" if sel else ""))
        lines.append(f"| {method_label(m)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n", share


def _common_runs(rows: list[dict], methods) -> set:
    """The runs that every method has a row for."""
    runs = None
    for m in methods:
        mine = {r["run"] for r in rows if r["method"] == m}
        runs = mine if runs is None else runs & mine
    return runs or set()


def write_report(config: CampaignConfig, out_dir) -> tuple[str, dict]:
    """report.md, summary.json and the plots from out_dir/results.csv; returns the
    summary's table and the summary."""
    out_dir = Path(out_dir)
    # Rows are appended in the order the workers finish them; sort them so the report
    # depends on the results only.
    order = {m: i for i, m in enumerate(config.methods)}
    rows = sorted(
        read_rows(out_dir / "results.csv"),
        key=lambda r: (r["run"], order.get(r["method"], len(order)), r["method"]),
    )
    methods = [m for m in config.methods if any(r["method"] == m for r in rows)]
    summary = summarize(rows, methods)
    pairs = {m: paired_counts(rows, "rvg", m) for m in methods if m != "rvg" and "rvg" in methods}
    plus_pairs = {
        m: paired_counts(rows, "rvg-plus", m)
        for m in methods
        if m != "rvg-plus" and m not in ABLATION and "rvg-plus" in methods
    }
    errors = [r for r in rows if r["error"]]
    table = format_summary(summary)
    text = [
        f"# Campaign: {config.description or 'srs-drake sweep'}\n",
        f"{config.runs} runs per method, seed {config.seed}; every method on the same draws.\n",
        table,
        *_comparisons(rows, methods, summary, pairs, plus_pairs),
    ]
    sections, share = _breakdowns(config, rows, methods, summary, pairs)
    text += sections
    oracle_text, oracle_summary = _oracle_part(config, out_dir, rows, methods)
    text += oracle_text
    if errors:
        text.append(f"\n{len(errors)} run(s) failed:\n")
        text += [f"* run {r['run']} {r['method']}: {r['error']}" for r in errors[:20]]
    paths = plot_campaign(rows, summary, out_dir)
    text.append("\n" + " ".join(f"![{p.stem}]({p.name})" for p in paths) + "\n")
    (out_dir / "report.md").write_text("\n".join(text))
    write_json(
        out_dir / "summary.json",
        {
            "methods": summary,
            "paired_vs_rvg": pairs,
            "paired_vs_rvg_plus": plus_pairs,
            "visible_share": {str(k): v for k, v in share.items()},
            **({"oracle": oracle_summary} if oracle_summary is not None else {}),
        },
        config,
    )
    return table, summary


def _comparisons(rows, methods, summary, pairs, plus_pairs) -> list[str]:
    """The report's comparisons of methods: on the draws every method has run (while some
    are still being computed), paired against RVG and RVG-plus, and the best two paired."""
    text = []
    common = _common_runs(rows, methods)
    if any(len({r["run"] for r in rows if r["method"] == m}) > len(common) for m in methods):
        # Rows still being computed for some methods: the fair comparison is on the draws
        # every method has run.
        same = [r for r in rows if r["run"] in common]
        text.append(f"\nOn the {len(common)} draws every method has run so far\n")
        text.append(format_summary(summarize(same, methods)))
    for ref, paired in (("rvg", pairs), ("rvg-plus", plus_pairs)):
        if paired:
            text.append("\nPaired (same draws): runs where only one of the two collided\n")
            text.append(format_paired(paired, ref))
    top = best_two(summary)
    if len(top) == 2:
        best_pair = {top[1]: paired_counts(rows, top[0], top[1])}
        text.append(
            f"\nThe two methods with the fewest collisions, paired: {method_label(top[0])}"
            f" against {method_label(top[1])}\n"
        )
        text.append(format_paired(best_pair, top[0]))
    return text


def _breakdowns(config, rows, methods, summary, pairs) -> tuple[list[str], dict]:
    """The report's sections on what the collisions and avoidance cost: the budget and
    contacts, the ablation, depth and task cost, the target's part and speed, and what
    the camera saw; with each draw's visible share."""
    text = [
        "\nThe physical budget, and what the arm touched\n",
        format_budget_and_contacts(summary),
    ]
    if any(m in methods for m in ABLATION):
        text.append("\nAblation: each fix of RVG-plus alone on the paper's RVG, same draws\n")
        text.append(format_ablation(summary, pairs))
    text.append("\nCollision depth, and what avoiding costs the task\n")
    text.append(format_depth_and_cost(summary))
    text.append("\nCollisions by the target's part of the arm and by the obstacle's speed\n")
    text.append(breakdown(config, rows, methods))
    seen, share = visibility_breakdown(config, rows, methods)
    text.append("\nCollisions by what the camera saw of the approach (0.45-0.15 m out)\n")
    text.append(seen)
    return text, share


def _oracle_part(config, out_dir: Path, rows, methods) -> tuple[list[str], dict | None]:
    """The oracle's section and summary where the folder holds oracle.csv; else none."""
    if not (out_dir / "oracle.csv").is_file():
        return [], None
    from srs_drake.tools.campaign.oracle import read_oracle
    from srs_drake.tools.campaign.oracle_report import oracle_section

    part, oracle_summary = oracle_section(
        config, rows, methods, read_oracle(out_dir), {m: method_label(m) for m in methods}
    )
    return ["\n## What was avoidable at all (srs-drake oracle, oracle.csv)\n", part], oracle_summary
