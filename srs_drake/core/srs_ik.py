"""The closed-form IK of one pose at a given arm angle psi: one compiled kernel.

With M = Rz(theta1v) Ry(beta) the reference shoulder frame (M e_z = u_SW),
Rot(u_SW, psi) M = M Rz(psi), hence R03 = M Rz(psi) Ry(-gamma) and
R04 = M Rz(psi) Ry(theta4 - gamma), with gamma = atan2(v_x, v_z) of
v = l_se + Ry(theta4) l_ew; only the ten entries of R03 and R47 = R04^T R07 that the ZYZ
extraction reads are formed.

Why compiled, and why numba: the kernel runs at 1 kHz in the IK system, nine times per
RVG update in the feasibility search and millions of times in the batch IK of campaigns and
feasible-psi scans, where interpreter overhead would dominate its few hundred floating
point operations. numba compiles this one source (no Python copy beside a compiled
copy that could drift apart) to machine code at first use and caches the result next to the
module, so the README's plain `pip install` builds nothing and every platform with a numba
wheel works. `solve_pose` also checks its inputs (finite, a rotation to 1e-6) and returns an
error code instead of raising; kinematics.SrsArm turns the codes into exceptions with the
messages of ik_common, and srs_ik_batch loops the same kernel over many poses.

The kernel reads the arm from one float array (`kernel_constants`, laid out by the indices
below) and writes the solutions into `out` (8 rows: seven angles, then the solution's code
2 k + w: k its branch's index in ik_common.BRANCHES, w = 1 if within the joint limits).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from srs_drake.core.ik_common import (
    ELBOW_MERGE_TOLERANCE,
    REACH_TOLERANCE,
    SINGULAR_JOINT_TOLERANCE,
    SINGULAR_REFERENCE_TOLERANCE,
    wrap,
)

# Layout of the constants array.
W_T, D_BS, L_SE, L_EW, C4_OFF, C4_DEN = 0, 3, 4, 5, 6, 7
A_SE, A_EW, D_SE, D_EW, COS_DELTA, SIN_DELTA = 8, 9, 10, 11, 12, 13
SIGMA, TOOL_IDENTITY, R_7T, BASE_IDENTITY, R_WB, P_WB = 14, 21, 22, 31, 32, 41
LOWER, UPPER, NEEDS_SHIFT, ANY_SHIFT, DELTA = 44, 51, 58, 65, 66
N_CONSTANTS = 67

# branch argument of solve_pose: an index into BRANCHES, or one of these.
ALL_BRANCHES = -1  # every solution, merged branches once
# The branch of the hint: srs_fk.branch_flags(arm, hint) computed inside the kernel, so
# that ik_nearest is one compiled call.
HINT_BRANCH = -2

# flags of solve_pose, or-ed.
HAS_HINT = 1  # hint holds 7 angles (else it is not read)
NEAREST = 2  # a range beyond (-pi, pi]: the representative nearest to the hint
CHECK = 4  # refuse NaN/inf and a matrix that is not a rotation (off for trusted inputs)

# Return codes below zero.
UNREACHABLE = -1
SINGULAR_REFERENCE = -2
NOT_FINITE = -3
NOT_A_ROTATION = -4
HINT_NOT_FINITE = -5

ROTATION_TOLERANCE = 1e-6  # the orthonormality error accepted in a target rotation
TWO_PI = 2.0 * math.pi
_wrap = njit(cache=True)(wrap)  # ik_common.wrap, compiled from its source


def kernel_constants(arm) -> np.ndarray:
    """The arm as the kernel reads it (see the layout above)."""
    c = np.zeros(N_CONSTANTS)
    c[W_T : W_T + 3] = arm.w_T
    c[D_BS], c[L_SE], c[L_EW] = arm.d_bs, arm.L_se, arm.L_ew
    c[C4_OFF], c[C4_DEN] = arm.L_se**2 + arm.L_ew**2, 2.0 * arm.L_se * arm.L_ew
    c[A_SE], c[A_EW], c[D_SE], c[D_EW] = arm.a_se, arm.a_ew, arm.d_se, arm.d_ew
    c[COS_DELTA], c[SIN_DELTA], c[DELTA] = arm.cos_delta, arm.sin_delta, arm.delta
    c[SIGMA : SIGMA + 7] = arm.sigma
    c[TOOL_IDENTITY] = float(arm.tool_identity_rotation)
    c[R_7T : R_7T + 9] = arm.R_7T.ravel()
    c[BASE_IDENTITY] = float(arm.base_identity)
    c[R_WB : R_WB + 9] = arm.R_WB.ravel()
    c[P_WB : P_WB + 3] = arm.p_WB
    c[LOWER : LOWER + 7] = arm.lo
    c[UPPER : UPPER + 7] = arm.hi
    c[NEEDS_SHIFT : NEEDS_SHIFT + 7] = arm.needs_shift
    c[ANY_SHIFT] = float(arm.any_shift)
    return c


@njit(cache=True)
def _chain(c1v, s1v, cb, sb, cp, sp, ce, se):
    """Rz(theta1v) Ry(beta) Rz(psi) Ry(e) as 9 floats, row-major (ce, se: cos, sin of e)."""
    # Rz(c1v, s1v) Ry(cb, sb)
    a = np.array([c1v * cb, -s1v, c1v * sb, s1v * cb, c1v, s1v * sb, -sb, 0.0, cb])
    # ... Rz(cp, sp)
    b = np.array(
        [
            a[0] * cp + a[1] * sp,
            -a[0] * sp + a[1] * cp,
            a[2],
            a[3] * cp + a[4] * sp,
            -a[3] * sp + a[4] * cp,
            a[5],
            a[6] * cp + a[7] * sp,
            -a[6] * sp + a[7] * cp,
            a[8],
        ]
    )
    # ... Ry(ce, se)
    return np.array(
        [
            b[0] * ce - b[2] * se,
            b[1],
            b[0] * se + b[2] * ce,
            b[3] * ce - b[5] * se,
            b[4],
            b[3] * se + b[5] * ce,
            b[6] * ce - b[8] * se,
            b[7],
            b[6] * se + b[8] * ce,
        ]
    )


@njit(cache=True)
def _zyz_singular(c, x22, first, hint, has_hint, m00, m10):
    """ZYZ angles at the singularity (sin theta_b ~ 0), where only the sum
    (theta_b = 0) or the difference (theta_b = pi) is defined; theta_a comes from the
    hint (0 without one). Canonical units."""
    ta = c[SIGMA + first] * hint[first] if has_hint else 0.0
    if x22 > 0.0:
        tb = 0.0
        tc = math.atan2(m10, m00) - ta
    else:
        tb = math.pi
        tc = ta - math.atan2(-m10, -m00)
    return tb, _wrap(ta), _wrap(tc)


@njit(cache=True)
def rotation_check_error(R):
    """How far the 3x3 R is from a rotation, as the IK measures it: columns 1 and 3 unit
    and orthogonal, and column 3 = column 1 x column 2 (the sum of the six defects)."""
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    return (
        abs(r00 * r00 + r10 * r10 + r20 * r20 - 1.0)
        + abs(r02 * r02 + r12 * r12 + r22 * r22 - 1.0)
        + abs(r00 * r02 + r10 * r12 + r20 * r22)
        + abs(r10 * r21 - r20 * r11 - r02)
        + abs(r20 * r01 - r00 * r21 - r12)
        + abs(r00 * r11 - r10 * r01 - r22)
    )


@njit(cache=True)
def _check_inputs(R, p, psi, hint, has_hint):
    """NOT_FINITE, HINT_NOT_FINITE, NOT_A_ROTATION (rotation_check_error beyond
    ROTATION_TOLERANCE), or 0."""
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    total = r00 + r01 + r02 + r10 + r11 + r12 + r20 + r21 + r22 + p[0] + p[1] + p[2] + psi
    if total - total != 0.0:
        return NOT_FINITE
    if has_hint:
        h = hint[0] + hint[1] + hint[2] + hint[3] + hint[4] + hint[5] + hint[6]
        if h - h != 0.0:
            return HINT_NOT_FINITE
    err = rotation_check_error(R)
    if not err <= ROTATION_TOLERANCE:
        return NOT_A_ROTATION
    return 0


@njit(cache=True)
def solve_pose(c, R, p, psi, branch, hint, flags, out):
    """IK of the tip pose (R, p) (world frame) at arm angle psi into out (8 x 8).

    branch: an index into BRANCHES, ALL_BRANCHES or HINT_BRANCH. hint (7 angles, read only
    with HAS_HINT in flags) resolves theta1 (theta5) at a shoulder (wrist) singularity.
    Returns the number of solutions written, or a negative code.

    Long by design, the one function over 80 lines: one closed-form kernel, kept in one
    piece so that its algebra reads top to bottom. Its stages share some forty scalar
    locals (the pose in base and wrist coordinates, the columns of M Rz(psi), the seven
    dot products of R47, the elbow's cos/sin, the singular-case angles), which compiled
    helpers would take as argument lists of a dozen floats and hand back as tuples, for
    no clearer reading and a risk of swapping two of them; and the kernel runs at 1 kHz
    and millions of times in batches, where every call boundary numba cannot inline
    costs. The shoulder loop (i2) and the wrist loop (i6) are the same ZYZ extraction on
    different locals (theta1-3 from R03, theta5-7 from R47): the `duplicates` tool's known
    pair in this module, kept written out for the same reasons.
    """
    sqrt, atan2 = math.sqrt, math.atan2
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    px, py, pz = p[0], p[1], p[2]
    has_hint = flags & HAS_HINT != 0
    nearest = flags & NEAREST != 0
    if flags & CHECK:
        code = _check_inputs(R, p, psi, hint, has_hint)
        if code < 0:
            return code
    if c[BASE_IDENTITY] == 0.0:  # to base coordinates: R_WB^T R, R_WB^T (p - p_WB)
        B = c[R_WB : R_WB + 9]
        a00 = B[0] * r00 + B[3] * r10 + B[6] * r20
        a01 = B[0] * r01 + B[3] * r11 + B[6] * r21
        a02 = B[0] * r02 + B[3] * r12 + B[6] * r22
        a10 = B[1] * r00 + B[4] * r10 + B[7] * r20
        a11 = B[1] * r01 + B[4] * r11 + B[7] * r21
        a12 = B[1] * r02 + B[4] * r12 + B[7] * r22
        a20 = B[2] * r00 + B[5] * r10 + B[8] * r20
        a21 = B[2] * r01 + B[5] * r11 + B[8] * r21
        a22 = B[2] * r02 + B[5] * r12 + B[8] * r22
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = a00, a01, a02, a10, a11, a12, a20, a21, a22
        dx, dy, dz = px - c[P_WB], py - c[P_WB + 1], pz - c[P_WB + 2]
        px = B[0] * dx + B[3] * dy + B[6] * dz
        py = B[1] * dx + B[4] * dy + B[7] * dz
        pz = B[2] * dx + B[5] * dy + B[8] * dz
    wx, wy, wz = c[W_T], c[W_T + 1], c[W_T + 2]
    # Wrist point: W = p_tip - R_tip w_T.
    xs = px - (r00 * wx + r01 * wy + r02 * wz)
    ys = py - (r10 * wx + r11 * wy + r12 * wz)
    zs = pz - (r20 * wx + r21 * wy + r22 * wz) - c[D_BS]
    if c[TOOL_IDENTITY] == 0.0:  # R07 = R_tip R_7T^T
        T = c[R_7T : R_7T + 9]
        a00 = r00 * T[0] + r01 * T[1] + r02 * T[2]
        a01 = r00 * T[3] + r01 * T[4] + r02 * T[5]
        a02 = r00 * T[6] + r01 * T[7] + r02 * T[8]
        a10 = r10 * T[0] + r11 * T[1] + r12 * T[2]
        a11 = r10 * T[3] + r11 * T[4] + r12 * T[5]
        a12 = r10 * T[6] + r11 * T[7] + r12 * T[8]
        a20 = r20 * T[0] + r21 * T[1] + r22 * T[2]
        a21 = r20 * T[3] + r21 * T[4] + r22 * T[5]
        a22 = r20 * T[6] + r21 * T[7] + r22 * T[8]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = a00, a01, a02, a10, a11, a12, a20, a21, a22
    r2 = xs * xs + ys * ys
    L2 = r2 + zs * zs
    c4 = (L2 - c[C4_OFF]) / c[C4_DEN]
    if c4 > 1.0 or c4 < -1.0:
        if not -1.0 - REACH_TOLERANCE <= c4 <= 1.0 + REACH_TOLERANCE:
            return UNREACHABLE
        c4 = 1.0 if c4 > 0.0 else -1.0
    L = sqrt(L2)
    if r2 <= (SINGULAR_REFERENCE_TOLERANCE * L) ** 2 or L == 0.0:
        return SINGULAR_REFERENCE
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

    sig = c[SIGMA : SIGMA + 7]
    s2, s4, s6 = sig[1], sig[3], sig[5]
    sa = sqrt((1.0 - c4) * (1.0 + c4))
    # The requested branches: elbow signs g4, and middle-angle signs g2 (shoulder), g6.
    if branch == HINT_BRANCH:
        G2 = 1.0 if hint[1] >= 0.0 else -1.0
        G4 = 1.0 if _wrap(hint[3] - s4 * c[DELTA]) >= 0.0 else -1.0
        G6 = 1.0 if hint[5] >= 0.0 else -1.0
    elif branch >= 0:
        G4 = 1.0 if branch < 4 else -1.0
        G2 = 1.0 if branch % 4 < 2 else -1.0
        G6 = 1.0 if branch % 2 == 0 else -1.0
    else:
        G2 = G4 = G6 = 0.0
    if branch == ALL_BRANCHES:
        n4 = 1 if 1.0 - abs(c4) <= ELBOW_MERGE_TOLERANCE else 2
        n26 = 2
        g4_first, g2_first, g6_first = s4, 1.0, 1.0
    else:
        n4 = n26 = 1
        g4_first, g2_first, g6_first = s4 * G4, s2 * G2, s6 * G6
    tol2 = SINGULAR_JOINT_TOLERANCE * SINGULAR_JOINT_TOLERANCE
    open_elbow = 0.0 < sa
    cd, sd = c[COS_DELTA], c[SIN_DELTA]
    a_se, a_ew, d_se, d_ew = c[A_SE], c[A_EW], c[D_SE], c[D_EW]
    count = 0
    for i4 in range(n4):
        g4 = g4_first if i4 == 0 else -g4_first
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
        a20 = cg * n1z + sg * uz
        # R47: R47[0,2] = b02, R47[1,2] = n2r3, R47[2,*] = (b20, b21, b22).
        b02 = cf * n1r3 - sf * ur3
        b22 = sf * n1r3 + cf * ur3
        b20 = sf * n1r1 + cf * ur1
        b21 = sf * n1r2 + cf * ur2
        ss2 = a02 * a02 + a12 * a12
        ss6 = b02 * b02 + n2r3 * n2r3
        shoulder_singular = not ss2 > tol2
        wrist_singular = not ss6 > tol2
        t2s = t1s = t3s = t6s = t5s = t7s = tb2 = tb6 = 0.0
        # atan2(sin, cos) rather than acos: exact to round-off also near theta2 = 0.
        if shoulder_singular:
            M = _chain(c1v, s1v, cb, sb, cp, sp, cg, -sg)
            t2s, t1s, t3s = _zyz_singular(c, a22, 0, hint, has_hint, M[0], M[3])
            ns = 1
        else:
            tb2 = atan2(sqrt(ss2), a22)
            ns = n26
        if wrist_singular:
            R04 = _chain(c1v, s1v, cb, sb, cp, sp, cf, sf)
            # R47[0][0], R47[1][0] = (R04^T R07)[0][0], [1][0]
            m00 = R04[0] * r00 + R04[3] * r10 + R04[6] * r20
            m10 = R04[1] * r00 + R04[4] * r10 + R04[7] * r20
            t6s, t5s, t7s = _zyz_singular(c, b22, 4, hint, has_hint, m00, m10)
            nw = 1
        else:
            tb6 = atan2(sqrt(ss6), b22)
            nw = n26
        # GC4 = sign(wrap(q4 - sigma4 delta)) = sigma4 g4, or +1 when merged.
        flag4 = s4 * g4 if open_elbow else 1.0
        for i2 in range(ns):
            if shoulder_singular:
                t2, t1, t3 = t2s, t1s, t3s
            else:
                g = g2_first if i2 == 0 else -g2_first
                t2, t1, t3 = g * tb2, atan2(g * a12, g * a02), atan2(g * n2z, -g * a20)
            q2 = s2 * t2
            for i6 in range(nw):
                if wrist_singular:
                    t6, t5, t7 = t6s, t5s, t7s
                else:
                    g = g6_first if i6 == 0 else -g6_first
                    t6, t5, t7 = g * tb6, atan2(g * n2r3, g * b02), atan2(g * b21, -g * b20)
                q6 = s6 * t6
                row = out[count]
                row[0], row[1], row[2], row[3] = sig[0] * t1, q2, sig[2] * t3, q4
                row[4], row[5], row[6] = sig[4] * t5, q6, sig[6] * t7
                if c[ANY_SHIFT] != 0.0:
                    _shift_into_limits(c, row)
                    if nearest and has_hint:
                        _nearest_representative(c, row, hint)
                within = 1.0
                for j in range(7):
                    if not c[LOWER + j] <= row[j] <= c[UPPER + j]:
                        within = 0.0
                f2 = 0 if q2 >= 0.0 else 2
                f4 = 0 if flag4 > 0.0 else 4
                f6 = 0 if q6 >= 0.0 else 1
                row[7] = 2 * (f4 + f2 + f6) + within
                count += 1
    return count


@njit(cache=True)
def solve_matrix(c, M, psi, branch, hint, flags, out):
    """solve_pose of a 4x4 homogeneous tip pose M (RigidTransform.GetAsMatrix4())."""
    return solve_pose(c, M[:3, :3], M[:3, 3], psi, branch, hint, flags, out)


@njit(cache=True)
def _shift_into_limits(c, q):
    """A joint whose range reaches beyond (-pi, pi]: the representative within its limits."""
    for i in range(7):
        if c[NEEDS_SHIFT + i] != 0.0 and not c[LOWER + i] <= q[i] <= c[UPPER + i]:
            for k in (1.0, -1.0):
                if c[LOWER + i] <= q[i] + k * TWO_PI <= c[UPPER + i]:
                    q[i] += k * TWO_PI
                    break


@njit(cache=True)
def _nearest_representative(c, q, hint):
    """On an arm with a range beyond (-pi, pi]: each angle more than pi from the hint
    becomes its representative nearest to the hint, if that one is within the limits or
    the angle itself is not."""
    for i in range(7):
        x = q[i]
        if hint[i] - x > math.pi or x - hint[i] > math.pi:
            cand = x + TWO_PI * round((hint[i] - x) / TWO_PI)
            if c[LOWER + i] <= cand <= c[UPPER + i] or not c[LOWER + i] <= x <= c[UPPER + i]:
                q[i] = cand
