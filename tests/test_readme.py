"""The README's Python examples run as written, and its map names every module."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_readme_python_blocks_run():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


def test_every_module_appears_in_the_readmes_map():
    """Each module of srs_drake/ is named in its layer's row of "Where each thing lives"
    (a top-level re-export module by its public path)."""
    root = ROOT
    readme = (root / "README.md").read_text()
    section = readme.split("### Where each thing lives", 1)[1].split("\n## ", 1)[0]
    rows = dict(re.findall(r"^\| \d\. [^|]+\| `(\w+)/` \| (.*) \|$", section, flags=re.M))
    assert set(rows) == {"core", "plant", "systems", "assembly", "tools"}, rows.keys()
    missing = []
    for f in sorted((root / "srs_drake").rglob("*.py")):
        rel = f.relative_to(root / "srs_drake")
        if f.name == "__init__.py":
            continue
        if len(rel.parts) == 1:
            named = f"`srs_drake.{f.stem}`" in section
        else:
            named = re.search(rf"\b{f.stem}\b", rows.get(rel.parts[0], "")) is not None
        if not named:
            missing.append(str(rel))
    assert not missing, f"modules not in the README's map: {missing}"
