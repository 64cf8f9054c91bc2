"""The QP peer's tick (NEO's velocity dampers) from the arm's own kinematics, compiled,
solved by DAQP with a persistent, warm-started workspace.

One tick of the velocity damper QP (systems.qp_controller states the problem) needs the
tip's Jacobian and, per arm segment and perceived point within the influence distance,
one damper row n^T J_c(q). Computed through pydrake, that is a pose and a Jacobian call
per row (about 50 us each here); but the arm is an S-R-S chain whose joint axes the
analytic kinematics already knows: joints 1-3 turn about axes through the shoulder S,
joint 4 through the elbow E, joints 5-7 through the wrist W, and the axis of joint i is
column i of the product of the joint rotations before it (z, y, z, y, z, y, z in the
canonical frames, times the joint's sign sigma_i). A point c carried by the link after
joint j moves with dc/dq_i = z_i x (c - o_i) for i <= j, o_i a point of axis i. So
`joint_axes` gives (o_i, z_i) for all seven joints at once and `damper_rows` (numba) all
rows of a tick in one call; the tip's spatial Jacobian is [z_i; z_i x (p_T - o_i)].

The QP itself is small and dense (qdot, the task slack, one slack per damper row), so a
dense active-set solver fits it: DAQP, with one workspace for the life of the system
(fixed size: a slack and a row for every possible damper, unused ones unbounded; the
cost's Hessian constant, so factored once) updated each tick, so that each solve starts
from the last tick's active set.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from srs_drake.core.known_world import FIXED_PAIRS, SEGMENTS, world_contacts
from srs_drake.core.so3 import compiled_rotation_log

# DAQP's infinity: bounds at or beyond it are absent.
INF = 1e30


def qp_budget(arm, params) -> tuple[np.ndarray, np.ndarray]:
    """(v_max, a_max) of the QP peer: the arm's velocity limits, and its acceleration
    limits or QpParams.acceleration when that is set (> 0)."""
    v_max = np.asarray(arm.velocity_limits, float)
    if params.acceleration > 0.0:
        return v_max, np.full(7, float(params.acceleration))
    return v_max, np.asarray(arm.acceleration_limits, float)


# numba's matrix products call BLAS through scipy, which the package does not need
# otherwise: the kernels multiply their 3-vectors and 3x3 matrices by hand.
@njit(cache=True)
def vec_dot(a, b):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit(cache=True)
def _mat_vec(A, v):
    out = np.empty(3)
    for i in range(3):
        out[i] = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]
    return out


@njit(cache=True)
def mat_mat(A, B):
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return out


class ArmAxes:
    """The joint axes of one S-R-S arm, its constants bound once: at(q) is (o (7, 3): a
    point on each joint axis, z (7, 3): each axis times sigma_i, both in the world frame;
    P (4, 3): S, E, W, T; R_WT)."""

    def __init__(self, arm):
        self._constants = (
            np.asarray(arm.sigma, float),
            float(arm.d_bs),
            float(arm.a_se),
            float(arm.d_se),
            float(arm.a_ew),
            float(arm.d_ew),
            np.asarray(arm.p_7T, float),
            np.asarray(arm.R_7T, float),
            np.asarray(arm.R_WB, float),
            np.asarray(arm.p_WB, float),
        )

    @property
    def constants(self) -> tuple:
        return self._constants

    def at(self, q):
        return joint_axes(np.asarray(q, float), *self._constants)


@njit(cache=True)
def joint_axes(q, sigma, d_bs, a_se, d_se, a_ew, d_ew, p_7T, R_7T, R_WB, p_WB):
    R = R_WB.copy()
    R03, R04 = np.eye(3), np.eye(3)
    z = np.empty((7, 3))
    for i in range(7):
        t = sigma[i] * q[i]
        c, s = math.cos(t), math.sin(t)
        rot = np.zeros((3, 3))
        if i % 2 == 0:  # about z
            rot[0, 0], rot[0, 1], rot[1, 0], rot[1, 1], rot[2, 2] = c, -s, s, c, 1.0
            z[i] = sigma[i] * R[:, 2]
        else:  # about y
            rot[0, 0], rot[0, 2], rot[2, 0], rot[2, 2], rot[1, 1] = c, s, -s, c, 1.0
            z[i] = sigma[i] * R[:, 1]
        R = mat_mat(R, rot)
        if i == 2:
            R03 = R.copy()
        elif i == 3:
            R04 = R.copy()
    S = p_WB + _mat_vec(R_WB, np.array([0.0, 0.0, d_bs]))
    E = S + _mat_vec(R03, np.array([a_se, 0.0, d_se]))
    W = E + _mat_vec(R04, np.array([-a_ew, 0.0, d_ew]))
    T = W + _mat_vec(R, p_7T)
    o = np.empty((7, 3))
    for i in range(7):
        o[i] = S if i < 3 else (E if i == 3 else W)
    P = np.empty((4, 3))
    P[0], P[1], P[2], P[3] = S, E, W, T
    return o, z, P, mat_mat(R, R_7T)


@njit(cache=True)
def tip_jacobian(o, z, p_T):
    """The tip's spatial Jacobian [omega; v] (6, 7) in the world frame."""
    J = np.empty((6, 7))
    for i in range(7):
        r = p_T - o[i]
        J[0:3, i] = z[i]
        J[3, i] = z[i, 1] * r[2] - z[i, 2] * r[1]
        J[4, i] = z[i, 2] * r[0] - z[i, 0] * r[2]
        J[5, i] = z[i, 0] * r[1] - z[i, 1] * r[0]
    return J


