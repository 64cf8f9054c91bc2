"""The escape plan: the path barrier's short-horizon plan (barrier.plan: escape).

Every plan period, candidate goal configurations are rolled out over a short horizon
against the obstacle's predicted motion, and the best one becomes the barrier filter's
reference (systems.path_barrier). A candidate is the task's tip pose moved by an offset
(none, or `escape_offset` along one of six directions: across the obstacle's motion both
ways, along it, against it, and up and down) at an arm angle psi (the task's, the current
one, the last plan's, and every 2 pi / escape_psi_candidates): the analytic IK on the
current branch gives its configuration, or nothing (out of reach, beyond the joint limits
less joint_margin).

Beside them, retreat goals (retreat_goals): the arm's point nearest the obstacle's
predicted paths moved straight away from them by escape_offset and twice that, the tip
free (where the threatened link is near the shoulder, no tip offset or arm angle moves
it far).

The rollout is the closed loop the barrier filter is asked to follow: from the arm's
configuration and commanded velocity, qdd = clip(kp (q_goal - q) - kd v, +-a_max), the
speed within v_max, integrated every `escape_step` for `escape_horizon` seconds. At each
step the arm's three segments (capsules of the arm's radii) are measured against every
perceived point moved at its tracked velocity (bounded by obstacle_speed_max) for the
perception latency plus the step's time: a time-indexed test (where the obstacle will be
when the link is there), not the whole path against the whole motion. The elbow, the
wrist and the tip must stay above the floor (floor_height + floor_margin); a rollout that
goes below counts that depth as its clearance.

The score of a candidate is clear_enough less escape_weight times the root-mean-square
of its rollout's
shortfall below clear_enough from `escape_react` seconds on, the shortfall at time t
weighed exp(-t / escape_discount) (a least clearance would let an early close pass that
no candidate can change hide every later difference; the discount lets a long horizon
see a slow obstacle coming without a fast one's far future, certain to cross every
candidate, drowning what happens first), less
psi_cost per radian from the task's arm angle, offset_cost per metre of tip offset, and,
unless it returns toward the task (a smaller offset and an arm angle between the last
plan's and the task's), psi_change_cost per radian from the last plan and offset_cost per
metre from the last offset. The last plan's goal is itself a candidate, rolled out afresh
from the current state, and is kept unless another scores psi_hysteresis better: a plan
commits to a side. For escape_dwell seconds after a change of goal, a new one replaces it
only if the kept goal's rollout collides where the new one's does not (the tracked
velocity is noisy at camera rate, and each change of side spends the budget anew). With
no obstacle in view the plan is the task itself.

The tracker's velocity is low-pass filtered, so a new track's lags the obstacle's (its
first frame has none): for `escape_young` seconds after a point is first found, the
rollout tests the tracked velocity and escape_speed_scale times it, the worse of the two.
"""

import math

import numpy as np
from numba import njit

from srs_drake.core.barrier_qp import chain_axes, segment_closest
from srs_drake.core.known_world import SEGMENTS
from srs_drake.core.srs_ik import HAS_HINT, solve_pose

__all__ = [
    "arm_points_into",
    "best_escape",
    "escape_candidates",
    "escape_directions",
    "retreat_goals",
    "rollout_clearance",
]

# Directions of the tip offsets: none, then the six of escape_directions.
NUM_DIRECTIONS = 7


@njit(cache=True)
def _unit(x):
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    return x / n if n > 1e-9 else x * 0.0


@njit(cache=True)
def _cross(a, b):
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@njit(cache=True)
def escape_directions(points, found, v_o, p_tip):
    """(7, 3): no offset, then away from the obstacle's line across its motion, the
    other way across it, along its motion, against it, up and down. The motion is the
    found points' mean velocity (or the direction from them to the tip when they stand
    still)."""
    u = np.zeros(3)
    centre = np.zeros(3)
    count = 0
    for i in range(points.shape[0]):
        if found[i]:
            u += v_o[i]
            centre += points[i]
            count += 1
    out = np.zeros((NUM_DIRECTIONS, 3))
    out[5, 2], out[6, 2] = 1.0, -1.0
    if count == 0:
        return out
    centre /= count
    w = p_tip - centre
    if math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) < 1e-3:
        u = w.copy()
    u = _unit(u)
    across = _unit(w - (w[0] * u[0] + w[1] * u[1] + w[2] * u[2]) * u)
    if across[0] == 0.0 and across[1] == 0.0 and across[2] == 0.0:
        across = _unit(_cross(u, np.array([0.0, 0.0, 1.0])))
    out[1], out[2], out[3], out[4] = across, -across, u, -u
    return out


