"""The documents (README.md and docs/) against the code and the committed reports.

Their Python examples run as written; the layer map of docs/architecture.md names every
module, and the README's short one the five layers; the README keeps the install and test
commands CI runs and stays short; every relative link resolves; the methods' table names
every registered method and docs/cli.md every command.

Numbers come from the committed reports, not from a hand: a table between
`<!-- table: NAME ... -->` and `<!-- end -->` is generated (TABLES) from the held-out
campaigns' summary.json, or from the code (the scenario keys), and
`python3 tests/test_readme.py` rewrites every such table in place; the README's table of
the paper's experiments is what `srs-drake run` prints, which a slow test re-runs.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAX_README_LINES = 300
LAYERS = {"core", "plant", "systems", "assembly", "tools"}
HELDOUT = {
    "heldout-slow": "heldout-slow, 0.2-0.5 m/s",
    "heldout-fast": "heldout-fast, 0.5-1.6 m/s",
    "heldout-iiwa": "heldout-iiwa, 0.2-0.5 m/s, iiwa 14 meshes",
}
# The benchmark's methods, best first, as the tables name them.
LABELS = {
    "qp-vel": "NEO (`qp-vel`, tuned)",
    "rvg-plus": "rvg-plus (tuned)",
    "rvg": "rvg (the paper's)",
    "none": "none",
}
# The pre-registered final judgements' campaigns per freeze (those with a committed report)
# and the methods they run: the table `final` is freeze 1's, `final-N` freeze N's.
FINALS = {
    1: ("final-slow", "final-fast", "final-iiwa"),
    2: ("final-2-slow", "final-2-fast", "final-2-iiwa"),
    3: ("final-3-slow", "final-3-fast", "final-3-iiwa"),
    4: ("final-4-slow", "final-4-fast", "final-4-iiwa"),
}


def final_labels(freeze: int) -> dict:
    return {
        "path-barrier": f"path-barrier (srs-drake's, freeze {freeze})",
        "qp-vel": "NEO (`qp-vel`, tuned)",
        "rvg-plus": "rvg-plus (tuned)",
        "none": "none",
    }


MARKER = re.compile(r"(<!-- table: ([\w-]+)[^\n]*-->\n)(.*?)(<!-- end -->)", re.S)


def documents() -> list[Path]:
    return [README, *sorted(DOCS.glob("**/*.md"))]


def section(text: str, heading: str) -> str:
    """The text under a heading, up to the next heading of the same or a higher level."""
    level = len(heading) - len(heading.lstrip("#"))
    body = text.split(heading + "\n", 1)[1]
    end = re.search(rf"^#{{1,{level}}} ", body, flags=re.M)
    return body[: end.start()] if end else body


# ------------------------------------------------- tables generated from the reports
def _summary(name: str) -> dict:
    return json.loads((ROOT / "diagrams" / name / "summary.json").read_text())


def _runnable(m: dict) -> int:
    return m["runs"] - m["failed"]


def _rate(m: dict) -> str:
    lo, hi = m["collision_rate_ci95"]
    return f"{100 * m['collision_rate']:.1f} % ({100 * lo:.1f}-{100 * hi:.1f} %)"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _collisions_table(names, labels: dict, tips: str) -> str:
    """Collisions per method (rows) on the campaigns `names` (columns), and the task's
    cost: the median tip deviations, `tips` the last column's heading."""
    runs = {name: _summary(name)["methods"] for name in names}
    rows = []
    for method, label in labels.items():
        cells = [label]
        for name in names:
            m = runs[name][method]
            cells.append(f"{m['collisions']} / {_runnable(m)}: {_rate(m)}")
        tip = (f"{1e3 * runs[name][method]['tip_deviation_median_m']:.0f}" for name in names)
        rows.append([*cells, " / ".join(tip)])
    return _table(["method", *names, tips], rows)


