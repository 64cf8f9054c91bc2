"""The path barrier's tick: joint accelerations within the arm's budget from a dense QP
whose barrier rows keep each arm segment off the obstacle's predicted path, the floor and
the arm's base column, compiled and solved by DAQP with a persistent workspace.

The problem of one tick (decision y = [qdd (7), delta (6), sigma (m)]):

    min  1/2 lambda |qdd|^2 + 1/2 mu |qdd - qdd_null|^2 + 1/2 w |delta|^2
         + 1/2 sum_j w_j sigma_j^2
    s.t. J qdd + delta = a_task - Jdot v             (the tip's acceleration task)
         g_j qdd + sigma_j >= b_j, sigma_j >= 0      (barrier row j, when active)
         lo <= qdd <= hi                             (the acceleration, speed and joint
                                                      limit box)

with q the measured configuration and v the commanded joint velocity.

Barrier rows. For an arm segment (shoulder-elbow, elbow-wrist, wrist-tip, each a capsule
of the arm's collision radius) and another body (a perceived obstacle point's predicted
path, the floor, the base column), d is their surface distance, n the unit normal from
the other body's closest point to the segment's closest point c, and g = n^T J_c(q) the
row of c's translational Jacobian along n, so that d_dot = g v and
d_ddot = g qdd + n^T (Jdot_c v). A link closing at speed u needs u^2 / (2 a_n) to stop,
a_n the acceleration the box can give c along n (a share `braking_share` of
sum_i |g_i| a_max,i, the rest left to the task and the other rows). So the closing speed
allowed at distance d is

    u_max(d) = min(gamma (d - d_s), sqrt(2 a_n (d - d_s)))      (d >= d_s)
    d_dot_min(d) = -u_max(d), and gamma (d_s - d) > 0 below d_s (move apart),

linear near d_s (no chattering at the boundary), the braking parabola further out; and
the row asks the closing speed to return above it at rate kappa:
g qdd >= kappa (d_dot_min(d) - d_dot) - n^T (Jdot_c v). A row exists while d is below
the influence distance d_i.

The obstacle's predicted path. A perceived point p with tracked velocity u (bounded by
`obstacle_speed_max`) sweeps the segment from p (where it was last seen) to
p + u (latency + horizon) over the perception latency and the horizon. Its distance to an
arm segment is the distance between two segments, so the normal is perpendicular to the
path where the path passes the link: a link in the way is pushed out of the path, not
along it (receding along the path cannot outrun an obstacle that is faster than the
link). The path moves with the point: d_dot = g v - n^T u (n is across the path where
the closest point is inside it, so only its ends' motion counts); as the obstacle stops
its path shrinks to the point. The obstacle reaches a path point at parameter t only
after tau = t (latency + horizon) - latency: the link has that long to get clear, so the
row counts the distance as d + escape_speed tau (the part of a path that crosses the arm
far ahead of the obstacle, often never reached since obstacles stop, does not spend the
budget before the near part). No row asks for more than the box can give along n
(sum_i |g_i| a_max,i): an impossible row would take the budget from those that can hold.

Beside each path row, a row against the point itself (point_rows): its normal from the
point, its velocity u in the closing speed (d_dot = g v - n^T u). Where the obstacle
stops at the arm (as it often does) moving away from where it is helps; where it flies
on, moving out of its path does: the QP weighs both.

The late tier (late_share > 0). The braking parabola above, with a small share of the
box, starts a row early: it moves the link while the obstacle is far, before it is known
whether that was needed, and at full weight it takes the tip off its task to do so. With
the tier each obstacle row has a twin after the world rows, with the same normal and the
bound of the last moment: the parabola of late_share (1: the whole box along n), the gain
late_gain and the boundary late_safety_distance; below that boundary it asks to move apart
no faster than its row does, so a twin never asks more than its row. The twin's slack
weighs slack_cost, the row's early_slack_cost: the row now trades against the tip's task
(an early move the task can make up for), the twin holds.

The hidden depth. A depth camera sees an obstacle's near side only, so a perceived point
lies on the obstacle's surface facing the camera and the obstacle reaches behind it, away
from the camera. A link behind the point (on the far side of it along the ray from the
camera through it) may therefore be closer to the obstacle than the point says: with
`hidden_depth` h and the cameras at c_j, an obstacle row's distance is d - h share, share
= min over the cameras of clip((x - o) . u_j / h, 0, 1), x the link's closest point, o the
other body's, u_j the unit ray from c_j through the perceived point. A link in front of
the point for any one camera keeps d (that camera saw the gap); the ramp keeps d
continuous as a link moves behind. h = 0 (the default) is the perceived distance.

The floor (z = floor_height + floor_margin) and the base column (from the base to the
shoulder) are the known world: rows for the elbow, wrist and tip against the floor, and
for the forearm and hand segments against the base column, with a larger slack weight
than the obstacle rows (the obstacle's rows yield first when not all can hold). Each box
a scenario declares adds a row per segment (core.known_world's closest points; floor_margin
kept from it too).

Jdot v terms by a central second difference of the material points (and of J v for the
tip) along v: exact to O(eps^2), three kinematics calls instead of a derivative.

The box: |qdd| <= a_max; the speed after one period within v_max; and each joint's
braking distance to its limits (less joint_margin): the speed allowed toward a limit at
distance r is sqrt(2 braking_share a_max r).
"""

