"""Every scenario key the documents name is one the loader accepts, where it says; a
setting has one home, and its old homes are refused naming the new one.

A document is README.md or any other Markdown file at the top of the repository or under
docs/. It names a scenario key in either of two ways:

* a backticked dotted name whose first part is a scenario section or key: `camera.noise`,
  or a group of keys of one section, `stop_only.{d_thr, scale_at_contact}` (the group
  may wrap lines);
* a `--set KEY=VALUE` anywhere, code blocks included (a campaign's `--set scenario.KEY`
  is the scenario's KEY).

Not keys: a file name (`arm.urdf`, `campaign.json`) and a Python name written with its
public module (`votg.vector_norm`: an attribute of srs_drake.votg that is no field of
the section). Each key is loaded through the same `--set` path the CLI uses, with the
value it has in paper.yaml's elbow scenario.
"""

import dataclasses as dc
import importlib
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from srs_drake.assembly.scenario import (
    MOVED_KEYS,
    Overrides,
    Scenario,
    ScenarioError,
    load_scenario,
)

ROOT = Path(__file__).resolve().parents[1]
NAME = r"[a-z_][a-z0-9_]*"
DOTTED = re.compile(rf"{NAME}(?:\.(?:{NAME}|\{{[a-z0-9_,\s]+\}}))+")
SET = re.compile(rf"--set[ =]+[\"']?({NAME}(?:\.{NAME})*)=")
FILE_SUFFIXES = {
    *("py", "yaml", "yml", "json", "csv", "npz", "html", "md", "toml", "txt", "png"),
    *("sdf", "urdf", "xacro", "xml", "obj", "stl", "dae"),
}
TOP_LEVEL = {f.name for f in dc.fields(Scenario)} - {"name", "source"}


def documents() -> list[Path]:
    """The Markdown documents of the repository: those at its top and under docs/."""
    return sorted([*ROOT.glob("*.md"), *ROOT.glob("docs/**/*.md")])


def _expand(name: str) -> list[str]:
    """`a.{b, c}` -> [a.b, a.c] (one group, the last part); a plain name as it is."""
    head, brace, group = name.partition("{")
    if not brace:
        return [name]
    return [head + part.strip() for part in group.rstrip("}").split(",") if part.strip()]


def _section_class(section: str):
    """The dataclass of a scenario section, or None (a plain key such as `duration`)."""
    tp = {f.name: f.type for f in dc.fields(Scenario)}[section]
    return tp if dc.is_dataclass(tp) else None


def _is_code_name(key: str) -> bool:
    """Whether `section.attr` names Python (srs_drake.section or srs_drake.core.section
    has attr) rather than a field of the section."""
    section, attr = key.split(".")[:2]
    cls = _section_class(section)
    if cls is not None and attr in {f.name for f in dc.fields(cls)}:
        return False
    for module in (f"srs_drake.{section}", f"srs_drake.core.{section}"):
        try:
            if hasattr(importlib.import_module(module), attr):
                return True
        except ImportError:
            continue
    return False


def documented_keys(text: str) -> set[str]:
    """The scenario keys a document's text names (the module docstring's rules)."""
    keys = set()
    for span in re.findall(
        r"`([^`\n]+(?:\n[^`\n]+)*)`", re.sub(r"```.*?```", "", text, flags=re.S)
    ):
        span = span.strip()
        if DOTTED.fullmatch(span):
            keys.update(_expand(re.sub(r"\s+", " ", span)))
    keys.update(k.removeprefix("scenario.") for k in SET.findall(text))
    return {
        k
        for k in keys
        if k.split(".")[0] in TOP_LEVEL
        and k.split(".")[-1] not in FILE_SUFFIXES
        and not ("." in k and _is_code_name(k))
    }


MISSING = object()


def _value(obj, key: str):
    """The value at a dotted key of a scenario (MISSING if there is none)."""
    for part in key.split("."):
        if isinstance(obj, dict):
            obj = obj.get(part, MISSING)
        else:
            obj = getattr(obj, part, MISSING)
        if obj is MISSING:
            break
    return obj