def headline_table() -> str:
    """Collisions per method on the three held-out campaigns, and the task's cost."""
    return _collisions_table(HELDOUT, LABELS, "tip deviation median (mm), slow / fast / iiwa")


def final_table(freeze: int = 1) -> str:
    """Collisions per method on freeze `freeze`'s final campaigns that have a report, and
    the task's cost."""
    names = [n for n in FINALS[freeze] if (ROOT / "diagrams" / n / "summary.json").is_file()]
    tips = f"tip deviation median (mm), {' / '.join(names)}"
    return _collisions_table(names, final_labels(freeze), tips)


def campaign_table(name: str) -> str:
    """One held-out campaign: collisions, what was hit, clearance and the task's cost."""
    methods = _summary(name)["methods"]
    rows = []
    for method, label in LABELS.items():
        m = methods[method]
        hit = " / ".join(str(m[f"collisions_{k}"]) for k in ("obstacle", "floor", "self"))
        tip = f"{1e3 * m['tip_deviation_median_m']:.0f} / {1e3 * m['tip_deviation_max_m']:.0f}"
        clearance = f"{100 * m['min_clearance_median_m']:+.1f}"
        rows.append([label, f"{m['collisions']} / {_runnable(m)}", _rate(m), hit, clearance, tip])
    header = [
        HELDOUT[name],
        "collisions",
        "rate (Wilson 95 %)",
        "with the obstacle / floor / itself",
        "clearance median (cm)",
        "tip deviation median / max (mm)",
    ]
    return _table(header, rows)


def paired_table() -> str:
    """NEO against rvg-plus on the same draws, per campaign."""
    rows = []
    for name in HELDOUT:
        p = _summary(name)["paired_vs_rvg_plus"]["qp-vel"]
        only = (str(p["only_qp-vel"]), str(p["only_rvg-plus"]))
        rows.append([name, str(p["runs"]), *only, f"{p['mcnemar_p']:.2g}"])
    header = ["campaign", "draws", "only NEO collided", "only rvg-plus collided", "exact McNemar p"]
    return _table(header, rows)


def oracle_table() -> str:
    """Per held-out campaign whose oracle is in: the draws avoidable within the budget,
    by speed band, and each method's collisions on the avoidable ones."""
    rows = []
    for name in HELDOUT:
        summary = _summary(name)
        o = summary.get("oracle")
        if o is None:
            rows.append([name, "not computed yet", *("" for _ in LABELS)])
            continue
        bands = [f"{b['avoidable']} / {b['draws']}" for b in o["bands"].values()]
        cells = [f"{bands[0]} (by speed band: {', '.join(bands[1:])})"]
        for method in LABELS:
            m = o["methods"].get(method)
            avoidable = m["avoidable_draws"] if m else 0
            cells.append(f"{m['collisions_on_avoidable']} / {avoidable}" if m else "-")
        rows.append([name, *cells])
    header = [
        "campaign",
        "draws avoidable",
        *(f"{label} on avoidable" for label in LABELS.values()),
    ]
    return _table(header, rows)


def budget_table() -> str:
    """The physical budget's peaks over every row of a method, per campaign."""
    rows = []
    for name in HELDOUT:
        methods = _summary(name)["methods"]
        for method, label in LABELS.items():
            m = methods[method]
            accel = (
                f"{m['max_commanded_acceleration_ratio']:.3f} / "
                f"{m['max_measured_acceleration_ratio']:.3f}"
            )
            counts = (m["ik_failure_runs"], m["joint_limit_violations"], m["non_finite_runs"])
            speed = f"{m['max_joint_speed_ratio']:.3f}"
            rows.append([name, label, speed, accel, *map(str, counts)])
    header = [
        "campaign",
        "method",
        "max joint speed / limit",
        "max joint accel / limit, commanded / measured",
        "IK-hold runs",
        "limit violations",
        "non-finite runs",
    ]
    return _table(header, rows)