import math

import numpy as np
from numba import njit

from srs_drake.core.barrier_params import BarrierParams
from srs_drake.core.damper_qp import (
    INF,
    DaqpTaskQp,
    arm_constants,
    joint_axes,
    mat_mat,
    tip_jacobian,
    vec_dot,
)
from srs_drake.core.geometry import segment_closest, segment_distance
from srs_drake.core.known_world import FIXED_PAIRS, SEGMENTS, world_contacts
from srs_drake.core.so3 import compiled_rotation_log

__all__ = [
    "BarrierParams",
    "DaqpBarrierQp",
    "WORLD_ROWS",
    "barrier_constants",
    "barrier_tick",
    "chain_axes",
    "elbow_clearance",
    "obstacle_paths",
    "segment_closest",
    "segment_distance",
]


# Barrier rows after the 6 k obstacle rows (3 k against the points' paths, 3 k against the
# points): elbow, wrist and tip against the floor, then
# the forearm and the hand against the base column.
WORLD_ROWS = 5
# The finite-difference step (s) of the Jdot v terms.
_EPS = 1e-3


@njit(cache=True)
def _row(o, z, joint, c, n):
    """n^T J_c for the material point c of the link after `joint`: (7,)."""
    g = np.zeros(7)
    for j in range(joint + 1):
        r = c - o[j]
        zj = z[j]
        g[j] = (
            n[0] * (zj[1] * r[2] - zj[2] * r[1])
            + n[1] * (zj[2] * r[0] - zj[0] * r[2])
            + n[2] * (zj[0] * r[1] - zj[1] * r[0])
        )
    return g


@njit(cache=True)
def _allowed_rate(d, d_s, gamma, a_n):
    """d_dot_min(d): the least d_dot the barrier allows at distance d (module docstring)."""
    if d < d_s:
        return gamma * (d_s - d)
    room = d - d_s
    return -min(gamma * room, math.sqrt(2.0 * a_n * room))


@njit(cache=True)
def obstacle_paths(points, found, v_o, speed_max, reach):
    """Each perceived point's predicted path (k, 2, 3): from the point to the point moved
    by its velocity (bounded by speed_max) for `reach` seconds; found points only."""
    k = points.shape[0]
    paths = np.zeros((k, 2, 3))
    for i in range(k):
        if not found[i]:
            continue
        u = v_o[i]
        speed = math.sqrt(vec_dot(u, u))
        if speed > speed_max:
            u = u * (speed_max / speed)
        paths[i, 0] = points[i]
        paths[i, 1] = points[i] + reach * u
    return paths


