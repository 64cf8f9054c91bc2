"""Rotations, written once for the whole package: SO(3) exp and log, products, checks.

Two representations, each where it pays: plain floats (a 3x3 matrix as 9 floats,
row-major) for the 1 kHz loops, where numpy on a 3x3 array is mostly call overhead, and
numpy arrays for the 8 Hz reaction math and batches. Pure Python and numpy; no pydrake.
The float functions also exist compiled (numba, from the same source) for the kernels that
call them: `compiled_rotation_exp` and its kin at the end of this module.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

__all__ = [
    "axis_angle_matrix",
    "exp_matrix",
    "log_matrix",
    "matmul9",
    "matmul9_transpose",
    "orthonormalize",
    "require_rotation",
    "rotation_angle_between",
    "rotation_error",
    "rotation_exp",
    "rotation_log",
    "skew",
]


def rotation_exp(w: Sequence[float]) -> tuple[float, ...]:
    """Rotation matrix (9 floats, row-major) of a rotation vector (Rodrigues)."""
    x, y, z = w
    th2 = x * x + y * y + z * z
    if th2 < 1e-16:
        # Second-order series: accurate to ~1e-24 here.
        A, B = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        A = math.sin(th) / th
        B = (1.0 - math.cos(th)) / th2
    return (
        1.0 - B * (y * y + z * z),
        B * x * y - A * z,
        B * x * z + A * y,
        B * x * y + A * z,
        1.0 - B * (x * x + z * z),
        B * y * z - A * x,
        B * x * z - A * y,
        B * y * z + A * x,
        1.0 - B * (x * x + y * y),
    )


def rotation_log(R: Sequence[float]) -> tuple[float, float, float]:
    """Rotation vector (angle in [0, pi]) of a rotation matrix (9 floats, row-major).

    Through the quaternion (Shepperd's method, then atan2), so it stays accurate at every
    angle, 0 and pi included. At exactly pi the axis sign is Shepperd's (arbitrary but
    deterministic).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        w = 0.5 * math.sqrt(max(0.0, 1.0 + tr))
        f = 0.25 / w
        x, y, z = (r21 - r12) * f, (r02 - r20) * f, (r10 - r01) * f
    elif r00 >= r11 and r00 >= r22:
        x = 0.5 * math.sqrt(max(0.0, 1.0 + r00 - r11 - r22))
        f = 0.25 / x
        w, y, z = (r21 - r12) * f, (r01 + r10) * f, (r02 + r20) * f
    elif r11 >= r22:
        y = 0.5 * math.sqrt(max(0.0, 1.0 - r00 + r11 - r22))
        f = 0.25 / y
        w, x, z = (r02 - r20) * f, (r01 + r10) * f, (r12 + r21) * f
    else:
        z = 0.5 * math.sqrt(max(0.0, 1.0 - r00 - r11 + r22))
        f = 0.25 / z
        w, x, y = (r10 - r01) * f, (r02 + r20) * f, (r12 + r21) * f
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-300:
        return (0.0, 0.0, 0.0)
    k = 2.0 * math.atan2(s, w) / s
    return (k * x, k * y, k * z)