@njit(cache=True)
def escape_candidates(ik_c, branch, q, R, p, psis, offsets):
    """Goal configurations (len(psis) * len(offsets), 7) and their validity: the tip at
    p + offset with orientation R, at each arm angle, on `branch` (hinted by q)."""
    n = psis.shape[0] * offsets.shape[0]
    Q = np.zeros((n, 7))
    ok = np.zeros(n, np.bool_)
    out = np.empty((8, 8))
    for j in range(offsets.shape[0]):
        target = p + offsets[j]
        for i in range(psis.shape[0]):
            c = j * psis.shape[0] + i
            count = solve_pose(ik_c, R, target, psis[i], branch, q, HAS_HINT, out)
            if count > 0:
                good = True
                for a in range(7):
                    if not math.isfinite(out[0, a]):
                        good = False
                Q[c] = out[0, :7]
                ok[c] = good
    return Q, ok


@njit(cache=True)
def retreat_goals(q, c, points, found, v_o, reach, speed_max, lengths, lo, hi):
    """Goals (len(lengths), 7) that move the arm's point nearest the obstacle's predicted
    paths (each found point along its velocity, bounded by speed_max, for `reach`
    seconds) straight away from them by each length: damped least squares on the joints
    up to that point's link, the tip free, within [lo, hi]. NaN rows when nothing is
    found."""
    out = np.full((lengths.shape[0], 7), np.nan)
    o, z, P, _ = chain_axes(q, c)
    radii = c[36:40]
    best, seg_b, s_b = np.inf, -1, 0.0
    x_b, u_b = np.zeros(3), np.zeros(3)
    for i in range(points.shape[0]):
        if not found[i]:
            continue
        u = v_o[i].copy()
        speed = math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
        if speed > speed_max:
            u *= speed_max / speed
        end = points[i] + reach * u
        for seg in range(3):
            a_idx, b_idx = SEGMENTS[seg][0], SEGMENTS[seg][1]
            s, t = segment_closest(P[a_idx], P[b_idx], points[i], end)
            cp = P[a_idx] + s * (P[b_idx] - P[a_idx])
            x = points[i] + t * (end - points[i])
            d = math.sqrt(((cp - x) ** 2).sum()) - radii[SEGMENTS[seg][3]]
            if d < best:
                best, seg_b, s_b, x_b, u_b = d, seg, s, x, u
    if seg_b < 0:
        return out
    a_idx, b_idx, joint = SEGMENTS[seg_b][0], SEGMENTS[seg_b][1], SEGMENTS[seg_b][2]
    c0 = P[a_idx] + s_b * (P[b_idx] - P[a_idx])
    n = _unit(c0 - x_b)
    if n[0] == 0.0 and n[1] == 0.0 and n[2] == 0.0:
        n = _unit(_cross(u_b, np.array([0.0, 0.0, 1.0])))
    for k in range(lengths.shape[0]):
        target = c0 + lengths[k] * n
        qk = q.copy()
        for _ in range(6):
            o, z, P, _ = chain_axes(qk, c)
            cp = P[a_idx] + s_b * (P[b_idx] - P[a_idx])
            J = np.zeros((3, 7))
            for j in range(joint + 1):
                J[:, j] = _cross(z[j], cp - o[j])
            e = target - cp
            dq = _damped_step(J, e, 1e-3)
            qk = np.minimum(np.maximum(qk + dq, lo), hi)
        out[k] = qk
    return out


