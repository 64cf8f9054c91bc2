"""The repository stands alone: every document or path a file refers to is in it; the
licence and the citation file are there and well formed."""

import re
import subprocess
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".cff", ".sdf", ".xml", ".txt", ""}
# Files the tools write at run time (their names appear in docs and help texts).
GENERATED = {"summary.md", "report.md"}
TOP_LEVEL = ("models", "diagrams", "docs", "tests", "srs_drake", ".ci")
# Where models/ goes inside an installed wheel (pyproject.toml maps it there).
INSTALLED = "srs_drake/model_data"


def _tracked_text_files():
    out = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=False
    ).stdout.split()
    files = [ROOT / f for f in out] if out else [p for p in ROOT.rglob("*") if p.is_file()]
    for path in files:
        if path.is_file() and path.suffix in TEXT_SUFFIXES and ".git" not in path.parts:
            if path.stat().st_size < 2_000_000 and "campaign" not in path.parent.name:
                yield path


def _expand(token: str) -> list[str]:
    """a/{b,c}.d -> [a/b.d, a/c.d] (one brace group)."""
    m = re.search(r"\{([^{}]*)\}", token)
    if not m:
        return [token]
    return [token[: m.start()] + alt + token[m.end() :] for alt in m.group(1).split(",")]


def _problems(path: Path, text: str) -> list[str]:
    found = []
    rel = path.relative_to(ROOT)
    for m in re.finditer(r"(?<![\w/])\.\./[\w./-]*", text):
        target = (path.parent / m.group(0).rstrip(".")).resolve()
        if (ROOT not in target.parents and target != ROOT) or not target.exists():
            found.append(f"{rel}: {m.group(0)} is not a path in the repository")
    for m in re.finditer(r"(?<![\w.-])([\w./-]*?([\w-]+\.md))\b", text):
        name = m.group(2)
        if name not in GENERATED and not list(ROOT.glob(f"**/{name}")):
            found.append(f"{rel}: refers to {m.group(1)}, which is not in the repository")
    roots = "|".join(re.escape(t) for t in TOP_LEVEL)
    pattern = r"(?<![\w./-])((?:" + roots + r")/[\w./{},*-]+)"
    for m in re.finditer(pattern, text):
        token = m.group(1).rstrip(".,)")
        if "*" in token or "NAME" in token or token.startswith(INSTALLED):
            continue
        for candidate in _expand(token):
            if not (ROOT / candidate).exists():
                found.append(f"{rel}: refers to {candidate}, which is not in the repository")
    return found


def test_every_reference_resolves_inside_the_repository():
    problems = []
    for path in _tracked_text_files():
        problems += _problems(path, path.read_text(errors="replace"))
    assert not problems, "\n".join(problems)


def test_the_reference_check_catches_an_outside_document(tmp_path):
    fake = ROOT / "tests" / "fake.py"
    # Planted references, assembled here so that this file itself names nothing outside.
    outside, document = "/".join(["..", "elsewhere", "notes"]), "planted" + ".md"
    missing = "/".join(["models", "no_such_arm.sdf"])
    text = f'"""See {outside}/{document} section 4 and {missing}."""'
    problems = _problems(fake, text)
    assert len(problems) == 3, problems


def test_licence_and_citation():
    licence = (ROOT / "LICENSE").read_text()
    assert "BSD 3-Clause" in licence and "the srs-drake authors" in licence
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"].startswith("1.2") and cff["type"] == "software"
    (paper,) = cff["references"]
    assert paper["title"].startswith("Repulsive Reaction Vector Generator for Whole-Arm")
    assert [a["family-names"] for a in paper["authors"]] == ["Luo", "Ko", "Chung", "Chatila"]
