"""The closed-form IK of many poses at once: srs_ik's kernel looped in compiled code."""

from __future__ import annotations

import numpy as np
from numba import njit

from srs_drake.core.ik_common import BRANCHES, IkBatch, check_branch
from srs_drake.core.srs_ik import ALL_BRANCHES, solve_pose


def ik_batch(arm, p_WT, R_WT, psi, branch=None) -> IkBatch:
    """IK of N poses: p_WT (N, 3), R_WT (N, 3, 3), psi (N,).

    All eight branches (q of shape (N, 8, 7), ordered as BRANCHES), or one branch
    (N, 7). At a shoulder or wrist singularity theta1 (theta5) is set to 0; targets out
    of reach or with a singular reference give NaN and reachable = False.
    """
    p = np.ascontiguousarray(p_WT, float)
    R = np.ascontiguousarray(R_WT, float)
    psi = np.ascontiguousarray(psi, float).reshape(-1)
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
    wanted = BRANCHES if branch is None else (check_branch(branch),)
    indices = np.array([BRANCHES.index(b) for b in wanted], np.int64)
    q = np.empty((p.shape[0], len(wanted), 7))
    within = np.empty((p.shape[0], len(wanted)), bool)
    ok = np.empty(p.shape[0], bool)
    _solve_all(arm.ik_kernel_constants, p, R, psi, indices, q, within, ok)
    if branch is not None:
        q, within = q[:, 0, :], within[:, 0]
    return IkBatch(q=q, reachable=ok, within_limits=within, branches=tuple(wanted))


@njit(cache=True)
def _solve_all(c, p, R, psi, indices, q, within, ok):
    out = np.empty((8, 8))
    no_hint = np.zeros(7)
    every = indices.shape[0] == 8
    for n in range(p.shape[0]):
        ok[n] = True
        if every:  # one call for the eight: each row goes to its branch's column
            count = solve_pose(c, R[n], p[n], psi[n], ALL_BRANCHES, no_hint, 0, out)
            if count == 8:
                for j in range(8):
                    k = int(out[j, 7]) // 2
                    q[n, k, :] = out[j, :7]
                    within[n, k] = out[j, 7] % 2.0 == 1.0
                continue
        # One branch, or merged branches (stretched elbow, singular shoulder or wrist):
        # each branch on its own.
        for k in range(indices.shape[0]):
            count = solve_pose(c, R[n], p[n], psi[n], indices[k], no_hint, 0, out)
            if count < 0:  # out of reach or a singular reference: every branch alike
                ok[n] = False
                q[n, :, :] = np.nan
                within[n, :] = False
                break
            q[n, k, :] = out[0, :7]
            within[n, k] = out[0, 7] % 2.0 == 1.0