def yaml_flow(v) -> str:
    """A value as one line of YAML (flow style), as `--set key=value` takes it."""
    if dc.is_dataclass(v):
        return yaml_flow(dc.asdict(v))
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            ".nan" if math.isnan(v) else (repr(v) if math.isfinite(v) else f"{'-' * (v < 0)}.inf")
        )
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "{" + ", ".join(f"{yaml_flow(str(k))}: {yaml_flow(x)}" for k, x in v.items()) + "}"
    return "[" + ", ".join(yaml_flow(x) for x in v) + "]"


def test_the_key_finder_reads_the_documents_way_of_naming_keys():
    text = (
        "`camera.noise`, `stop_only.{d_thr,\nscale_at_contact}`, `arm.urdf`, `campaign.json`,"
        " `votg.vector_norm`, `rvg_plus.memory_time`, `core.checks`, `--set duration=1`\n"
        "```bash\nsrs-drake sweep --set scenario.qp.period=0.02 --set runs=3\n```\n"
    )
    assert documented_keys(text) == {
        "camera.noise",
        "stop_only.d_thr",
        "stop_only.scale_at_contact",
        "rvg_plus.memory_time",
        "duration",
        "qp.period",
    }


def test_every_key_the_documents_name_is_accepted_where_it_says():
    docs = documents()
    assert ROOT / "README.md" in docs
    named = {}
    for doc in docs:
        for key in documented_keys(doc.read_text()):
            named.setdefault(key, doc.name)
    assert len(named) > 50, sorted(named)  # the finder still finds the documents' keys
    base = load_scenario("elbow")
    refused = []
    for key, doc in sorted(named.items()):
        value = _value(base, key)  # none: the loader's message says why
        text = "0" if value is MISSING else yaml_flow(value)
        try:
            s = load_scenario("elbow", overrides=Overrides([f"{key}={text}"]))
        except ScenarioError as e:
            refused.append(f"{doc}: {key}: {e}")
            continue
        assert _value(s, key) == value, key  # it landed where its name says
    assert not refused, "\n".join(refused)


def test_a_moved_key_is_refused_naming_its_one_home(tmp_path):
    """On the command line and in a file, each old key is one line naming the new one,
    which holds the setting."""
    base = load_scenario("elbow")
    for old, home in MOVED_KEYS.items():
        assert _value(base, home) is not MISSING, home
        section, key = old.split(".")
        path = tmp_path / "s.yaml"
        path.write_text(f"one:\n  {section}:\n    {key}: 0.5\n")
        for where in (Overrides([f"{old}=0.5"]), path):
            with pytest.raises(ScenarioError) as e:
                if isinstance(where, Path):
                    load_scenario("one", where)
                else:
                    load_scenario("elbow", overrides=where)
            message = str(e.value)
            assert f"'{old}' is now '{home}'" in message and "\n" not in message