@njit(cache=True)
def damper_rows(o, z, P, radii, points, found, v_o, use_velocity, d_i, d_s, gain):
    """The active damper rows of one tick: (rows (3k, 7) with the first `count` used,
    bounds (3k,), count, the least perceived surface distance). Row order: point by
    point, segment by segment (S-E, E-W, W-T)."""
    k = points.shape[0]
    rows = np.zeros((3 * k, 7))
    bounds = np.full(3 * k, np.inf)
    count, d_min = 0, np.inf
    for i in range(k):
        if not found[i]:
            continue
        p = points[i]
        for seg in range(3):
            a, b, joint, part = (
                SEGMENTS[seg][0],
                SEGMENTS[seg][1],
                SEGMENTS[seg][2],
                SEGMENTS[seg][3],
            )
            ab = P[b] - P[a]
            L2 = vec_dot(ab, ab)
            t = 0.0 if L2 <= 0.0 else min(1.0, max(0.0, vec_dot(p - P[a], ab) / L2))
            c = P[a] + t * ab
            gap = p - c
            dist = math.sqrt(vec_dot(gap, gap))
            d = dist - radii[part]
            d_min = min(d_min, d)
            if d >= d_i or dist < 1e-9:
                continue
            n = gap / dist
            for j in range(joint + 1):
                r = c - o[j]
                zj = z[j]
                # n . (z_j x r)
                rows[count, j] = (
                    n[0] * (zj[1] * r[2] - zj[2] * r[1])
                    + n[1] * (zj[2] * r[0] - zj[0] * r[2])
                    + n[2] * (zj[0] * r[1] - zj[1] * r[0])
                )
            bound = gain * (d - d_s) / (d_i - d_s)
            if use_velocity:
                bound += vec_dot(n, v_o[i])
            bounds[count] = bound
            count += 1
    return rows, bounds, count, d_min


