"""The oracle's part of a campaign report: the avoidable share of the draws by speed band,
every method's collisions split into avoidable and not-shown-avoidable draws, and a
cause class for each collision on an avoidable draw.

Cause classes are read from the method's row and the draw's oracle row, the first that
applies in this order:

- "floor or self": the arm touched the floor or itself, not the obstacle;
- "IK hold": the IK held its last command at least once (the QP methods: an infeasible
  solve);
- "lost obstacle": the RVG never reacted (reaction latency infinite);
- "seen late": the method's first reaction came after the latest start the oracle still
  certified (first reaction = the draw's entry into the reaction range, from the
  oracle's no-reaction run with the campaign's base reaction range, plus the row's
  latency; later than oracle start + slack);
- "budget bound": the commanded joint acceleration or speed reached the limit
  (ratio >= BOUND);
- "wrong direction": it reacted in time, within the budget, and still hit: the reaction's
  direction or size was not enough.

The QP methods have no reaction latency (no RVG); their classes are the others.
"""

from __future__ import annotations

import math

import numpy as np

from srs_drake.tools.campaign.config import CampaignConfig

CAUSES = (
    "floor or self",
    "IK hold",
    "lost obstacle",
    "seen late",
    "budget bound",
    "wrong direction",
)
BOUND = 0.99


def cause(row: dict, verdict: dict) -> str:
    """The cause class of a collision on an avoidable draw."""
    if "obstacle" not in str(row["collided_with"]).split(","):
        return "floor or self"
    failures = row["ik_failures"]
    if isinstance(failures, (int, float)) and math.isfinite(failures) and failures > 0:
        return "IK hold"
    latency = row["reaction_latency_s"]
    if latency == math.inf:
        return "lost obstacle"
    if math.isfinite(latency) and math.isfinite(verdict["reaction_range_entry_s"]):
        latest = verdict["oracle_start_s"] + verdict["slack_s"]
        if verdict["reaction_range_entry_s"] + latency > latest:
            return "seen late"
    if max(row["max_commanded_acceleration_ratio"], row["max_joint_speed_ratio"]) >= BOUND:
        return "budget bound"
    return "wrong direction"


def _frac(k: int, n: int) -> str:
    return f"{k}/{n}" + (f" ({100 * k / n:.0f} %)" if n else "")


def oracle_section(config: CampaignConfig, rows: list[dict], methods, oracle: dict, labels):
    """(Markdown, summary) of the oracle's verdicts against the method rows: the draws by
    speed band, every method's collisions on the avoidable draws and the others, and the
    cause of each collision on an avoidable draw."""
    verdicts = {r: v for r, v in oracle.items() if not v["error"]}
    failed = len(oracle) - len(verdicts)
    avoidable = {r for r, v in verdicts.items() if v["avoidable"] is True}
    summary = {"draws": len(verdicts), "failed": failed, "avoidable": len(avoidable)}
    band_lines, summary["bands"] = _band_table(verdicts, config)
    text = [
        "Draws the oracle certified avoidable, by the obstacle's speed (never seen: the "
        "extractor never reported the obstacle, so no camera-based method can react; "
        "slack: the extra reaction delay a certificate still tolerates)\n",
        "\n".join(band_lines),
    ]
    lines, summary["methods"] = _method_table(rows, methods, verdicts, avoidable, config, labels)
    text += [
        "\nEvery method's collisions on the avoidable draws and on the others\n",
        "\n".join(lines),
    ]
    lines = ["| method | " + " | ".join(CAUSES) + " |", "|---|" + "---|" * len(CAUSES)]
    for m in (m for m in methods if m != "none"):  # the baseline never reacts
        causes = summary["methods"][m]["causes"]
        lines.append(f"| {labels.get(m, m)} | " + " | ".join(str(causes[c]) for c in CAUSES) + " |")
    text += [
        "\nWhy each collision on an avoidable draw happened (cause classes: "
        "`tools/campaign/oracle_report.py` says how each is read)\n",
        "\n".join(lines),
    ]
    if failed:
        text.append(
            f"\n{failed} draw(s) have no verdict, their error in oracle.csv (a draw that "
            "cannot be sampled fails every method's row too)."
        )
    return "\n".join(text) + "\n", summary


def _band_table(verdicts: dict, config: CampaignConfig) -> tuple[list[str], dict]:
    """The table's lines of the verdicts, all and per speed band (avoidable, never seen,
    the median slack and the median time from first sight to the baseline's contact),
    and their summary per band."""
    lines = [
        "| speed band | draws | avoidable | never seen | median slack (s) | median first "
        "sight to baseline contact (s) |",
        "|---|---|---|---|---|---|",
    ]
    bands = {}
    for b, name in enumerate(["all", *config.speed_band_names()]):
        sel = [v for v in verdicts.values() if b == 0 or config.speed_band(v["speed_mps"]) == b - 1]
        k = sum(v["avoidable"] is True for v in sel)
        slack = [v["slack_s"] for v in sel if v["avoidable"] is True]
        finite = [x for x in slack if math.isfinite(x)]
        reach = [v["first_sight_to_contact_s"] for v in sel]
        reach = [x for x in reach if math.isfinite(x)]
        med = f"{np.median(finite):.3f}" if finite else "n/a"
        if len(finite) < len(slack):
            med += f" ({len(slack) - len(finite)} need no reaction)"
        unseen = sum(not math.isfinite(v["first_sight_s"]) for v in sel)
        lines.append(
            f"| {name} | {len(sel)} | {_frac(k, len(sel))} | {unseen} | {med} | "
            + (f"{np.median(reach):.3f}" if reach else "n/a")
            + " |"
        )
        bands[name] = {"draws": len(sel), "avoidable": k, "never_seen": unseen}
    return lines, bands


def _method_table(rows, methods, verdicts, avoidable, config, labels):
    """The table's lines of every method's collisions on the avoidable draws (all and per
    speed band) and on the others, and per method their summary with the causes."""
    names = config.speed_band_names()
    head = ["avoidable", "not shown avoidable"] + [f"avoidable, {n}" for n in names]
    lines = ["| method | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    summary = {}
    for m in methods:
        ok = [r for r in rows if r["method"] == m and not r["error"] and r["run"] in verdicts]
        on = [r for r in ok if r["run"] in avoidable]
        off = [r for r in ok if r["run"] not in avoidable]
        hit_on = [r for r in on if r["collided"]]
        cells = [
            _frac(len(hit_on), len(on)),
            _frac(sum(bool(r["collided"]) for r in off), len(off)),
        ]
        for b in range(3):
            sel = [r for r in on if config.speed_band(verdicts[r["run"]]["speed_mps"]) == b]
            cells.append(_frac(sum(bool(r["collided"]) for r in sel), len(sel)))
        lines.append(f"| {labels.get(m, m)} | " + " | ".join(cells) + " |")
        causes = {c: 0 for c in CAUSES}
        for r in hit_on:
            causes[cause(r, verdicts[r["run"]])] += 1
        summary[m] = {
            "avoidable_draws": len(on),
            "collisions_on_avoidable": len(hit_on),
            "not_shown_avoidable_draws": len(off),
            "collisions_on_not_shown_avoidable": sum(bool(r["collided"]) for r in off),
            "causes": causes,
            "collided_avoidable_runs": sorted(r["run"] for r in hit_on),
        }
    return lines, summary