def test_extractor_near_margin_on_the_command_line_is_one_line_naming_front_end(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "srs_drake.tools.cli", "run", "tip", "--no-baseline"]
        + ["--set", "extractor.near_margin=0.02"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    assert "'extractor.near_margin'" in lines[0] and "'front_end.near_margin'" in lines[0]
    assert not (tmp_path / "results").exists()


def test_the_near_filter_settings_move_the_shared_front_end_and_only_it():
    """front_end.{near_margin, link_distance} reach the extractor of a method on the
    shared front end; the paper's rvg has no near filter; a near margin beyond the
    extractor's self margin is refused naming it."""
    from srs_drake.assembly.diagram import build_diagram

    s = load_scenario(
        "elbow",
        overrides=Overrides(["front_end.near_margin=0.02", "front_end.link_distance=0.01"]),
    )
    for method, near in (("qp", (0.02, 0.01)), ("rvg+near-filter", (0.02, 0.01)), ("rvg", None)):
        built = build_diagram(s, method=method)
        assert built.systems["obstacle_extractor"].near_filter == near, method
    with pytest.raises(ScenarioError, match="'front_end.near_margin' must be at most"):
        load_scenario("elbow", overrides=Overrides(["front_end.near_margin=0.04"]))


def test_a_campaign_recorded_before_the_move_is_still_its_campaign():
    """The shipped held-out folders' campaign.json still lists extractor.near_margin and
    link_distance (never read by a row); they are the same campaign as today's file."""
    import json

    from srs_drake.tools.campaign.config import load_campaign, resolve_campaign_path
    from srs_drake.tools.campaign.runner import fingerprint, recorded_fingerprint
    from srs_drake.tools.outputs import dumps

    path = ROOT / "diagrams" / "heldout-fast" / "campaign.json"
    if not path.is_file():
        pytest.skip("no recorded held-out campaign")
    mine = json.loads(dumps(fingerprint(load_campaign(resolve_campaign_path("heldout-fast")))))
    assert recorded_fingerprint(path)["scenario"] == mine["scenario"]


def test_a_key_added_later_keeps_recorded_folders_only_at_its_neutral_value(tmp_path):
    """A folder recorded before qp.known_world, rvg_plus.known_world and world_margin,
    barrier.free_return and the escape plan's keys existed is still its campaign where they
    hold the value that changes no row, and is refused where one of them would change the
    rows."""
    import json

    from srs_drake.assembly.scenario import Overrides
    from srs_drake.tools.campaign.config import CampaignError, load_campaign
    from srs_drake.tools.campaign.config import resolve_campaign_path as campaign_path
    from srs_drake.tools.campaign.runner import check_out_dir, fingerprint
    from srs_drake.tools.outputs import dumps

    def config(*sets):
        return load_campaign(
            campaign_path("final-fast"), overrides=Overrides([f"scenario.{x}" for x in sets])
        )

    recorded = json.loads(dumps(fingerprint(config("barrier.free_return=false"))))
    # as a folder recorded before the keys existed holds it
    recorded["scenario"]["qp"].pop("known_world", None)
    recorded["scenario"]["rvg_plus"].pop("known_world", None)
    recorded["scenario"]["rvg_plus"].pop("world_margin", None)
    for key in [k for k in recorded["scenario"]["barrier"] if k.startswith("escape_")]:
        recorded["scenario"]["barrier"].pop(key)
    for key in ("free_return", "plan", "offset_cost"):
        recorded["scenario"]["barrier"].pop(key, None)
    (tmp_path / "campaign.json").write_text(json.dumps(recorded))
    check_out_dir(config("barrier.free_return=false", "barrier.escape_gain=50"), tmp_path)
    # world_margin is read only with the known world or a declared box
    check_out_dir(config("barrier.free_return=false", "rvg_plus.world_margin=0.05"), tmp_path)
    for change in ("qp.known_world=true", "rvg_plus.known_world=true", "barrier.plan=escape"):
        with pytest.raises(CampaignError, match="another configuration"):
            check_out_dir(config("barrier.free_return=false", change), tmp_path)
    with pytest.raises(CampaignError, match="another configuration"):
        check_out_dir(config(), tmp_path)  # free_return's default changes the rows


def test_every_field_type_of_the_schema_is_a_type_not_a_string():
    """Postponed annotations (`from __future__ import annotations` in a section's module)
    hand the YAML loader strings: every key of that section then fails with a bare value
    as its message (the front_end section did)."""
    seen, todo, strings = set(), [Scenario], []
    while todo:
        cls = todo.pop()
        if cls in seen:
            continue
        seen.add(cls)
        for f in dc.fields(cls):
            if isinstance(f.type, str):
                strings.append(f"{cls.__name__}.{f.name}")
            elif dc.is_dataclass(f.type):
                todo.append(f.type)
            else:
                todo.extend(a for a in getattr(f.type, "__args__", ()) if dc.is_dataclass(a))
    assert not strings, strings