@njit(cache=True)
def joint_box(q, qdot_prev, q_lower, q_upper, v_max, a_max, period, influence, safety, gain):
    """The qdot box of one tick: the velocity limits, the joint-position dampers
    (qdot_i <= gain (q_max - q - safety) / (influence - safety) within influence of a
    limit, likewise below) and the acceleration bound |qdot - qdot_prev| <= a_max period,
    which wins where a damper asks for more: (lower, upper)."""
    lower, upper = np.empty(7), np.empty(7)
    span = influence - safety
    for i in range(7):
        step = a_max[i] * period
        lo_reach, hi_reach = qdot_prev[i] - step, qdot_prev[i] + step
        lo, hi = max(-v_max[i], lo_reach), min(v_max[i], hi_reach)
        to_upper, to_lower = q_upper[i] - q[i], q[i] - q_lower[i]
        if to_upper < influence:
            hi = min(hi, gain * (to_upper - safety) / span)
        if to_lower < influence:
            lo = max(lo, -gain * (to_lower - safety) / span)
        hi = min(max(hi, lo_reach), hi_reach)
        lo = min(max(lo, lo_reach), hi_reach)
        lower[i], upper[i] = min(lo, hi), hi
    return lower, upper


@njit(cache=True)
def _clip_norm(v, limit):
    norm = math.sqrt(vec_dot(v, v))
    return v * (limit / norm) if norm > limit else v


def arm_constants(arm, radii, v_max, a_max) -> np.ndarray:
    """The arm's part of a compiled tick's constants (68): the S-R-S chain (sigma, d_bs,
    a_se, d_se, a_ew, d_ew, p_7T, R_7T, R_WB, p_WB), the capsule radii (4), q_lower,
    q_upper, v_max, a_max (7 each)."""
    return np.concatenate(
        [
            np.asarray(arm.sigma, float),
            [arm.d_bs, arm.a_se, arm.d_se, arm.a_ew, arm.d_ew],
            np.asarray(arm.p_7T, float),
            np.asarray(arm.R_7T, float).ravel(),
            np.asarray(arm.R_WB, float).ravel(),
            np.asarray(arm.p_WB, float),
            np.asarray(radii, float),
            np.asarray(arm.q_lower, float),
            np.asarray(arm.q_upper, float),
            np.asarray(v_max, float),
            np.asarray(a_max, float),
        ]
    )


def tick_constants(arm, radii, v_max, a_max, qp, v_tip, null_cost) -> np.ndarray:
    """The constants of tick_rows as one float array (a numba call types each argument
    on every call: one array is the cheapest to pass): the S-R-S chain (sigma, d_bs,
    a_se, d_se, a_ew, d_ew, p_7T, R_7T, R_WB, p_WB), the capsule radii (4), q_lower,
    q_upper, v_max, a_max (7 each), then the QP's: influence and safety distance,
    damper gain, task gain, tip speed and angular speed, null gain, period, joint
    influence, safety and gain, and mu (the null-space cost)."""
    return np.concatenate(
        [
            arm_constants(arm, radii, v_max, a_max),
            [
                qp.influence_distance,
                qp.safety_distance,
                qp.damper_gain,
                qp.task_gain,
                v_tip[0],
                v_tip[1],
                qp.null_gain,
                qp.period,
                qp.joint_influence,
                qp.joint_safety,
                qp.joint_gain,
                null_cost,
            ],
        ]
    ).astype(float)