def scenario_keys_table() -> str:
    """Every section of a scenario, its class and its keys (the Scenario dataclass)."""
    import dataclasses as dc
    import typing

    from srs_drake.assembly.scenario import Scenario

    rows = []
    for f in dc.fields(Scenario):
        if f.name in ("name", "source"):  # set by the loader
            continue
        listed = typing.get_origin(f.type) is list
        tp = typing.get_args(f.type)[0] if listed else f.type
        if dc.is_dataclass(tp):
            module = tp.__module__.removeprefix("srs_drake.").replace(".", "/")
            kind = f"{'a list of ' if listed else ''}`{tp.__name__}` ({module}.py)"
            keys = ", ".join(g.name for g in dc.fields(tp))
        else:
            kind, keys = tp.__name__, ""
        rows.append([f"`{f.name}`", kind, keys])
    return _table(["section or key", "type", "keys"], rows)


TABLES = {
    "headline": headline_table,
    "final": final_table,
    **{f"final-{k}": (lambda k=k: final_table(k)) for k in FINALS if k > 1},
    "scenario-keys": scenario_keys_table,
    **{name: (lambda name=name: campaign_table(name)) for name in HELDOUT},
    "paired": paired_table,
    "budget": budget_table,
    "oracle": oracle_table,
}


def generated(text: str) -> dict[str, str]:
    """The tables of a document between markers: name -> the table as it stands."""
    return {m.group(2): m.group(3) for m in MARKER.finditer(text)}


def regenerate(text: str) -> str:
    """The document with every table of TABLES rewritten from the reports."""

    def fill(m: re.Match) -> str:
        name = m.group(2)
        body = TABLES[name]() if name in TABLES else m.group(3)
        return m.group(1) + body + m.group(4)

    return MARKER.sub(fill, text)


def test_every_generated_table_is_what_its_source_says():
    found = {}
    for doc in documents():
        for name, body in generated(doc.read_text()).items():
            found[name] = doc.name
            if name in TABLES:
                assert body == TABLES[name](), (
                    f"{doc.name}: the table '{name}' differs from the reports; "
                    "python3 tests/test_readme.py rewrites it"
                )
    assert found.get("headline") == "README.md", found
    on_benchmark = {k for k, v in found.items() if v == "benchmark.md"}
    assert {*HELDOUT, "paired", "budget", "oracle"} <= on_benchmark
    assert found.get("scenario-keys") == "cli.md", found


# ------------------------------------------------------------------ the README itself
def test_the_readme_is_short():
    lines = README.read_text().count("\n")
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines"


def test_the_readme_keeps_the_commands_ci_runs_verbatim():
    """.ci/run runs the README's install and test commands; each is a line of the
    README's quickstart block (its comment aside)."""
    ci = [
        line.strip()
        for line in (ROOT / ".ci" / "run").read_text().splitlines()
        if line.startswith(("python3 -m pip install -e", "python3 -m pytest"))
    ]
    assert len(ci) == 4, ci
    quickstart = section(README.read_text(), "## Quickstart")
    block = re.search(r"```bash\n(.*?)```", quickstart, flags=re.S).group(1)
    commands = [line.split("#")[0].strip() for line in block.splitlines()]
    assert [c for c in ci if c not in commands] == []


def test_the_readmes_layer_map_names_the_five_layers():
    layers = section(README.read_text(), "## The layers")
    rows = re.findall(r"^\| \d\. [^|]+\| `(\w+)/` \|", layers, flags=re.M)
    assert set(rows) == LAYERS and len(rows) == 5, rows
    assert "docs/architecture.md" in layers


def _cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip().strip("|").split("|")]


def _same_cell(a: str, b: str) -> bool:
    """Equal as printed, or both round-off (below 1e-6: 6.2e-13 mm of tip deviation)."""
    if a == b:
        return True
    try:
        return abs(float(a)) < 1e-6 and abs(float(b)) < 1e-6
    except ValueError:
        return False


