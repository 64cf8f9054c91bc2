"""Joint angles as closed-form functions of the arm angle psi on one branch, and the
intervals of psi where every joint stays within its limits (exact root finding plus
midpoint classification)."""

from __future__ import annotations

import math

import numpy as np

from srs_drake.core.ik_common import (
    REACH_TOLERANCE,
    SINGULAR_REFERENCE_TOLERANCE,
    TWO_PI,
    IkError,
    SingularReferenceError,
    UnreachableError,
    as_rotation_and_position,
    check_branch,
    ry,
    rz,
    vec7,
    wrap,
)


def psi_coefficients(arm, X_WT, branch):
    """Closed form of the joint angles in psi on one branch.

    Returns (theta4, As, Bs, Cs, Aw, Bw, Cw) with R03(psi) = As sin + Bs cos + Cs and
    R47(psi) = Aw sin + Bw cos + Cw (canonical units, base frame).
    """
    R, p = as_rotation_and_position(X_WT)
    branch = check_branch(branch)
    if not arm.base_identity:
        R = arm.R_WB.T @ R
        p = arm.R_WB.T @ (p - arm.p_WB)
    R7 = R if arm.tool_identity_rotation else R @ arm.R_7T.T
    x = p - R @ np.asarray(arm.w_T) - np.array([0.0, 0.0, arm.d_bs])
    L = float(np.linalg.norm(x))
    c4 = (L * L - arm.L_se**2 - arm.L_ew**2) / (2.0 * arm.L_se * arm.L_ew)
    if abs(c4) > 1.0 + REACH_TOLERANCE:
        raise UnreachableError(f"the wrist point is {L:.9f} m from the shoulder")
    r = math.hypot(x[0], x[1])
    if r <= SINGULAR_REFERENCE_TOLERANCE * L:
        raise SingularReferenceError("the wrist is on the joint-1 axis")
    c4 = min(1.0, max(-1.0, c4))
    g4 = arm.sigma[3] * branch[1]
    theta4 = arm.delta + g4 * math.acos(c4)
    c_4, s_4 = math.cos(theta4), math.sin(theta4)
    vx = arm.a_se - arm.a_ew * c_4 + arm.d_ew * s_4
    vz = arm.d_se + arm.a_ew * s_4 + arm.d_ew * c_4
    gamma = math.atan2(vx, vz)
    Mref = rz(x[0] / r, x[1] / r) @ ry(x[2] / L, r / L)
    P = np.diag([1.0, 1.0, 0.0])
    K = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    Z = np.diag([0.0, 0.0, 1.0])
    Rg = ry(math.cos(gamma), -math.sin(gamma))
    As, Bs, Cs = Mref @ K @ Rg, Mref @ P @ Rg, Mref @ Z @ Rg
    Rf = ry(math.cos(theta4 - gamma), math.sin(theta4 - gamma))
    MtR = Mref.T @ R7
    Aw, Bw, Cw = -Rf.T @ K @ MtR, Rf.T @ P @ MtR, Rf.T @ Z @ MtR
    return theta4, As, Bs, Cs, Aw, Bw, Cw


def angles_from_coefficients(arm, coeffs, branch, psi) -> np.ndarray:
    theta4, As, Bs, Cs, Aw, Bw, Cw = coeffs
    psi = np.asarray(psi, float).reshape(-1)
    s, c = np.sin(psi)[:, None, None], np.cos(psi)[:, None, None]
    R03 = As * s + Bs * c + Cs
    R47 = Aw * s + Bw * c + Cw
    sig = arm.sigma
    g2, g6 = sig[1] * branch[0], sig[5] * branch[2]
    th = np.empty((psi.size, 7))
    th[:, 0] = np.arctan2(g2 * R03[:, 1, 2], g2 * R03[:, 0, 2])
    th[:, 1] = g2 * np.arccos(np.clip(R03[:, 2, 2], -1.0, 1.0))
    th[:, 2] = np.arctan2(g2 * R03[:, 2, 1], -g2 * R03[:, 2, 0])
    th[:, 3] = wrap(theta4)
    th[:, 4] = np.arctan2(g6 * R47[:, 1, 2], g6 * R47[:, 0, 2])
    th[:, 5] = g6 * np.arccos(np.clip(R47[:, 2, 2], -1.0, 1.0))
    th[:, 6] = np.arctan2(g6 * R47[:, 2, 1], -g6 * R47[:, 2, 0])
    q = th * np.asarray(sig, float)
    for i in range(7):
        if arm.needs_shift[i]:
            qi = q[:, i]
            lo, hi = arm.lo[i], arm.hi[i]
            up = (qi < lo) & (qi + TWO_PI <= hi)
            dn = (qi > hi) & (qi - TWO_PI >= lo)
            qi[up] += TWO_PI
            qi[dn] -= TWO_PI
    return q