@njit(cache=True)
def _damped_step(J, e, damping):
    """J^T (J J^T + damping I)^-1 e for a (3, 7) J, by hand: numba's matrix products and
    solves call BLAS and LAPACK through scipy, which the package does not need otherwise."""
    M = np.empty((3, 3))
    for r in range(3):
        for k in range(3):
            acc = 0.0
            for j in range(7):
                acc += J[r, j] * J[k, j]
            M[r, k] = acc + (damping if r == k else 0.0)
    # the symmetric 3 x 3 inverse by cofactors (M is positive definite)
    c00 = M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]
    c01 = M[1, 2] * M[2, 0] - M[1, 0] * M[2, 2]
    c02 = M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]
    det = M[0, 0] * c00 + M[0, 1] * c01 + M[0, 2] * c02
    inv = np.empty((3, 3))
    inv[0, 0], inv[1, 0], inv[2, 0] = c00 / det, c01 / det, c02 / det
    inv[0, 1] = (M[0, 2] * M[2, 1] - M[0, 1] * M[2, 2]) / det
    inv[1, 1] = (M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]) / det
    inv[2, 1] = (M[0, 1] * M[2, 0] - M[0, 0] * M[2, 1]) / det
    inv[0, 2] = (M[0, 1] * M[1, 2] - M[0, 2] * M[1, 1]) / det
    inv[1, 2] = (M[0, 2] * M[1, 0] - M[0, 0] * M[1, 2]) / det
    inv[2, 2] = (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]) / det
    y = np.empty(3)
    for r in range(3):
        y[r] = inv[r, 0] * e[0] + inv[r, 1] * e[1] + inv[r, 2] * e[2]
    dq = np.empty(7)
    for j in range(7):
        dq[j] = J[0, j] * y[0] + J[1, j] * y[1] + J[2, j] * y[2]
    return dq


@njit(cache=True)
def _point_segment(x, P, a, b):
    """The distance from x to the segment P[a] P[b]."""
    d0, d1, d2 = P[b, 0] - P[a, 0], P[b, 1] - P[a, 1], P[b, 2] - P[a, 2]
    r0, r1, r2 = x[0] - P[a, 0], x[1] - P[a, 1], x[2] - P[a, 2]
    L = d0 * d0 + d1 * d1 + d2 * d2
    s = (r0 * d0 + r1 * d1 + r2 * d2) / L if L > 1e-14 else 0.0
    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    e0, e1, e2 = r0 - s * d0, r1 - s * d1, r2 - s * d2
    return math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)


@njit(cache=True)
def arm_points_into(q, c, R, P):
    """The points S, E, W, T of configuration q into P (4, 3), R (3, 3) a work array:
    chain_axes' P without its allocations (the rollout's inner loop)."""
    sigma, d_bs, a_se, d_se, a_ew, d_ew = c[0:7], c[7], c[8], c[9], c[10], c[11]
    for r in range(3):
        for k in range(3):
            R[r, k] = c[24 + 3 * r + k]  # R_WB
    for r in range(3):
        P[0, r] = c[33 + r] + R[r, 2] * d_bs
    for i in range(7):
        t = sigma[i] * q[i]
        cs, sn = math.cos(t), math.sin(t)
        if i % 2 == 0:  # about z: columns 0 and 1 turn
            for r in range(3):
                x, y = R[r, 0], R[r, 1]
                R[r, 0], R[r, 1] = cs * x + sn * y, -sn * x + cs * y
        else:  # about y: columns 0 and 2 turn
            for r in range(3):
                x, y = R[r, 0], R[r, 2]
                R[r, 0], R[r, 2] = cs * x - sn * y, sn * x + cs * y
        if i == 2:  # R03: the elbow from the shoulder
            for r in range(3):
                P[1, r] = P[0, r] + R[r, 0] * a_se + R[r, 2] * d_se
        elif i == 3:  # R04: the wrist from the elbow
            for r in range(3):
                P[2, r] = P[1, r] - R[r, 0] * a_ew + R[r, 2] * d_ew
    for r in range(3):
        P[3, r] = P[2, r] + R[r, 0] * c[12] + R[r, 1] * c[13] + R[r, 2] * c[14]


