"""The pose vector the systems pass along their ports: x = (p_WT, R_WT, psi).

Layout (13 numbers): p_WT (3), R_WT row-major (9), psi (1). A rotation matrix rather than
a quaternion or Euler angles, so no sign ambiguity and no singularity crosses a port.
The rates vector (7 numbers): v_WT (3), w_WT (3, world frame), psi_dot (1).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from srs_drake.core.so3 import compiled_rotation_error, rotation_error

POSE_SIZE = 13
RATES_SIZE = 7


def pack_pose(p_WT, R_WT, psi: float) -> np.ndarray:
    """The 13-vector of a pose (R_WT as a 3x3 array, a RotationMatrix or 9 numbers)."""
    if hasattr(R_WT, "matrix"):
        R_WT = R_WT.matrix()
    x = np.empty(POSE_SIZE)
    x[0:3] = np.asarray(p_WT, float).reshape(3)
    x[3:12] = np.asarray(R_WT, float).reshape(9)
    x[12] = float(psi)
    return x


def unpack_pose(x) -> tuple[np.ndarray, np.ndarray, float]:
    """(p_WT (3,), R_WT (3, 3), psi) of a 13-vector."""
    x = np.asarray(x, float)
    if x.shape != (POSE_SIZE,):
        raise ValueError(f"a pose vector has {POSE_SIZE} numbers, got shape {x.shape}")
    return x[0:3].copy(), x[3:12].reshape(3, 3).copy(), float(x[12])


# pose_check's codes.
POSE_OK, POSE_NOT_FINITE, ROTATION_NOT_FINITE, REFLECTION, NOT_ORTHONORMAL = range(5)


@njit(cache=True)
def pose_check(x, tol: float) -> int:
    """POSE_OK if the 13-vector x is a usable pose, else why not (the codes above)."""
    total = x[0] + x[1] + x[2] + x[12]
    if total - total != 0.0:
        return POSE_NOT_FINITE
    err = compiled_rotation_error(x[3:12])
    if err == np.inf:
        return ROTATION_NOT_FINITE
    if err < 0.0:
        return REFLECTION
    if err > tol:
        return NOT_ORTHONORMAL
    return POSE_OK


def pose_problem(x, tol: float = 1e-6) -> str | None:
    """Why a 13-vector is not a usable pose (NaN, not a rotation), or None if it is."""
    x = np.asarray(x, float).reshape(-1)
    if len(x) != POSE_SIZE:
        return f"a pose vector has {POSE_SIZE} numbers, got {len(x)}"
    code = pose_check(x, tol)
    if code == NOT_ORTHONORMAL:
        return f"R_WT is not orthonormal (error {rotation_error(x[3:12].tolist()):.2e})"
    return {
        POSE_OK: None,
        POSE_NOT_FINITE: "the pose contains NaN or inf",
        ROTATION_NOT_FINITE: "R_WT contains NaN or inf",
        REFLECTION: "R_WT is a reflection",
    }[code]
