"""The layout is the architecture: the math loads without pydrake, and no module reaches
into another's private names. (Upward imports between the layer folders are refused by
`lint-imports` in CI, from the contracts in pyproject.toml; this test runs it too.)"""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "srs_drake"


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _private_imports(module: str, path: Path) -> list[str]:
    """`from srs_drake.x import _name` or `from .x import _name` anywhere in the file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.ImportFrom):
            continue
        source = "." * node.level + (node.module or "")
        if not (node.level or source.startswith("srs_drake")):
            continue
        for alias in node.names:
            if alias.name.startswith("_") and not alias.name.startswith("__"):
                found.append(f"{module}:{node.lineno} imports {alias.name} from {source}")
    return found


def test_no_module_imports_another_modules_private_names():
    problems = [p for module, path in _modules() for p in _private_imports(module, path)]
    assert not problems, "\n".join(problems)


def test_the_private_name_check_catches_one(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from srs_drake.core.votg import _braking_speed\n")
    assert _private_imports("srs_drake.tools.bad", bad)


def test_the_math_layer_loads_without_pydrake():
    core = [m for m, _ in _modules() if m.startswith("srs_drake.core.")]
    assert len(core) >= 10
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in core)
        + "loaded = [m for m in sys.modules if m.split('.')[0] == 'pydrake']\n"
        + "assert not loaded, loaded[:5]\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


@pytest.mark.skipif(shutil.which("lint-imports") is None, reason="import-linter not installed")
def test_no_upward_import_between_layers():
    out = subprocess.run(
        ["lint-imports"], capture_output=True, text=True, cwd=PACKAGE.parent, timeout=300
    )
    assert out.returncode == 0, out.stdout[-3000:]


def test_the_layering_check_catches_an_upward_import(tmp_path):
    """A copy of the package whose math layer imports a system: lint-imports fails on it."""
    import os

    copy = tmp_path / "srs_drake"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(PACKAGE.parent / "pyproject.toml", tmp_path / "pyproject.toml")
    geometry = copy / "core" / "geometry.py"
    geometry.write_text(
        geometry.read_text() + "\nfrom srs_drake.systems import scripted_obstacle  # noqa\n"
    )
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    out = subprocess.run(
        ["lint-imports"], capture_output=True, text=True, cwd=tmp_path, timeout=300, env=env
    )
    assert out.returncode != 0 and "srs_drake.core.geometry" in out.stdout, out.stdout[-3000:]