def matmul9(A, B):
    """A B of two 3x3 matrices given as 9 floats (row-major)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (
        a0 * b0 + a1 * b3 + a2 * b6,
        a0 * b1 + a1 * b4 + a2 * b7,
        a0 * b2 + a1 * b5 + a2 * b8,
        a3 * b0 + a4 * b3 + a5 * b6,
        a3 * b1 + a4 * b4 + a5 * b7,
        a3 * b2 + a4 * b5 + a5 * b8,
        a6 * b0 + a7 * b3 + a8 * b6,
        a6 * b1 + a7 * b4 + a8 * b7,
        a6 * b2 + a7 * b5 + a8 * b8,
    )


def matmul9_transpose(A, B):
    """A B^T of two 3x3 matrices given as 9 floats (row-major)."""
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return matmul9(A, (b0, b3, b6, b1, b4, b7, b2, b5, b8))


def rotation_error(R) -> float:
    """max |R R^T - I| of 9 floats (row-major); inf for NaN/inf; -1 for a reflection."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    err = max(
        abs(r0 * r0 + r1 * r1 + r2 * r2 - 1.0),
        abs(r3 * r3 + r4 * r4 + r5 * r5 - 1.0),
        abs(r6 * r6 + r7 * r7 + r8 * r8 - 1.0),
        abs(r0 * r3 + r1 * r4 + r2 * r5),
        abs(r0 * r6 + r1 * r7 + r2 * r8),
        abs(r3 * r6 + r4 * r7 + r5 * r8),
    )
    if not err < math.inf:  # NaN or inf
        return math.inf
    if r0 * (r4 * r8 - r5 * r7) - r1 * (r3 * r8 - r5 * r6) + r2 * (r3 * r7 - r4 * r6) < 0.0:
        return -1.0
    return err


def require_rotation(name: str, R, tol: float = 1e-6) -> tuple[float, ...]:
    """9 floats (row-major) of a 3x3 rotation; refuses NaN and non-rotations."""
    if hasattr(R, "ravel"):  # numpy
        flat = R.ravel().tolist()
    elif len(R) == 9:
        flat = [float(x) for x in R]
    else:
        flat = [float(x) for row in R for x in row]
    if len(flat) != 9:
        raise ValueError(f"{name} must be a 3x3 rotation matrix, got {len(flat)} numbers")
    err = rotation_error(flat)
    if err == math.inf:
        raise ValueError(f"{name} contains NaN or inf")
    if err < 0.0 or err > tol:
        raise ValueError(f"{name} is not a rotation matrix (|R R^T - I| = {err:.2e})")
    return tuple(flat)


def skew(a) -> np.ndarray:
    """The cross-product matrix [a]x of a 3-vector: skew(a) @ b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def axis_angle_matrix(axis, angle) -> np.ndarray:
    """Rodrigues' rotation about a unit axis: I + sin(angle) K + (1 - cos(angle)) K^2.

    `angle` is one number (a 3x3 result) or an array of N (an (N, 3, 3) stack)."""
    K = skew(axis)
    if np.ndim(angle) == 0:
        s, c = math.sin(angle), math.cos(angle)
    else:
        a = np.asarray(angle, float)[:, None, None]
        s, c = np.sin(a), np.cos(a)
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def exp_matrix(w) -> np.ndarray:
    """Exp of a rotation vector as a 3x3 numpy array."""
    return np.array(rotation_exp(tuple(float(x) for x in w))).reshape(3, 3)


def log_matrix(R) -> np.ndarray:
    """Log of a rotation matrix (3x3 array) as a rotation vector (3,)."""
    return np.array(rotation_log(tuple(np.asarray(R, float).ravel())))


def orthonormalize(R) -> np.ndarray:
    """The rotation nearest to R (Frobenius norm), by SVD."""
    U, _, Vt = np.linalg.svd(R)
    M = U @ Vt
    if np.linalg.det(M) < 0:
        U[:, -1] *= -1
        M = U @ Vt
    return M


def rotation_angle_between(R_a, R_b) -> float:
    """Angle of R_a R_b^T by the Frobenius form 2 asin(|R_a - R_b|_F / (2 sqrt 2)).

    Unlike acos((tr - 1)/2) it has no 3e-8 rad floor near zero.
    """
    d = np.linalg.norm(np.asarray(R_a, float) - np.asarray(R_b, float))
    return 2.0 * math.asin(min(1.0, d / (2.0 * math.sqrt(2.0))))


# Compiled from the functions above (one source), for the compiled kernels that use them.
compiled_rotation_exp = njit(cache=True)(rotation_exp)
compiled_rotation_log = njit(cache=True)(rotation_log)
compiled_matmul9 = njit(cache=True)(matmul9)
compiled_rotation_error = njit(cache=True)(rotation_error)
