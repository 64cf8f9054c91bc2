"""The known world: what every method but the paper's RVG knows without seeing it, and
the closest points of the arm's segments to it, compiled.

Three kinds of body, all static:

- the floor, the plane z = floor_z (the scene's floor is at z = 0);
- the arm's own base column, the segment from the base to the shoulder S (its radius the
  shoulder part's capsule radius);
- the scenario's declared boxes (core.obstacle_path.BoxSpec: a table beside the arm, a
  shelf), each a centre c, a rotation R_WB and half extents h.

`world_array` packs them into one float array (a compiled call takes one array cheaply):
[floor_z, number of boxes, then per box R_WB (9, row-major), c (3), h (3)].

`world_contacts` gives, for the arm's points P = (S, E, W, T) and capsule radii, one contact
per pair a method keeps a row for, in a fixed order (WORLD_PAIRS = 5 + 3 per box): the
upper arm, the forearm and the hand against the floor (the lowest point of each segment);
the forearm and the hand against the base column (the upper arm is jointed to it); each
segment against each box. A contact is (segment, s along it, surface distance d, the
unit normal n from the world body toward the arm point). d is negative when the capsule
enters the body.

The segment-box distance is exact: the signed distance of a point to a convex body is a
convex function of the point, so along a segment it is convex in the segment's parameter,
and a golden-section search on [0, 1] finds its minimum (48 steps: the parameter to 1e-10).
The point-box signed distance in the box's frame: with q = |p| - h, |max(q, 0)| outside
and max_i q_i (negative) inside; its normal the gradient (inside: the nearest face's).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from srs_drake.core.geometry import dot3, segment_closest

# The arm's segments: (first point, second point, the joint whose child link carries the
# segment, the part whose capsule radius it has): shoulder-elbow, elbow-wrist, wrist-tip.
SEGMENTS = ((0, 1, 2, 1), (1, 2, 4, 2), (2, 3, 6, 3))
# Contacts without boxes: 3 against the floor, 2 against the base column.
FIXED_PAIRS = 5
_PHI = 0.5 * (math.sqrt(5.0) - 1.0)
_STEPS = 48


def world_array(floor_z: float, boxes=()) -> np.ndarray:
    """The known world as one array (module docstring); boxes: BoxSpec entries."""
    rows = [float(floor_z), float(len(boxes))]
    for box in boxes:
        rows += list(np.asarray(box.rotation(), float).ravel())
        rows += [float(x) for x in box.position]
        rows += [0.5 * float(x) for x in box.size]
    return np.asarray(rows, float)


def world_pairs(world: np.ndarray) -> int:
    """The number of contacts world_contacts returns for this world array."""
    return FIXED_PAIRS + 3 * int(world[1])


@njit(cache=True)
def _local_distance(x, y, z, h):
    """The signed distance of the point (x, y, z) of the box's frame to the box."""
    qx, qy, qz = abs(x) - h[0], abs(y) - h[1], abs(z) - h[2]
    ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
    outside = math.sqrt(ox * ox + oy * oy + oz * oz)
    return outside if outside > 0.0 else max(qx, qy, qz)


@njit(cache=True)
def point_box(p, R, c, h):
    """(signed distance, outward unit normal, world frame) of point p to the box (R, c,
    h)."""
    local = np.empty(3)
    for i in range(3):
        local[i] = R[0, i] * (p[0] - c[0]) + R[1, i] * (p[1] - c[1]) + R[2, i] * (p[2] - c[2])
    q = np.abs(local) - h
    out = np.maximum(q, 0.0)
    norm = math.sqrt(dot3(out, out))
    n_local = np.zeros(3)
    if norm > 0.0:
        d = norm
        for i in range(3):
            n_local[i] = math.copysign(out[i] / norm, local[i])
    else:
        face = 0
        for i in range(1, 3):
            if q[i] > q[face]:
                face = i
        d = q[face]
        n_local[face] = math.copysign(1.0, local[face])
    n = np.empty(3)
    for i in range(3):
        n[i] = R[i, 0] * n_local[0] + R[i, 1] * n_local[1] + R[i, 2] * n_local[2]
    return d, n