@njit(cache=True)
def elbow_clearance(P, radii, paths, found, floor_z):
    """The least surface distance of the upper arm and the forearm's half at the elbow
    (points P: S, E, W, T; the parts the arm angle moves) to the predicted paths, and
    the elbow's height above floor_z (both m)."""
    best = np.inf
    mid = 0.5 * (P[1] + P[2])  # the forearm's half at the wrist moves little with psi
    for i in range(paths.shape[0]):
        if not found[i]:
            continue
        d = segment_distance(P[0], P[1], paths[i, 0], paths[i, 1]) - radii[1]
        best = min(best, d, segment_distance(P[1], mid, paths[i, 0], paths[i, 1]) - radii[2])
    return best, P[1, 2] - max(radii[1], radii[2]) - floor_z


def barrier_constants(arm, radii, v_max, a_max, p, v_tip, cameras=()) -> np.ndarray:
    """The constants of barrier_tick as one float array: the S-R-S chain (as
    damper_qp.tick_constants), the capsule radii (4), q_lower, q_upper, v_max, a_max,
    BarrierParams' numbers in the order barrier_tick reads them, then the cameras'
    positions (their count, then x, y, z each: where the hidden depth is measured from)."""
    cameras = np.asarray(cameras, float).reshape(-1, 3)
    return np.concatenate(
        [
            arm_constants(arm, radii, v_max, a_max),
            [
                p.influence_distance,
                p.safety_distance,
                p.approach_gain,
                p.braking_share,
                p.recovery_gain,
                p.latency + p.horizon,
                p.obstacle_speed_max,
                p.task_gain,
                p.task_damping,
                v_tip[0],
                v_tip[1],
                p.null_gain,
                p.null_damping,
                p.null_cost,
                p.period,
                p.floor_height + p.floor_margin,
                p.joint_margin,
                p.latency,
                p.escape_speed,
                float(p.point_rows),
                p.floor_margin,  # kept from a declared box too
                p.hidden_depth,
                p.late_share,
                p.late_gain if p.late_gain > 0.0 else p.approach_gain,
                p.late_safety_distance if p.late_safety_distance > 0.0 else p.safety_distance,
                float(cameras.shape[0]),
            ],
            cameras.ravel(),
        ]
    ).astype(float)


@njit(cache=True)
def chain_axes(q, c):
    """joint_axes (o, z, P, R_WT) at q from the chain's part of a barrier_constants array."""
    return joint_axes(
        q,
        c[0:7],
        c[7],
        c[8],
        c[9],
        c[10],
        c[11],
        c[12:15],
        np.ascontiguousarray(c[15:24]).reshape(3, 3),
        np.ascontiguousarray(c[24:33]).reshape(3, 3),
        c[33:36],
    )


@njit(cache=True)
def _clip_norm(x, limit):
    norm = math.sqrt(vec_dot(x, x))
    return x * (limit / norm) if norm > limit else x


@njit(cache=True)
def _tip_task(task_pose, v, P, R_tip, J, J_p, J_m, P_p, P_m, c):
    """The tip's task acceleration a_task - Jdot v (6: angular, then linear): the pose
    error as a velocity (task_gain, clipped to the tip's speed limits), damped toward at
    task_damping. Jdot v: the angular part from J v's central difference, the linear part
    the tip's second difference (both along v)."""
    task_gain, task_damping, v_p, v_r = c[75], c[76], c[77], c[78]
    bias = np.empty(6)
    for r in range(3):
        s_p, s_m = 0.0, 0.0
        for i in range(7):
            s_p += J_p[r, i] * v[i]
            s_m += J_m[r, i] * v[i]
        bias[r] = (s_p - s_m) / (2.0 * _EPS)
        bias[3 + r] = (P_p[3, r] - 2.0 * P[3, r] + P_m[3, r]) / (_EPS * _EPS)
    tip_velocity = np.zeros(6)
    for r in range(6):
        for i in range(7):
            tip_velocity[r] += J[r, i] * v[i]
    E = mat_mat(np.ascontiguousarray(task_pose[3:12]).reshape(3, 3), R_tip.T.copy())
    log = compiled_rotation_log(
        (E[0, 0], E[0, 1], E[0, 2], E[1, 0], E[1, 1], E[1, 2], E[2, 0], E[2, 1], E[2, 2])
    )
    v_des = np.empty(6)
    v_des[:3] = _clip_norm(task_gain * np.array([log[0], log[1], log[2]]), v_r)
    v_des[3:] = _clip_norm(task_gain * (task_pose[0:3] - P[3]), v_p)
    return task_damping * (v_des - tip_velocity) - bias


