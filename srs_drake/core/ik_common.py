"""Shared pieces of the S-R-S kinematics: errors, result types, tolerances, input checks and
elementary rotations (plain floats and numpy; no pydrake)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import repeat
from typing import NamedTuple

import numpy as np

TWO_PI = 2.0 * math.pi

# The eight branch flags (GC2, GC4, GC6) in the order ik() and ik_batch() report them.
BRANCHES: tuple[tuple[int, int, int], ...] = tuple(
    (g2, g4, g6) for g4 in (1, -1) for g2 in (1, -1) for g6 in (1, -1)
)

# A target whose wrist is closer to the joint-1 axis than this fraction of |SW| has no
# defined arm angle: the IK refuses it (SingularReferenceError).
SINGULAR_REFERENCE_TOLERANCE = 1e-9
# |cos(theta4)| clip band: within it a target on the reach boundary is accepted.
REACH_TOLERANCE = 1e-12
# sin(theta2) or sin(theta6) below this is the shoulder or wrist singularity.
SINGULAR_JOINT_TOLERANCE = 1e-10
# 1 - |c4| below this merges the two elbow branches (stretched or folded elbow).
ELBOW_MERGE_TOLERANCE = 1e-12


class IkError(ValueError):
    """The analytic IK has no answer for this target."""


class UnreachableError(IkError):
    """The wrist point is farther from (or closer to) the shoulder than the arm reaches."""


class SingularReferenceError(IkError):
    """The wrist lies on the joint-1 axis, where the arm angle is undefined."""


class IkSolution(NamedTuple):
    """One IK solution: joint angles, its branch flags (GC2, GC4, GC6), a limit flag."""

    q: np.ndarray
    branch: tuple[int, int, int]
    within_limits: bool


# An IK solution's code 2 k + w (k: its branch's index in BRANCHES, w: within the limits)
# and what it stands for.
_CODE_BRANCH = {2.0 * k + w: b for k, b in enumerate(BRANCHES) for w in (0, 1)}
_CODE_WITHIN = {2.0 * k + w: w == 1 for k in range(len(BRANCHES)) for w in (0, 1)}
_new_tuple = tuple.__new__


class IkSolutions(Sequence):
    """The solutions of one IK call (SrsArm.ik): a sequence of IkSolution, each built when
    it is read, over the call's own array; `q` (n, 7), `branches` and `within_limits`
    give them all at once. Built lazily because making n tuples, each with its own numpy
    row, costs twice the closed form itself.
    """

    __slots__ = ("_out", "_n")

    def __init__(self, out: np.ndarray, n: int):
        self._out, self._n = out, n  # rows: 7 angles, then the code 2 k + w

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._n))]
        i = range(self._n)[i]  # negative indices; IndexError beyond
        code = float(self._out[i, 7])
        return IkSolution(self._out[i, :7], _CODE_BRANCH[code], _CODE_WITHIN[code])

    def __iter__(self):
        n = self._n
        codes = self._out[:n, 7].tolist()
        # Built by C-level iteration (map, zip): a Python loop would cost more than the IK.
        return map(
            _new_tuple,
            repeat(IkSolution, n),
            zip(
                self._out[:n, :7],
                map(_CODE_BRANCH.__getitem__, codes),
                map(_CODE_WITHIN.__getitem__, codes),
            ),
        )

    def __eq__(self, other) -> bool:
        if isinstance(other, IkSolutions | list | tuple) and len(other) == self._n:
            return all(np.array_equal(a.q, b.q) and a[1:] == b[1:] for a, b in zip(self, other))
        return NotImplemented if not isinstance(other, list | tuple) else False

    __hash__ = None

    def __repr__(self) -> str:
        return f"IkSolutions({list(self)!r})"

    @property
    def q(self) -> np.ndarray:
        """The joint angles of every solution, (n, 7)."""
        return self._out[: self._n, :7]

    @property
    def branches(self) -> list[tuple[int, int, int]]:
        return [_CODE_BRANCH[c] for c in self._out[: self._n, 7].tolist()]

    @property
    def within_limits(self) -> np.ndarray:
        """(n,) bool: which solutions are within the joint limits."""
        return self._out[: self._n, 7] % 2.0 == 1.0


@dataclass(frozen=True, slots=True)
class IkBatch:
    """IK of many poses at once (see SrsArm.ik_batch).

    q has shape (N, 8, 7) for all branches (ordered as BRANCHES) or (N, 7) for one;
    reachable (N,) is False where the target is out of reach or has a singular reference
    (q is NaN there); within_limits has the shape of q without its last axis.
    """

    q: np.ndarray
    reachable: np.ndarray
    within_limits: np.ndarray
    branches: tuple[tuple[int, int, int], ...]


def wrap(a: float) -> float:
    """Angle wrapped into (-pi, pi]. Written with % (not math.fmod, which numba lacks; the
    results are the same bit for bit) so that srs_ik compiles this very function."""
    a = (a + math.pi) % TWO_PI
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def as_rotation_and_position(X, name: str = "X_WT") -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of a RigidTransform, a 4x4 matrix or an (R, p) pair; refuses NaN and junk."""
    if hasattr(X, "rotation") and hasattr(X, "translation"):
        R = np.asarray(X.rotation().matrix(), float)
        p = np.asarray(X.translation(), float)
    elif isinstance(X, tuple) and len(X) == 2:
        R = np.asarray(X[0], float)
        p = np.asarray(X[1], float)
    else:
        M = np.asarray(X, float)
        if M.shape != (4, 4):
            raise ValueError(
                f"{name} must be a RigidTransform, a 4x4 matrix or an (R, p) pair; "
                f"got an array of shape {M.shape}"
            )
        R, p = M[:3, :3], M[:3, 3]
    if R.shape != (3, 3) or p.shape != (3,):
        raise ValueError(f"{name}: rotation must be 3x3 and position 3; got {R.shape}, {p.shape}")
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(p))):
        raise ValueError(f"{name} contains NaN or inf")
    return R, p