@njit(cache=True)
def world_damper_rows(o, z, P, radii, base, world, fixed, d_i, d_s, gain, A, bu, first, bound_at):
    """The known world's damper rows (core.known_world's contacts: the floor and the base
    column when `fixed`, each declared box always), written into rows first.. of A and
    bounds bound_at.. of bu (one slot per contact, an inactive one unbounded):
    n^T J_c qdot <= gain (d - d_s) / (d_i - d_s), n from the arm's point toward the world
    body. Returns the least world distance."""
    if not fixed and world[1] == 0.0:  # nothing known: every slot inactive
        A[first : first + FIXED_PAIRS, :7] = 0.0
        bu[bound_at : bound_at + FIXED_PAIRS] = INF
        return np.inf
    seg, s, d, n = world_contacts(P, radii, base, world)
    d_min = np.inf
    for j in range(d.shape[0]):
        A[first + j, :7] = 0.0
        bu[bound_at + j] = INF
        if j < FIXED_PAIRS and not fixed:
            continue
        d_min = min(d_min, d[j])
        if d[j] >= d_i:
            continue
        a, b, joint = SEGMENTS[seg[j]][0], SEGMENTS[seg[j]][1], SEGMENTS[seg[j]][2]
        point = P[a] + s[j] * (P[b] - P[a])
        for i in range(joint + 1):
            r = point - o[i]
            zi = z[i]
            # -n . (z_i x r): the point's speed toward the world body
            A[first + j, i] = -(
                n[j, 0] * (zi[1] * r[2] - zi[2] * r[1])
                + n[j, 1] * (zi[2] * r[0] - zi[0] * r[2])
                + n[j, 2] * (zi[0] * r[1] - zi[1] * r[0])
            )
        bu[bound_at + j] = gain * (d[j] - d_s) / (d_i - d_s)
    return d_min


@njit(cache=True)
def tick_rows(
    q, qdot_prev, task_pose, q_ref, points, found, v_o, use_velocity, c, world, fixed, f, A, bu, bl
):
    """Everything of one tick but the solve, in one compiled call: the tip's Jacobian J,
    the twist nu toward the task pose, qdot_ref, the damper rows, the known world's rows
    (world_damper_rows; world from core.known_world.world_array) and the qdot box,
    written into DAQP's arrays f, A, bu, bl (DaqpDamperQp's); c from tick_constants.
    Returns (rows, bounds, count, d_min, lower, upper): the obstacle rows and the least
    perceived distance."""
    sigma = c[0:7]
    d_bs, a_se, d_se, a_ew, d_ew = c[7], c[8], c[9], c[10], c[11]
    p_7T, R_7T = c[12:15], c[15:24].reshape(3, 3)
    R_WB, p_WB = c[24:33].reshape(3, 3), c[33:36]
    radii, q_lower, q_upper, v_max, a_max = c[36:40], c[40:47], c[47:54], c[54:61], c[61:68]
    d_i, d_s, gain, task_gain, v_p, v_r = c[68], c[69], c[70], c[71], c[72], c[73]
    null_gain, period, j_i, j_s, j_g, mu = c[74], c[75], c[76], c[77], c[78], c[79]
    o, z, P, R_tip = joint_axes(
        q, sigma, d_bs, a_se, d_se, a_ew, d_ew, p_7T, np.ascontiguousarray(R_7T), R_WB, p_WB
    )
    J = tip_jacobian(o, z, P[3])
    E = mat_mat(np.ascontiguousarray(task_pose[3:12]).reshape(3, 3), R_tip.T.copy())
    log = compiled_rotation_log(
        (E[0, 0], E[0, 1], E[0, 2], E[1, 0], E[1, 1], E[1, 2], E[2, 0], E[2, 1], E[2, 2])
    )
    nu = np.empty(6)
    nu[:3] = _clip_norm(task_gain * np.array([log[0], log[1], log[2]]), v_r)
    nu[3:] = _clip_norm(task_gain * (task_pose[0:3] - P[3]), v_p)
    qdot_ref = np.minimum(np.maximum(null_gain * (q_ref - q), -v_max), v_max)
    rows, bounds, count, d_min = damper_rows(
        o, z, P, radii, points, found, v_o, use_velocity, d_i, d_s, gain
    )
    lower, upper = joint_box(q, qdot_prev, q_lower, q_upper, v_max, a_max, period, j_i, j_s, j_g)
    n, k3 = f.shape[0], rows.shape[0]
    f[:7] = -mu * qdot_ref
    A[:6, :7] = J
    A[6 : 6 + k3, :7] = rows
    bu[:7], bl[:7] = upper, lower
    bu[n : n + 6] = nu
    bl[n : n + 6] = nu
    bu[n + 6 : n + 6 + k3] = INF
    bu[n + 6 : n + 6 + count] = bounds[:count]
    world_damper_rows(
        o, z, P, radii, c[33:36], world, fixed, d_i, d_s, gain, A, bu, 6 + k3, n + 6 + k3
    )
    return rows, bounds, count, d_min, lower, upper


