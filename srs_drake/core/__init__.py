"""The math layer: numpy and numba, no pydrake.

Its compiled kernels (numba, `cache=True`) keep their machine code in a folder named by a
hash of this layer's sources, cache_dir() / "numba" / HASH. numba's own check looks only at
the file that defines a kernel, so a kernel that calls one of another file (the fused
command tick calls the IK stream's) would keep stale code after that file changed; with
the folder named by every source, any change compiles afresh. NUMBA_CACHE_DIR, if set,
is used as it is.
"""

import hashlib
import os
from pathlib import Path


def cache_dir() -> Path:
    """srs-drake's cache: SRS_DRAKE_CACHE, else $XDG_CACHE_HOME/srs_drake, else
    ~/.cache/srs_drake (converted meshes, prepared descriptions, compiled kernels)."""
    env = os.environ.get("SRS_DRAKE_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "srs_drake"


def _sources_digest() -> str:
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


if not os.environ.get("NUMBA_CACHE_DIR"):
    import numba

    numba.config.CACHE_DIR = str(cache_dir() / "numba" / _sources_digest())