@njit(cache=True)
def _qdd_box(q, v, c):
    """(lo, hi): the qdd box of the module docstring: the acceleration, the speed after
    one period, and each joint's braking distance to its limits."""
    q_lower, q_upper, v_max, a_max = c[40:47], c[47:54], c[54:61], c[61:68]
    gamma, share, kappa = c[70], c[71], c[72]
    period, joint_margin = c[82], c[84]
    lo, hi = np.empty(7), np.empty(7)
    for i in range(7):
        lo_i = max(-a_max[i], (-v_max[i] - v[i]) / period)
        hi_i = min(a_max[i], (v_max[i] - v[i]) / period)
        brake = 2.0 * share * a_max[i]
        room = q_upper[i] - joint_margin - q[i]
        allowed = math.sqrt(brake * room) if room > 0.0 else gamma * room
        hi_i = min(hi_i, kappa * (allowed - v[i]))
        room = q[i] - q_lower[i] - joint_margin
        allowed = -math.sqrt(brake * room) if room > 0.0 else -gamma * room
        lo_i = max(lo_i, kappa * (allowed - v[i]))
        hi_i = min(max(hi_i, -a_max[i]), a_max[i])
        lo_i = min(max(lo_i, -a_max[i]), hi_i)
        lo[i], hi[i] = lo_i, hi_i
    return lo, hi


@njit(cache=True)
def _row_geometry(row, k, found, point_rows, paths, P, base, radii):
    """Barrier row `row`'s two bodies: (used, point i, segment, s along the segment, t
    along the other body, the other body's closest point, the radius between them).
    Rows 0..6k: point i's path (then the point itself) against segment seg; then the
    elbow, wrist and tip against the floor; then the forearm and the hand against the
    base column (base to shoulder)."""
    obs = 6 * k
    i, t, other = 0, 0.0, base
    if row < obs:
        i, seg = (row % (3 * k)) // 3, row % 3
        if not found[i] or (row >= 3 * k and not point_rows):
            return False, i, seg, 0.0, t, other, 0.0
        end = paths[i, 1] if row < 3 * k else paths[i, 0]
        s, t = segment_closest(P[SEGMENTS[seg][0]], P[SEGMENTS[seg][1]], paths[i, 0], end)
        other = paths[i, 0] + t * (end - paths[i, 0])
        radius = radii[SEGMENTS[seg][3]]
    elif row < obs + 3:  # each the start of a segment, the tip its end
        seg = row - obs + 1 if row - obs < 2 else 2
        s = 0.0 if row - obs < 2 else 1.0
        part = SEGMENTS[seg][3]
        radius = max(radii[part], radii[part - 1]) if s == 0.0 else radii[part]
    else:
        seg = row - obs - 2
        s, t = segment_closest(P[SEGMENTS[seg][0]], P[SEGMENTS[seg][1]], base, P[0])
        other = base + t * (P[0] - base)
        radius = radii[SEGMENTS[seg][3]] + radii[0]
    return True, i, seg, s, t, other, radius