@njit(cache=True)
def rollout_clearance(q, v, q_goal, c, points, found, v_o, pr, floor_z, after, enough):
    """(the least clearance (m), its root-mean-square shortfall below `enough` (m)) from
    time `after` on of the rollout toward q_goal (module docstring);
    pr = (kp, kd, step, horizon, latency, speed_max, speed_scale, discount): the
    shortfall at time t weighs exp(-t / discount) (no discount at 0)."""
    kp, kd, step, horizon, latency, speed_max = pr[0], pr[1], pr[2], pr[3], pr[4], pr[5]
    scale, discount = pr[6], pr[7]
    radii, v_max, a_max = c[36:40], c[54:61], c[61:68]
    k = points.shape[0]
    u = np.zeros((k, 3))
    for i in range(k):
        s = math.sqrt(v_o[i, 0] ** 2 + v_o[i, 1] ** 2 + v_o[i, 2] ** 2)
        u[i] = v_o[i] * (speed_max / s) if s > speed_max else v_o[i]
    qk, vk = q.copy(), v.copy()
    work, P = np.empty((3, 3)), np.empty((4, 3))
    least, shortfall, counted = np.inf, 0.0, 0.0
    t = 0.0
    steps = int(math.ceil(horizon / step))
    for _ in range(steps):
        for j in range(7):
            a = kp * (q_goal[j] - qk[j]) - kd * vk[j]
            a = min(max(a, -a_max[j]), a_max[j])
            vk[j] = min(max(vk[j] + a * step, -v_max[j]), v_max[j])
            qk[j] += vk[j] * step
        t += step
        if t < after:
            continue
        arm_points_into(qk, c, work, P)
        best = np.inf
        for i in range(k):
            if not found[i]:
                continue
            for f in (1.0, scale):
                x = points[i] + (latency + t) * f * u[i]
                for seg in range(3):
                    a_idx, b_idx, part = SEGMENTS[seg][0], SEGMENTS[seg][1], SEGMENTS[seg][3]
                    d = _point_segment(x, P, a_idx, b_idx) - radii[part]
                    best = min(best, d)
        for m in range(1, 4):
            best = min(best, P[m, 2] - max(radii[m], radii[min(m + 1, 3)]) - floor_z)
        least = min(least, best)
        w = math.exp(-t / discount) if discount > 0.0 else 1.0
        if best < enough:
            shortfall += w * (enough - best) ** 2
        counted += w
    return least, math.sqrt(shortfall / counted) if counted > 0.0 else 0.0


@njit(cache=True)
def best_escape(q, v, Q, ok, psi_c, offset_c, c, points, found, v_o, pr, floor_z, after, costs):
    """(index of the best candidate, its clearance score, its score): candidates Q (n, 7)
    with validity ok, arm angles psi_c (n,) and tip offset lengths offset_c (n,), the last
    row the last plan's goal; costs = (clear_enough, psi_cost, offset_cost,
    psi_change_cost, hysteresis, psi_task, psi_last, offset_last, the shortfall's
    weight)."""
    clear_enough, psi_cost, offset_cost, change_cost = costs[0], costs[1], costs[2], costs[3]
    hysteresis, psi_task, psi_last, offset_last = costs[4], costs[5], costs[6], costs[7]
    weight = costs[8]
    last = Q.shape[0] - 1
    best, best_value, best_clear = -1, -np.inf, -np.inf
    kept_value, kept_clear = -np.inf, -np.inf
    for ci in range(Q.shape[0]):
        if not ok[ci]:
            continue
        psi, off = psi_c[ci], offset_c[ci]
        _, short = rollout_clearance(
            q, v, Q[ci], c, points, found, v_o, pr, floor_z, after, clear_enough
        )
        clear = clear_enough - weight * short
        a = (psi - psi_task + math.pi) % (2.0 * math.pi) - math.pi
        b = (psi_last - psi_task + math.pi) % (2.0 * math.pi) - math.pi
        d_last = abs((psi - psi_last + math.pi) % (2.0 * math.pi) - math.pi)
        returning = a * b >= 0.0 and abs(a) <= abs(b) and off <= offset_last + 1e-9
        change = 0.0 if returning else change_cost * d_last + offset_cost * abs(off - offset_last)
        value = clear - psi_cost * abs(a) - offset_cost * off - change
        if ci == last:
            kept_value, kept_clear = value, clear
        elif value > best_value:
            best, best_value, best_clear = ci, value, clear
    if ok[last] and (best < 0 or kept_value > best_value - hysteresis):
        return last, kept_clear, kept_value
    return best, best_clear, best_value
