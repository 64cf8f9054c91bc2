"""Machine-readable outputs: strictly valid JSON with a provenance block.

Every JSON file the tools write goes through write_json: NaN and infinities are not JSON,
so a non-finite number becomes null with the reason in a sibling key `<key>_why`
("undefined" for NaN, "infinite" or "-infinite"); the metrics say what each means (e.g.
reaction_latency_s is undefined when no obstacle came within range, infinite when the RVG
never reacted). The provenance block records what produced the file: the srs-drake
version, the git commit when run from a checkout, the Drake, numpy and Python versions,
the platform, and a hash of the scenario (or campaign) as run.

A run's logged signals go to one layout, log.npz (write_log), whoever ran them.
"""

from __future__ import annotations

import dataclasses as dc
import hashlib
import json
import math
import platform
import subprocess
from importlib import metadata
from pathlib import Path

__all__ = ["dumps", "provenance", "scenario_hash", "strict", "write_json", "write_log"]

_WHY = {"nan": "undefined", "inf": "infinite", "-inf": "-infinite"}


def _why(x: float) -> str:
    return _WHY["nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")]


def strict(obj):
    """obj with every non-finite float replaced by null (and `<key>_why` beside it in a
    mapping); numpy scalars and arrays become plain numbers and lists."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            v = _plain(v)
            if isinstance(v, float) and not math.isfinite(v):
                out[k], out[f"{k}_why"] = None, _why(v)
            else:
                out[k] = strict(v)
        return out
    obj = _plain(obj)
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _plain(v):
    if hasattr(v, "tolist") and not isinstance(v, (str, bytes)):  # numpy scalars, arrays
        return v.tolist()
    if isinstance(v, complex):
        return [v.real, v.imag]
    return v


def dumps(obj, **kwargs) -> str:
    """Strict JSON text (allow_nan=False: a stray NaN is a bug, not an output)."""
    return json.dumps(strict(obj), allow_nan=False, **kwargs)


def scenario_hash(config) -> str:
    """sha256 of a scenario or campaign dataclass as run (its fields, canonical JSON),
    without the loader's name and source."""
    d = dc.asdict(config) if dc.is_dataclass(config) else dict(config)
    for key in ("name", "source"):
        d.pop(key, None)
    if isinstance(d.get("scenario"), dict):
        for key in ("name", "source"):
            d["scenario"].pop(key, None)
    text = json.dumps(strict(d), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _git_commit() -> str | None:
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return None
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def provenance(config=None) -> dict:
    """What produced an output: versions, commit, platform, and the config's hash."""
    from srs_drake import __version__

    return {
        "srs_drake": __version__,
        "git_commit": _git_commit(),
        "drake": _version("drake"),
        "numpy": _version("numpy"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "scenario_sha256": scenario_hash(config) if config is not None else None,
    }


def write_json(path, obj: dict, config=None) -> Path:
    """Writes obj (a mapping) as strict JSON with a `provenance` block."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = dict(obj, provenance=provenance(config))
    path.write_text(dumps(data, indent=2) + "\n")
    return path


def write_log(path, logs: dict, baseline_logs: dict | None = None) -> Path:
    """A run's logs as one .npz, the same layout for every command that writes one (run,
    robot-sim, control): each logged signal NAME (a mapping of NAME to (times, samples as
    columns)) as the arrays NAME_t and NAME, the baseline's as baseline_NAME_t and
    baseline_NAME."""
    import numpy as np

    arrays = {}
    for prefix, group in (("", logs), ("baseline_", baseline_logs or {})):
        for name, (t, data) in group.items():
            arrays[f"{prefix}{name}_t"] = t
            arrays[f"{prefix}{name}"] = data
    path = Path(path)
    np.savez_compressed(path, **arrays)
    return path