class DaqpTaskQp:
    """A dense QP over y = [x (7), delta (6), sigma (m)] in one persistent DAQP workspace,
    the form both reactive QPs share (the QP peer's over joint velocities, the path
    barrier's over joint accelerations):

        min 1/2 y^T diag(h) y + f^T y
        s.t. J x + delta = task (6 equalities), simple bounds on y,
             rows_j x + slack_sign sigma_j within [lower_j, upper_j] (unused rows unbounded)

    h is constant (DAQP factors it once, at setup); each tick the caller writes f, the
    rows and the bounds into `problem`, and DAQP starts from the last tick's active set.
    sigma >= 0 is set here; solve() returns (x, sigma, ok)."""

    EQUALITY = 5  # DAQP's sense: active and immutable

    def __init__(self, x_cost, task_cost, slack_costs, slack_sign: float):
        import daqp

        slack_costs = np.asarray(slack_costs, float)
        self.m = slack_costs.shape[0]
        self.n = 13 + self.m
        self._H = np.diag(
            np.r_[np.full(7, float(x_cost)), np.full(6, float(task_cost)), slack_costs]
        )
        self._f = np.zeros(self.n)
        rows = 6 + self.m
        self._A = np.zeros((rows, self.n))
        self._A[:6, 7:13] = np.eye(6)
        self._A[6:, 13:] = slack_sign * np.eye(self.m)
        self._upper = np.full(self.n + rows, INF)
        self._lower = np.full(self.n + rows, -INF)
        self._lower[13 : self.n] = 0.0  # sigma >= 0
        self._sense = np.zeros(self.n + rows, dtype=np.int32)
        self._sense[self.n : self.n + 6] = self.EQUALITY
        self._model = daqp.Model()
        self._ready = False

    @property
    def problem(self) -> tuple:
        """The arrays a tick fills: (f, A, upper, lower)."""
        return self._f, self._A, self._upper, self._lower

    def solve(self):
        """Solves the problem as the tick left it: (x, sigma, ok)."""
        if not self._ready:
            self._model.setup(self._H, self._f, self._A, self._upper, self._lower, self._sense)
            self._ready = True
        else:
            self._model.update(f=self._f, A=self._A, bupper=self._upper, blower=self._lower)
        y, _, exitflag, _ = self._model.solve()
        y = np.asarray(y, float)
        ok = exitflag > 0 and math.isfinite(float(y @ y))
        return y[:7], y[13:], ok


class DaqpDamperQp(DaqpTaskQp):
    """The damper QP (a DaqpTaskQp) over y = [qdot (7), delta (6), sigma (3k)]:

            min 1/2 (lambda + mu) |qdot|^2 - mu qdot_ref^T qdot + 1/2 w |delta|^2
                + 1/2 w_s |sigma|^2
            s.t. J qdot + delta = nu (the tip's twist), lower <= qdot <= upper, sigma >= 0,
                 A qdot - sigma <= ub (the active damper rows; the others unbounded)

    with 3 k obstacle rows, then `world` rows of the known world (one per contact of
    core.known_world, the same slack weight).

        tick_rows writes f, the constraint rows and the bounds into `problem`; solve() returns
        (qdot, sigma, ok)."""

    def __init__(
        self, num_points: int, velocity_cost, null_cost, slack_cost, damper_slack_cost, world=0
    ):
        m = 3 * int(num_points) + int(world)
        super().__init__(
            velocity_cost + null_cost, slack_cost, np.full(m, float(damper_slack_cost)), -1.0
        )