@njit(cache=True)
def _hidden_share(point, other, seen, c):
    """How far (0 to 1, of hidden_depth) the link point `point` lies behind the obstacle
    body `other` as the cameras see the perceived point `seen`: min over the cameras of
    (point - other) . u / hidden_depth, clipped to [0, 1], u the unit ray from the camera
    through `seen`. A camera sees an obstacle's near side only, so a link on the far side
    of a seen point along every camera's ray may be closer than the point says; the ramp
    keeps the row's distance continuous. 0 without hidden_depth or cameras."""
    hidden, cams = c[89], int(c[93])
    if hidden <= 0.0 or cams == 0:
        return 0.0
    share = 1.0
    for j in range(cams):
        ray = seen - c[94 + 3 * j : 97 + 3 * j]
        norm = math.sqrt(vec_dot(ray, ray))
        if norm < 1e-9:
            return 0.0
        behind = vec_dot(point - other, ray) / (norm * hidden)
        share = min(share, max(0.0, min(1.0, behind)))
    return share


@njit(cache=True)
def barrier_tick(q, v, task_pose, q_ref, points, found, v_o, c, f, A, bu, bl, world=None):
    """Everything of one tick but the solve, written into DAQP's arrays (DaqpBarrierQp's
    problem): the tip's task, the null-space reference, the barrier rows and the qdd box.
    c from barrier_constants; world (core.known_world.world_array) adds a world row per
    segment and declared box. Returns (count of active rows, the least obstacle path
    distance, the least world distance)."""
    radii, v_max, a_max = c[36:40], c[54:61], c[61:68]
    d_i, d_s, gamma, share, kappa, reach, speed_max = c[68:75]
    null_gain, null_damping, mu, floor_z = c[79], c[80], c[81], c[83]
    latency, escape_speed, point_rows = c[85], c[86], c[87] > 0.5
    hidden, late_share, late_gain, late_d_s = c[89], c[90], c[91], c[92]
    o, z, P, R_tip = chain_axes(q, c)
    o_p, z_p, P_p, _ = chain_axes(q + _EPS * v, c)
    o_m, z_m, P_m, _ = chain_axes(q - _EPS * v, c)
    J = tip_jacobian(o, z, P[3])
    J_pm = (tip_jacobian(o_p, z_p, P_p[3]), tip_jacobian(o_m, z_m, P_m[3]))
    a_task = _tip_task(task_pose, v, P, R_tip, J, J_pm[0], J_pm[1], P_p, P_m, c)
    v_null = np.minimum(np.maximum(null_gain * (q_ref - q), -v_max), v_max)
    qdd_null = null_damping * (v_null - v)
    lo, hi = _qdd_box(q, v, c)

    k = points.shape[0]
    obs = 6 * k  # path rows, then point rows
    m = obs + WORLD_ROWS
    box_seg, box_s = np.zeros(FIXED_PAIRS, np.int64), np.zeros(FIXED_PAIRS)
    box_d, box_n = np.zeros(FIXED_PAIRS), np.zeros((FIXED_PAIRS, 3))
    if world is not None and world[1] > 0.0:  # the declared boxes' contacts, after the fixed pairs
        box_seg, box_s, box_d, box_n = world_contacts(P, radii, c[33:36], world)
        m += box_d.shape[0] - FIXED_PAIRS
    late = m  # the late tier's first slot (late_share > 0): one twin per obstacle row
    box_margin = c[88]
    n = f.shape[0]
    f[:7] = -mu * qdd_null
    A[:6, :7], A[6:, :7] = J, 0.0
    bu[:7], bl[:7] = hi, lo
    bu[n : n + 6], bl[n : n + 6] = a_task, a_task
    bl[n + 6 :], bu[n + 6 :] = -INF, INF
    paths = obstacle_paths(points, found, v_o, speed_max, reach)
    count, d_obstacle, d_world = 0, np.inf, np.inf
    base = c[33:36]
    up = np.array([0.0, 0.0, 1.0])
    for row in range(m):
        floor_row = obs <= row < obs + 3
        box_row = row - obs - WORLD_ROWS + FIXED_PAIRS  # its contact, if >= FIXED_PAIRS
        if box_row >= FIXED_PAIRS:
            used, seg, s = True, box_seg[box_row], box_s[box_row]
        else:
            used, i, seg, s, t, other, radius = _row_geometry(
                row, k, found, point_rows, paths, P, base, radii
            )
        if not used:
            continue
        a_idx, b_idx, joint = SEGMENTS[seg][0], SEGMENTS[seg][1], SEGMENTS[seg][2]
        if floor_row and row == obs:
            joint = 2  # the elbow point moves with the shoulder's joints only
        point = P[a_idx] + s * (P[b_idx] - P[a_idx])
        if box_row >= FIXED_PAIRS:
            nrm, d = box_n[box_row], box_d[box_row] - box_margin
        elif floor_row:
            nrm, d = up, point[2] - floor_z - radius
        else:
            gap = point - other
            dist = math.sqrt(vec_dot(gap, gap))
            if dist < 1e-9:
                continue  # on the other body's axis: no normal
            nrm, d = gap / dist, dist - radius
        if row < obs:
            d -= _hidden_share(point, other, paths[i, 0], c) * hidden
            d_obstacle = min(d_obstacle, d)
            # The obstacle reaches this point of its path only after tau: the link has
            # that long to get clear, worth escape_speed x tau of distance now.
            tau = max(0.0, t * reach - latency)
            d = d + escape_speed * tau
        else:
            d_world = min(d_world, d)
        if d >= d_i:
            continue
        g = _row(o, z, joint, point, nrm)
        point_p = P_p[a_idx] + s * (P_p[b_idx] - P_p[a_idx])
        point_m = P_m[a_idx] + s * (P_m[b_idx] - P_m[a_idx])
        accel = (point_p - 2.0 * point + point_m) / (_EPS * _EPS)
        a_n, rate = 0.0, 0.0
        for j in range(7):
            a_n += abs(g[j]) * a_max[j]
            rate += g[j] * v[j]
        if row < obs:  # the path's end moves with the point (interior: n is across it)
            rate -= vec_dot(nrm, (paths[i, 1] - paths[i, 0]) / reach)
        bound = kappa * (_allowed_rate(d, d_s, gamma, share * a_n) - rate) - vec_dot(nrm, accel)
        # Never ask more than the box can give along n: an impossible row would spend the
        # budget on itself, not on the rows that can still hold.
        bound = min(bound, a_n - vec_dot(nrm, accel))
        A[6 + row, :7] = g
        bl[n + 6 + row] = bound
        count += 1
        if row < obs and late_share > 0.0:
            # The late tier: the same row with the braking parabola of late_share, the
            # last moment braking at that share still holds.
            if d < late_d_s:  # apart no faster than the row asks: never above it
                late_rate = gamma * (late_d_s - d)
            else:
                late_rate = _allowed_rate(d, late_d_s, late_gain, late_share * a_n)
            late_bound = kappa * (late_rate - rate)
            late_bound = min(late_bound - vec_dot(nrm, accel), a_n - vec_dot(nrm, accel))
            A[6 + late + row, :7] = g
            bl[n + 6 + late + row] = late_bound
    return count, d_obstacle, d_world


class DaqpBarrierQp(DaqpTaskQp):
    """The barrier QP (module docstring), a DaqpTaskQp over y = [qdd (7), delta (6),
    sigma (m)], m = 6 k + WORLD_ROWS + 3 per declared box, one slot per possible row (an
    inactive row unbounded): row j is g_j qdd + sigma_j >= b_j. The obstacle rows' slack
    weighs `slack_cost`, the world rows' `world_slack_cost` (larger: the floor, the base
    and the boxes hold first). solve() returns (qdd, sigma, ok)."""

    def __init__(
        self,
        num_points,
        velocity_cost,
        null_cost,
        task_cost,
        slack_cost,
        world_slack_cost,
        boxes: int = 0,
        early_slack_cost: float | None = None,
    ):
        k = int(num_points)
        late = early_slack_cost is not None
        costs = np.r_[
            np.full(6 * k, float(early_slack_cost if late else slack_cost)),
            np.full(WORLD_ROWS + 3 * int(boxes), float(world_slack_cost)),
            np.full(6 * k if late else 0, float(slack_cost)),
        ]
        super().__init__(velocity_cost + null_cost, task_cost, costs, 1.0)
