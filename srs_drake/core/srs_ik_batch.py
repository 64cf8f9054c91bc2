"""The closed-form IK of many poses at once, vectorised numpy (same algebra as srs_ik)."""

from __future__ import annotations

import numpy as np

from srs_drake.core.ik_common import (
    BRANCHES,
    REACH_TOLERANCE,
    SINGULAR_JOINT_TOLERANCE,
    SINGULAR_REFERENCE_TOLERANCE,
    TWO_PI,
    IkBatch,
    check_branch,
)
from srs_drake.core.srs_ik import solve


def ik_batch(arm, p_WT, R_WT, psi, branch=None) -> IkBatch:
    """Vectorised IK of N poses: p_WT (N, 3), R_WT (N, 3, 3), psi (N,).

    All eight branches (q of shape (N, 8, 7), ordered as BRANCHES), or one branch
    (N, 7). At a shoulder or wrist singularity theta1 (theta5) is set to 0; targets out
    of reach or with a singular reference give NaN and reachable = False. Long by
    design: the closed-form kernel of srs_ik, vectorised, kept in one piece to read
    against it line by line.
    """
    p = np.asarray(p_WT, float)
    R = np.asarray(R_WT, float)
    psi = np.asarray(psi, float).reshape(-1)
    if (
        p.ndim != 2
        or p.shape[1] != 3
        or R.shape != (p.shape[0], 3, 3)
        or (psi.shape != (p.shape[0],))
    ):
        raise ValueError(
            f"ik_batch wants p_WT (N, 3), R_WT (N, 3, 3), psi (N,); got {p.shape}, "
            f"{R.shape}, {psi.shape}"
        )
    if not (np.isfinite(p).all() and np.isfinite(R).all() and np.isfinite(psi).all()):
        raise ValueError("ik_batch: p_WT, R_WT and psi must be finite")
    if not arm.base_identity:
        p = (p - arm.p_WB) @ arm.R_WB
        R = np.einsum("ji,njk->nik", arm.R_WB, R)
    R7 = R if arm.tool_identity_rotation else R @ arm.R_7T.T
    w = R @ np.asarray(arm.w_T)
    x = p - w
    x[:, 2] -= arm.d_bs
    L2 = np.einsum("ni,ni->n", x, x)
    L = np.sqrt(L2)
    c4 = (L2 - arm.L_se**2 - arm.L_ew**2) / (2.0 * arm.L_se * arm.L_ew)
    r = np.hypot(x[:, 0], x[:, 1])
    ok = (np.abs(c4) <= 1.0 + REACH_TOLERANCE) & (r > SINGULAR_REFERENCE_TOLERANCE * L)
    with np.errstate(invalid="ignore", divide="ignore"):
        c4 = np.clip(c4, -1.0, 1.0)
        rs = np.where(ok, r, 1.0)
        Ls = np.where(ok, L, 1.0)
        c1v, s1v = x[:, 0] / rs, x[:, 1] / rs
        cb, sb = x[:, 2] / Ls, r / Ls
        u = x / Ls[:, None]
        m1 = np.stack([cb * c1v, cb * s1v, -sb], axis=1)
        m2 = np.stack([-s1v, c1v, np.zeros_like(c1v)], axis=1)
        cp, sp = np.cos(psi)[:, None], np.sin(psi)[:, None]
        n1 = cp * m1 + sp * m2
        n2 = -sp * m1 + cp * m2
        # dots with the columns of R07: (N, 3) each: n1.r_j, u.r_j
        n1r = np.einsum("ni,nij->nj", n1, R7)
        ur = np.einsum("ni,nij->nj", u, R7)
        n2r3 = np.einsum("ni,ni->n", n2, R7[:, :, 2])
        sa = np.sqrt((1.0 - c4) * (1.0 + c4))
    sig = arm.sigma
    if branch is None:
        wanted = BRANCHES
    else:
        wanted = (check_branch(branch),)
    q = np.empty((p.shape[0], len(wanted), 7))
    cache = {}
    for k, (G2, G4, G6) in enumerate(wanted):
        g2, g4, g6 = sig[1] * G2, sig[3] * G4, sig[5] * G6
        if g4 not in cache:
            c_4 = arm.cos_delta * c4 - g4 * arm.sin_delta * sa
            s_4 = arm.sin_delta * c4 + g4 * arm.cos_delta * sa
            vx = arm.a_se - arm.a_ew * c_4 + arm.d_ew * s_4
            vz = arm.d_se + arm.a_ew * s_4 + arm.d_ew * c_4
            cg, sg = vz / Ls, vx / Ls
            cf, sf = c_4 * cg + s_4 * sg, s_4 * cg - c_4 * sg
            a02 = -sg * n1[:, 0] + cg * u[:, 0]
            a12 = -sg * n1[:, 1] + cg * u[:, 1]
            a22 = -sg * n1[:, 2] + cg * u[:, 2]
            a20 = cg * n1[:, 2] + sg * u[:, 2]
            a21 = n2[:, 2]
            b02 = cf * n1r[:, 2] - sf * ur[:, 2]
            b12 = n2r3
            b22 = sf * n1r[:, 2] + cf * ur[:, 2]
            b20 = sf * n1r[:, 0] + cf * ur[:, 0]
            b21 = sf * n1r[:, 1] + cf * ur[:, 1]
            cache[g4] = (
                np.arctan2(s_4, c_4),
                zyz_batch(a02, a12, a22, a20, a21),
                zyz_batch(b02, b12, b22, b20, b21),
            )  # each ZYZ entry: {+1: angles, -1: angles} for the middle-angle sign
        t4, shoulder, wrist = cache[g4]
        (t1, t2, t3), (t5, t6, t7) = shoulder[g2], wrist[g6]
        qk = q[:, k, :]
        qk[:, 0] = sig[0] * t1
        qk[:, 1] = sig[1] * t2
        qk[:, 2] = sig[2] * t3
        qk[:, 3] = sig[3] * t4
        qk[:, 4] = sig[4] * t5
        qk[:, 5] = sig[5] * t6
        qk[:, 6] = sig[6] * t7
    for i in range(7):
        if arm.needs_shift[i]:
            qi = q[:, :, i]
            lo, hi = arm.lo[i], arm.hi[i]
            out = (qi < lo) | (qi > hi)
            up = out & (qi + TWO_PI >= lo) & (qi + TWO_PI <= hi)
            dn = out & ~up & (qi - TWO_PI >= lo) & (qi - TWO_PI <= hi)
            qi[up] += TWO_PI
            qi[dn] -= TWO_PI
    q[~ok] = np.nan
    redo = ok & np.isnan(q).any(axis=(1, 2))
    for n in np.flatnonzero(redo):  # shoulder or wrist singularity: exact scalar path
        Rb, pb = R[n].ravel().tolist(), p[n].tolist()  # R, p: base coordinates
        for k, flags in enumerate(wanted):
            q[n, k, :] = solve(arm, Rb, pb, float(psi[n]), flags, None)[0][0]
    within = np.all((q >= arm.q_lower) & (q <= arm.q_upper), axis=2)
    if branch is not None:
        q, within = q[:, 0, :], within[:, 0]
    return IkBatch(q=q, reachable=ok, within_limits=within, branches=tuple(wanted))


def zyz_batch(x02, x12, x22, x20, x21):
    """Vectorised ZYZ extraction, both signs of the middle angle: {+1: (a, b, c), -1: ...}.

    Rows at the singularity (sin theta_b ~ 0) come out NaN; ik_batch redoes them with the
    scalar solver, which resolves them exactly.
    """
    s2 = x02 * x02 + x12 * x12
    tb = np.arctan2(np.sqrt(s2), x22)
    ta = np.arctan2(x12, x02)
    tc = np.arctan2(x21, -x20)
    sing = s2 <= SINGULAR_JOINT_TOLERANCE**2
    if np.any(sing):
        ta = np.where(sing, np.nan, ta)
    # The other sign: (theta_a + pi, -theta_b, theta_c + pi), wrapped into (-pi, pi].
    ta2 = np.where(ta > 0.0, ta - np.pi, ta + np.pi)
    tc2 = np.where(tc > 0.0, tc - np.pi, tc + np.pi)
    return {1: (ta, tb, tc), -1: (ta2, -tb, tc2)}
