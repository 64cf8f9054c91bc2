"""The closed-form IK of one pose at a given arm angle psi, on plain floats.

With M = Rz(theta1v) Ry(beta) the reference shoulder frame (M e_z = u_SW),
Rot(u_SW, psi) M = M Rz(psi), hence R03 = M Rz(psi) Ry(-gamma) and
R04 = M Rz(psi) Ry(theta4 - gamma), with gamma = atan2(v_x, v_z) of
v = l_se + Ry(theta4) l_ew; only the ten entries of R03 and R47 = R04^T R07 that the ZYZ
extraction reads are formed. Plain floats: numpy on 3x3 arrays is mostly call overhead
at 1 kHz."""

from __future__ import annotations

import math

import numpy as np

from srs_drake.core.ik_common import (
    ELBOW_MERGE_TOLERANCE,
    REACH_TOLERANCE,
    SINGULAR_JOINT_TOLERANCE,
    SINGULAR_REFERENCE_TOLERANCE,
    TWO_PI,
    SingularReferenceError,
    UnreachableError,
    ry,
    rz,
    wrap,
)
from srs_drake.core.so3 import matmul9_transpose


def solve(arm, Rb, pb, psi, flags, hint):
    """Core IK in base coordinates. Rb: 9 floats (row-major), pb: 3 floats.

    flags: one (GC2, GC4, GC6) or None for all. Returns [(q list, flags)].
    Written on plain floats with every constant bound once: this is the hot path of
    the 1 kHz IK system. Long by design: one closed-form kernel, kept in one piece so
    that its algebra reads top to bottom and no call overhead enters the 1 kHz path.
    """
    sqrt, atan2 = math.sqrt, math.atan2
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = Rb
    (wx, wy, wz, d_bs, L_se, L_ew, c4_off, c4_den, a_se, a_ew, d_se, d_ew, cd, sd, sig) = (
        arm.ik_constants
    )
    # Wrist point: W = p_tip - R_tip w_T (R_tip = Rb).
    xs = pb[0] - (r00 * wx + r01 * wy + r02 * wz)
    ys = pb[1] - (r10 * wx + r11 * wy + r12 * wz)
    zs = pb[2] - (r20 * wx + r21 * wy + r22 * wz) - d_bs
    if not arm.tool_identity_rotation:  # R07 = R_tip R_7T^T
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = matmul9_transpose(Rb, arm.R_7T_flat)
    r2 = xs * xs + ys * ys
    L2 = r2 + zs * zs
    c4 = (L2 - c4_off) / c4_den
    if c4 > 1.0 or c4 < -1.0:
        if not -1.0 - REACH_TOLERANCE <= c4 <= 1.0 + REACH_TOLERANCE:
            raise UnreachableError(
                f"the wrist point is {sqrt(L2):.9f} m from the shoulder; the arm "
                f"reaches {abs(L_se - L_ew):.9f} to {L_se + L_ew:.9f} m"
            )
        c4 = 1.0 if c4 > 0.0 else -1.0
    L = sqrt(L2)
    if r2 <= (SINGULAR_REFERENCE_TOLERANCE * L) ** 2 or L == 0.0:
        raise SingularReferenceError(
            "the wrist is on the joint-1 axis: the arm angle is undefined there"
        )
    r = sqrt(r2)
    c1v, s1v = xs / r, ys / r
    cb, sb = zs / L, r / L
    ux, uy, uz = xs / L, ys / L, zs / L
    cp, sp = math.cos(psi), math.sin(psi)
    # n1, n2: the first two columns of M Rz(psi) (n2 is the elbow axis).
    n1x, n1y, n1z = cp * cb * c1v - sp * s1v, cp * cb * s1v + sp * c1v, -cp * sb
    n2x, n2y, n2z = -sp * cb * c1v - cp * s1v, -sp * cb * s1v + cp * c1v, sp * sb
    # The seven dot products R47 needs (r_j = column j of R07).
    n1r1 = n1x * r00 + n1y * r10 + n1z * r20
    n1r2 = n1x * r01 + n1y * r11 + n1z * r21
    n1r3 = n1x * r02 + n1y * r12 + n1z * r22
    n2r3 = n2x * r02 + n2y * r12 + n2z * r22
    ur1 = ux * r00 + uy * r10 + uz * r20
    ur2 = ux * r01 + uy * r11 + uz * r21
    ur3 = ux * r02 + uy * r12 + uz * r22

    sa = sqrt((1.0 - c4) * (1.0 + c4))
    s2, s4, s6 = sig[1], sig[3], sig[5]
    if flags is None:
        if 1.0 - abs(c4) <= ELBOW_MERGE_TOLERANCE:
            g4_list = (s4,)
        else:
            g4_list = (s4, -s4)
        g2s = g6s = (1, -1)
    else:
        g4_list = (s4 * flags[1],)
        g2s, g6s = (s2 * flags[0],), (s6 * flags[2],)
    tol2 = SINGULAR_JOINT_TOLERANCE * SINGULAR_JOINT_TOLERANCE
    open_elbow = 0.0 < sa
    out = []
    for g4 in g4_list:
        # theta4 = delta + g4 acos(c4), through cos/sin sums (no acos on the fast path).
        c_4 = cd * c4 - g4 * sd * sa
        s_4 = sd * c4 + g4 * cd * sa
        q4 = s4 * atan2(s_4, c_4)
        vx = a_se - a_ew * c_4 + d_ew * s_4
        vz = d_se + a_ew * s_4 + d_ew * c_4
        cg, sg = vz / L, vx / L
        cf, sf = c_4 * cg + s_4 * sg, s_4 * cg - c_4 * sg
        # R03: third column (a02, a12, a22) and R03[2,0] = a20, R03[2,1] = n2z.
        a02 = cg * ux - sg * n1x
        a12 = cg * uy - sg * n1y
        a22 = cg * uz - sg * n1z
        # R47: R47[0,2] = b02, R47[1,2] = n2r3, R47[2,*] = (b20, b21, b22).
        b02 = cf * n1r3 - sf * ur3
        ss2 = a02 * a02 + a12 * a12
        if ss2 > tol2:
            # atan2(sin, cos) rather than acos: exact to round-off also near theta2 = 0.
            t2 = atan2(sqrt(ss2), a22)
            shoulder = _zyz(t2, a02, a12, cg * n1z + sg * uz, n2z, g2s)
        else:
            shoulder = _zyz_singular(arm, a22, 0, hint, _R03_full(c1v, s1v, cb, sb, cp, sp, cg, sg))
        b22 = sf * n1r3 + cf * ur3
        ss6 = b02 * b02 + n2r3 * n2r3
        if ss6 > tol2:
            t6 = atan2(sqrt(ss6), b22)
            wrist = _zyz(t6, b02, n2r3, sf * n1r1 + cf * ur1, sf * n1r2 + cf * ur2, g6s)
        else:
            wrist = _zyz_singular(
                arm,
                b22,
                4,
                hint,
                _R47_full(arm, c1v, s1v, cb, sb, cp, sp, c_4, s_4, cg, sg, Rb),
            )
        # GC4 = sign(wrap(q4 - sigma4 delta)) = sigma4 g4, or +1 when merged.
        G4 = s4 * g4 if open_elbow else 1
        for t2, t1, t3 in shoulder:
            q2 = s2 * t2
            for t6, t5, t7 in wrist:
                q6 = s6 * t6
                q = [sig[0] * t1, q2, sig[2] * t3, q4, sig[4] * t5, q6, sig[6] * t7]
                if arm.any_shift:
                    shift_into_limits(arm, q)
                out.append((q, (1 if q2 >= 0.0 else -1, G4, 1 if q6 >= 0.0 else -1)))
    return out


