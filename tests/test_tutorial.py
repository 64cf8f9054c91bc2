"""docs/tutorial.ipynb: executed end to end (slow), so that the tutorial cannot drift from
the code it teaches; and committed without outputs, so that its diffs are the source only
and a run's numbers never pass for documentation."""

import re
import sys
from pathlib import Path

import nbformat
import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "tutorial.ipynb"


def test_the_committed_notebook_has_no_outputs():
    """Outputs and execution counts are stripped: a run in an editor must not be
    committed with it (clear them before committing)."""
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [cell for cell in nb.cells if cell.cell_type == "code"]
    assert code
    for cell in code:
        assert cell.outputs == [], f"cell {cell.id} has outputs"
        assert cell.execution_count is None, f"cell {cell.id} has an execution count"


def own_python_kernel(folder: Path, monkeypatch) -> None:
    """A "python3" kernel spec that runs this interpreter, found first (JUPYTER_PATH):
    the spec ipykernel installs in a venv runs plain `python` from PATH, which need not
    be the interpreter that has srs_drake installed."""
    from ipykernel.kernelspec import install
    from jupyter_client.kernelspec import KernelSpecManager

    install(prefix=str(folder), kernel_name="python3")
    monkeypatch.setenv("JUPYTER_PATH", str(folder / "share" / "jupyter"))
    assert KernelSpecManager().get_kernel_spec("python3").argv[0] == sys.executable


def cell_text(nb, cell_id: str) -> str:
    """Everything a code cell printed (its stream outputs), in order."""
    (cell,) = [c for c in nb.cells if c.get("id") == cell_id]
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def has_output(nb, cell_id: str, mime: str) -> bool:
    (cell,) = [c for c in nb.cells if c.get("id") == cell_id]
    return any(mime in o.get("data", {}) for o in cell.outputs)


@pytest.mark.slow
def test_the_tutorial_runs(tmp_path, monkeypatch):
    """Every cell runs without error (its own asserts included) in a scratch folder, the
    diagram is drawn (SVG) and the clearance plotted (PNG), and the printed metrics say
    what the elbow experiment shows: the RVG keeps clear, the baseline goes into the
    obstacle, and the RVG alone moves the elbow away from a point beside it."""
    from nbclient import NotebookClient

    own_python_kernel(tmp_path / "kernel", monkeypatch)
    work = tmp_path / "work"
    work.mkdir()
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(work)}}
    ).execute()

    assert has_output(nb, "diagram", "image/svg+xml")
    assert has_output(nb, "plot", "image/png")
    printed = cell_text(nb, "metrics")
    clearance = {
        method: float(value)
        for method, value in re.findall(r"^(\w+): min clearance ([+-][\d.]+) cm", printed, re.M)
    }
    assert set(clearance) == {"rvg", "none"}, printed
    assert clearance["rvg"] > 0 > clearance["none"], printed
    assert re.search(r"^none: .* touched obstacle", printed, re.M), printed
    found = cell_text(nb, "system-found")
    moved = re.search(r"elbow to obstacle ([\d.]+) cm -> ([\d.]+) cm", found)
    assert moved and float(moved[2]) > float(moved[1]), found
    assert list(work.iterdir()) == []  # the notebook leaves no files behind