def feasible_arm_angles(arm, X_WT, branch, q_lower=None, q_upper=None) -> list[tuple[float, float]]:
    """Intervals of psi where the IK on `branch` is within the joint limits.

    Exact root finding (each limit of each joint is a trigonometric equation in psi)
    plus midpoint classification. Intervals
    are split at singular arm angles (where a tangent-type joint jumps), so a
    continuous psi motion inside one interval keeps every joint continuous. An interval
    that crosses the +-pi seam is returned as (lo, hi) with hi > pi. Tighter limits
    (for singularity margins) may be passed as q_lower / q_upper.
    An unreachable target or a singular reference gives [].
    """
    branch = check_branch(branch)
    lo = arm.q_lower if q_lower is None else vec7(q_lower, 0.0, "q_lower")
    hi = arm.q_upper if q_upper is None else vec7(q_upper, 0.0, "q_upper")
    try:
        coeffs = psi_coefficients(arm, X_WT, branch)
    except IkError:
        return []
    theta4, As, Bs, Cs, Aw, Bw, Cw = coeffs
    sig = arm.sigma
    q4 = sig[3] * wrap(theta4)
    if not _in_range(q4, lo[3], hi[3]):
        return []
    g = {0: sig[1] * branch[0], 4: sig[5] * branch[2]}

    # Tangent-type joints: (joint index, N coefficient triple, D coefficient triple).
    def triple(A, B, C, i, j, scale):
        return np.array([A[i, j], B[i, j], C[i, j]]) * scale

    tangent = [
        (0, triple(As, Bs, Cs, 1, 2, g[0]), triple(As, Bs, Cs, 0, 2, g[0])),
        (2, triple(As, Bs, Cs, 2, 1, g[0]), triple(As, Bs, Cs, 2, 0, -g[0])),
        (4, triple(Aw, Bw, Cw, 1, 2, g[4]), triple(Aw, Bw, Cw, 0, 2, g[4])),
        (6, triple(Aw, Bw, Cw, 2, 1, g[4]), triple(Aw, Bw, Cw, 2, 0, -g[4])),
    ]
    cosine = [(1, triple(As, Bs, Cs, 2, 2, 1.0)), (5, triple(Aw, Bw, Cw, 2, 2, 1.0))]
    cand = [-math.pi, math.pi]
    for i, N, D in tangent:
        for lim in (lo[i], hi[i]):
            L = sig[i] * lim  # canonical limit
            cand += _trig_roots(*(N * math.cos(L) - D * math.sin(L)))
    for i, m in cosine:
        for lim in (lo[i], hi[i]):
            cand += _trig_roots(m[0], m[1], m[2] - math.cos(lim))
    breaks = []
    for _, m in cosine:
        breaks += _trig_roots(m[0], m[1], m[2] - 1.0)
        breaks += _trig_roots(m[0], m[1], m[2] + 1.0)
    pts = np.unique(np.clip(np.array(cand + breaks), -math.pi, math.pi))
    if pts.size < 2:
        return []
    mids = 0.5 * (pts[:-1] + pts[1:])
    q = angles_from_coefficients(arm, coeffs, branch, mids)
    keep = np.all((q >= lo - 1e-12) & (q <= hi + 1e-12), axis=1)
    keep &= (pts[1:] - pts[:-1]) > 0.0
    break_set = np.array(sorted(breaks)) if breaks else np.zeros(0)

    def is_break(x):
        return break_set.size > 0 and np.min(np.abs(break_set - x)) < 1e-12

    intervals: list[list[float]] = []
    for k in range(mids.size):
        if not keep[k]:
            continue
        a, b = float(pts[k]), float(pts[k + 1])
        if intervals and intervals[-1][1] == a and not is_break(a):
            intervals[-1][1] = b
        else:
            intervals.append([a, b])
    if (
        len(intervals) >= 2
        and intervals[0][0] == -math.pi
        and intervals[-1][1] == math.pi
        and not is_break(math.pi)
        and not is_break(-math.pi)
    ):
        first = intervals.pop(0)
        intervals[-1][1] = first[1] + TWO_PI
    return [(a, b) for a, b in intervals]


def _in_range(x, lo, hi) -> bool:
    return any(lo <= x + k * TWO_PI <= hi for k in (0.0, 1.0, -1.0))


def _trig_roots(a: float, b: float, c: float) -> list[float]:
    """Roots in (-pi, pi] of a sin(psi) + b cos(psi) + c = 0."""
    rho = math.hypot(a, b)
    if rho < 1e-15 or abs(c) > rho:
        return []
    base = math.atan2(a, b)
    d = math.acos(max(-1.0, min(1.0, -c / rho)))
    return [wrap(base + d), wrap(base - d)]