@pytest.mark.slow
def test_the_readmes_table_of_the_paper_is_what_run_prints():
    """The four experiments with their baselines, as `srs-drake run` computes them; the
    README's table is its summary table without the real-time factor."""
    from srs_drake.assembly.scenario import load_scenarios, resolve_scenarios_path
    from srs_drake.assembly.simulate import run_scenario
    from srs_drake.tools.report import summary_table

    readme = generated(README.read_text())["paper"].strip().splitlines()
    names = [_cells(row)[0] for row in readme[2:]]
    scenarios = load_scenarios(resolve_scenarios_path(None))
    table = summary_table([run_scenario(scenarios[n], progress=False) for n in names])
    printed = [_cells(row)[:-1] for row in table.strip().splitlines()]
    documented = [_cells(row) for row in readme]
    assert printed[0] == documented[0]
    for got, doc in zip(printed[2:], documented[2:], strict=True):
        assert all(map(_same_cell, got, doc)), (got, doc)


# ----------------------------------------------------------------------- the documents
def test_the_documents_python_blocks_run():
    blocks = []
    for doc in documents():
        blocks += [(doc.name, b) for b in re.findall(r"```python\n(.*?)```", doc.read_text(), re.S)]
    assert any(name == "README.md" for name, _ in blocks)
    for name, block in blocks:
        exec(compile(block, name, "exec"), {})


def _anchor(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_relative_link_resolves():
    problems = []
    for doc in documents():
        for target in re.findall(r"\]\(([^)\s]+)\)", doc.read_text()):
            if re.match(r"[a-z]+:", target):
                continue
            path, _, anchor = target.partition("#")
            file = (doc.parent / path).resolve() if path else doc
            if not file.exists() or ROOT not in file.parents:
                problems.append(f"{doc.name}: {target}")
            elif anchor and file.suffix == ".md":
                headings = re.findall(r"^#+ (.*)$", file.read_text(), flags=re.M)
                if anchor not in {_anchor(h) for h in headings}:
                    problems.append(f"{doc.name}: {target} (no such heading)")
    assert not problems, problems


def test_every_module_appears_in_the_architectures_layer_map():
    """Each module of srs_drake/ is named in its layer's row of docs/architecture.md's
    layer map (a top-level re-export module by its public path)."""
    text = section((DOCS / "architecture.md").read_text(), "## The layer map")
    rows = dict(re.findall(r"^\| \d\. [^|]+\| `(\w+)/` \| (.*) \|$", text, flags=re.M))
    assert set(rows) == LAYERS, rows.keys()
    missing = []
    for f in sorted((ROOT / "srs_drake").rglob("*.py")):
        rel = f.relative_to(ROOT / "srs_drake")
        if f.name == "__init__.py":
            continue
        if len(rel.parts) == 1:
            named = f"`srs_drake.{f.stem}`" in text
        else:
            named = re.search(rf"\b{f.stem}\b", rows.get(rel.parts[0], "")) is not None
        if not named:
            missing.append(str(rel))
    assert not missing, f"modules not in docs/architecture.md's layer map: {missing}"


def test_the_methods_table_names_every_registered_method():
    from srs_drake.assembly.methods import method_names

    text = (DOCS / "methods.md").read_text()
    table = section(text, "# The methods")
    named = set(re.findall(r"^\| (`[^|]+)\|", table, flags=re.M))
    names = {n for cell in named for n in re.findall(r"`([^`]+)`", cell)}
    assert set(method_names()) <= names, set(method_names()) - names


def test_the_command_line_document_has_every_command():
    from srs_drake.tools.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    headings = re.findall(r"^## `srs-drake ([\w-]+)", (DOCS / "cli.md").read_text(), flags=re.M)
    assert set(sub.choices) <= set(headings), set(sub.choices) - set(headings)


if __name__ == "__main__":  # rewrite the generated tables from the reports
    for doc in documents():
        text = doc.read_text()
        new = regenerate(text)
        if new != text:
            doc.write_text(new)
            print(f"rewrote {doc.relative_to(ROOT)}", file=sys.stderr)