@njit(cache=True)
def segment_box(a, b, R, c, h):
    """(s, signed distance, outward normal) of the point a + s (b - a), s in [0, 1], of
    the segment nearest the box (module docstring). The search runs in the box's frame on
    scalars (a tick calls it per segment and box)."""
    ax = R[0, 0] * (a[0] - c[0]) + R[1, 0] * (a[1] - c[1]) + R[2, 0] * (a[2] - c[2])
    ay = R[0, 1] * (a[0] - c[0]) + R[1, 1] * (a[1] - c[1]) + R[2, 1] * (a[2] - c[2])
    az = R[0, 2] * (a[0] - c[0]) + R[1, 2] * (a[1] - c[1]) + R[2, 2] * (a[2] - c[2])
    ux = R[0, 0] * (b[0] - a[0]) + R[1, 0] * (b[1] - a[1]) + R[2, 0] * (b[2] - a[2])
    uy = R[0, 1] * (b[0] - a[0]) + R[1, 1] * (b[1] - a[1]) + R[2, 1] * (b[2] - a[2])
    uz = R[0, 2] * (b[0] - a[0]) + R[1, 2] * (b[1] - a[1]) + R[2, 2] * (b[2] - a[2])
    lo, hi = 0.0, 1.0
    x1 = hi - _PHI * (hi - lo)
    x2 = lo + _PHI * (hi - lo)
    f1 = _local_distance(ax + x1 * ux, ay + x1 * uy, az + x1 * uz, h)
    f2 = _local_distance(ax + x2 * ux, ay + x2 * uy, az + x2 * uz, h)
    for _ in range(_STEPS):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - _PHI * (hi - lo)
            f1 = _local_distance(ax + x1 * ux, ay + x1 * uy, az + x1 * uz, h)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + _PHI * (hi - lo)
            f2 = _local_distance(ax + x2 * ux, ay + x2 * uy, az + x2 * uz, h)
    best = 0.5 * (lo + hi)
    d = _local_distance(ax + best * ux, ay + best * uy, az + best * uz, h)
    for s in (0.0, 1.0):  # a minimum at an end is found exactly
        d_s = _local_distance(ax + s * ux, ay + s * uy, az + s * uz, h)
        if d_s < d:
            best, d = s, d_s
    return best, d, point_box(a + best * (b - a), R, c, h)[1]


@njit(cache=True)
def segments_box(A, B, R, c, h):
    """(M,): the signed distance of each segment [A[m], B[m]] to the box (R, c, h), as
    segment_box's (a batch: the oracle's constraints for every sample and link)."""
    out = np.empty(A.shape[0])
    for m in range(A.shape[0]):
        out[m] = segment_box(A[m], B[m], R, c, h)[1]
    return out


@njit(cache=True)
def world_contacts(P, radii, base, world):
    """The contacts of the module docstring: (seg (m,) int, s (m,), d (m,), n (m, 3)),
    m = world_pairs(world); P (4, 3) the points S, E, W, T, radii the capsule radii of
    the shoulder, upper arm, forearm and hand, base the base column's foot."""
    nb = int(world[1])
    m = FIXED_PAIRS + 3 * nb
    seg_out = np.empty(m, np.int64)
    s_out, d_out, n_out = np.empty(m), np.empty(m), np.zeros((m, 3))
    floor_z = world[0]
    for j in range(3):  # each segment's lowest point against the floor
        a, b, part = P[SEGMENTS[j][0]], P[SEGMENTS[j][1]], SEGMENTS[j][3]
        s = 0.0 if a[2] <= b[2] else 1.0
        seg_out[j], s_out[j] = j, s
        d_out[j] = min(a[2], b[2]) - radii[part] - floor_z
        n_out[j, 2] = 1.0
    for j in range(2):  # the forearm and the hand against the base column
        row, seg = 3 + j, 1 + j
        a, b, part = P[SEGMENTS[seg][0]], P[SEGMENTS[seg][1]], SEGMENTS[seg][3]
        s, t = segment_closest(a, b, base, P[0])
        gap = a + s * (b - a) - (base + t * (P[0] - base))
        dist = math.sqrt(dot3(gap, gap))
        seg_out[row], s_out[row] = seg, s
        d_out[row] = dist - radii[part] - radii[0]
        if dist > 1e-12:
            n_out[row] = gap / dist
        else:
            n_out[row, 0] = 1.0
    for k in range(nb):
        off = 2 + 15 * k
        R = np.ascontiguousarray(world[off : off + 9]).reshape(3, 3)
        c, h = world[off + 9 : off + 12], world[off + 12 : off + 15]
        for j in range(3):
            row = FIXED_PAIRS + 3 * k + j
            a, b, part = P[SEGMENTS[j][0]], P[SEGMENTS[j][1]], SEGMENTS[j][3]
            s, d, n = segment_box(a, b, R, c, h)
            seg_out[row], s_out[row] = j, s
            d_out[row] = d - radii[part]
            n_out[row] = n
    return seg_out, s_out, d_out, n_out