def rz(c: float, s: float) -> np.ndarray:
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ry(c: float, s: float) -> np.ndarray:
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def vec7(values, default: float, name: str) -> np.ndarray:
    if values is None:
        return np.full(7, default)
    v = np.asarray(values, float).reshape(-1)
    if v.shape != (7,) or np.any(np.isnan(v)):
        raise ValueError(f"{name} must be 7 numbers without NaN, got {values}")
    return v.copy()


def check_q(q, name: str = "q") -> list[float]:
    """q as 7 plain floats; ValueError for a wrong length, junk or NaN/inf."""
    try:
        if isinstance(q, np.ndarray) and q.dtype == np.float64 and q.shape == (7,):
            qq = q.tolist()
        else:
            qq = [float(x) for x in np.asarray(q, float).reshape(-1)]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of 7 joint angles, got {q!r}") from None
    if len(qq) != 7:
        raise ValueError(f"{name} must have 7 joint angles, got {len(qq)}")
    total = qq[0] + qq[1] + qq[2] + qq[3] + qq[4] + qq[5] + qq[6]
    if total - total != 0.0:
        bad = [i for i, x in enumerate(qq) if not math.isfinite(x)]
        if bad:
            raise ValueError(f"{name}[{bad[0]}] is {qq[bad[0]]}; joint angles must be finite")
    return qq


def check_psi(psi) -> float:
    psi = float(psi)
    if not math.isfinite(psi):
        raise ValueError(f"psi must be finite, got {psi}")
    return psi


def check_branch(branch) -> tuple[int, int, int]:
    b = tuple(int(x) for x in branch)
    if len(b) != 3 or any(x not in (1, -1) for x in b):
        raise ValueError(f"branch must be three flags +1/-1, got {branch}")
    return b