def _zyz(tb, x02, x12, x20, x21, signs):
    """ZYZ angles (tb, ta, tc) of a rotation with middle angle tb (away from its
    singularity), one entry per sign of the middle angle."""
    atan2 = math.atan2
    return [(g * tb, atan2(g * x12, g * x02), atan2(g * x21, -g * x20)) for g in signs]


def shift_into_limits(arm, q) -> None:
    for i in range(7):
        if arm.needs_shift[i] and not arm.lo[i] <= q[i] <= arm.hi[i]:
            for k in (1.0, -1.0):
                if arm.lo[i] <= q[i] + k * TWO_PI <= arm.hi[i]:
                    q[i] += k * TWO_PI
                    break


def _zyz_singular(arm, x22, first, hint, M):
    """ZYZ angles at the singularity (sin theta_b ~ 0), where only the sum
    (theta_b = 0) or the difference (theta_b = pi) is defined; theta_a comes from the
    hint (0 without one). One entry, flag +1, in canonical units."""
    ta = 0.0 if hint is None else arm.sigma[first] * hint[first]
    if x22 > 0.0:
        tb = 0.0
        tc = math.atan2(M[1][0], M[0][0]) - ta
    else:
        tb = math.pi
        tc = ta - math.atan2(-M[1][0], -M[0][0])
    return [(tb, wrap(ta), wrap(tc))]


def _R03_full(c1v, s1v, cb, sb, cp, sp, cg, sg):
    M = rz(c1v, s1v) @ ry(cb, sb) @ rz(cp, sp) @ ry(cg, -sg)
    return M.tolist()


def _R47_full(arm, c1v, s1v, cb, sb, cp, sp, c_4, s_4, cg, sg, Rb):
    R04 = rz(c1v, s1v) @ ry(cb, sb) @ rz(cp, sp) @ ry(c_4 * cg + s_4 * sg, s_4 * cg - c_4 * sg)
    R = np.array(Rb, float).reshape(3, 3)
    if not arm.tool_identity_rotation:
        R = R @ arm.R_7T.T
    return (R04.T @ R).tolist()
