"""Forward kinematics of the S-R-S arm: the representative points, the tip pose, the arm
angle psi and the branch flags, for one configuration (plain floats) or a batch (numpy)."""

from __future__ import annotations

import math

import numpy as np

from srs_drake.core.ik_common import (
    SINGULAR_REFERENCE_TOLERANCE,
    SingularReferenceError,
    ry,
    rz,
    wrap,
)


def fk_base(arm, q):
    """Canonical FK in the base frame: (S, E, W, T, R03, R07, R_tip) as numpy."""
    t = [s * x for s, x in zip(arm.sigma, q)]
    c = [math.cos(x) for x in t]
    s = [math.sin(x) for x in t]
    R03 = rz(c[0], s[0]) @ ry(c[1], s[1]) @ rz(c[2], s[2])
    R04 = R03 @ ry(c[3], s[3])
    R07 = R04 @ rz(c[4], s[4]) @ ry(c[5], s[5]) @ rz(c[6], s[6])
    S = np.array([0.0, 0.0, arm.d_bs])
    E = S + R03 @ np.array([arm.a_se, 0.0, arm.d_se])
    W = E + R04 @ np.array([-arm.a_ew, 0.0, arm.d_ew])
    T = W + R07 @ arm.p_7T
    R_tip = R07 if arm.tool_identity_rotation else R07 @ arm.R_7T
    return S, E, W, T, R03, R07, R_tip


def fk_batch(arm, Q) -> dict[str, np.ndarray]:
    """points, tip pose and arm angle of many configurations at once (Q: (N, 7)):
    "S", "P", "E", "A", "W", "T" (N, 3) and "R_WT" (N, 3, 3) in the world frame, and
    "psi" (N,), NaN where the arm angle is undefined (the wrist on the joint-1 axis).
    Equal to points / tip_pose_matrix / arm_angle per row (to round-off)."""
    Q = np.asarray(Q, float).reshape(-1, 7)
    t = Q * arm.sigma
    c, s = np.cos(t), np.sin(t)
    N = Q.shape[0]

    def rz(i):
        R = np.zeros((N, 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1] = c[:, i], -s[:, i], s[:, i], c[:, i]
        R[:, 2, 2] = 1.0
        return R

    def ry(i):
        R = np.zeros((N, 3, 3))
        R[:, 0, 0], R[:, 0, 2], R[:, 2, 0], R[:, 2, 2] = c[:, i], s[:, i], -s[:, i], c[:, i]
        R[:, 1, 1] = 1.0
        return R

    R03 = rz(0) @ ry(1) @ rz(2)
    R04 = R03 @ ry(3)
    R07 = R04 @ rz(4) @ ry(5) @ rz(6)
    S = np.broadcast_to(np.array([0.0, 0.0, arm.d_bs]), (N, 3))
    E = S + R03 @ np.array([arm.a_se, 0.0, arm.d_se])
    W = E + R04 @ np.array([-arm.a_ew, 0.0, arm.d_ew])
    T = W + R07 @ arm.p_7T
    R_tip = R07 if arm.tool_identity_rotation else R07 @ arm.R_7T
    x_sw, n = W - S, R03[:, :, 1]
    r = np.hypot(x_sw[:, 0], x_sw[:, 1])
    L = np.linalg.norm(x_sw, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n_ref = np.stack([-x_sw[:, 1] / r, x_sw[:, 0] / r, np.zeros(N)], axis=1)
        u = x_sw / L[:, None]
        psi = np.arctan2(
            np.einsum("ij,ij->i", u, np.cross(n_ref, n)), np.einsum("ij,ij->i", n_ref, n)
        )
    psi[(r <= SINGULAR_REFERENCE_TOLERANCE * L) | (L == 0.0)] = np.nan
    out = {"S": S, "P": 0.5 * (S + E), "E": E, "A": 0.5 * (E + W), "W": W, "T": T}
    out = {k: v @ arm.R_WB.T + arm.p_WB for k, v in out.items()}
    out["R_WT"] = arm.R_WB @ R_tip
    out["psi"] = psi
    return out


def psi_from(x_sw: np.ndarray, n: np.ndarray) -> float:
    r = math.hypot(x_sw[0], x_sw[1])
    L = float(np.linalg.norm(x_sw))
    if r <= SINGULAR_REFERENCE_TOLERANCE * L or L == 0.0:
        raise SingularReferenceError(
            "the wrist is on the joint-1 axis: the arm angle is undefined there"
        )
    n_ref = np.array([-x_sw[1] / r, x_sw[0] / r, 0.0])
    u = x_sw / L
    return math.atan2(float(u @ np.cross(n_ref, n)), float(n_ref @ n))


def branch_flags(arm, q) -> tuple[int, int, int]:
    return (
        1 if q[1] >= 0.0 else -1,
        1 if wrap(q[3] - arm.sigma[3] * arm.delta) >= 0.0 else -1,
        1 if q[5] >= 0.0 else -1,
    )
