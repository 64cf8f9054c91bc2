"""Point, segment, triangle, line and primitive distances, written once for the package.

Plain numpy: closest points for the reaction math (one point at a time), row-wise
distances for whole logs and point clouds, and the signed distances of Drake's primitive
shapes for the ground-truth clearance; the convex hulls' per-point loops are compiled
(numba).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "closest_point_on_segment",
    "closest_point_on_triangle",
    "closest_points_of_lines",
    "ConvexPolytope",
    "cross3",
    "cylinder_signed_distance",
    "dot3",
    "distance_point_to_line",
    "point_triangle_distances",
    "segment_closest",
    "segment_distance",
    "segment_distances",
    "segment_to_convex_min",
    "segment_to_convex_shapes_min",
    "sphere_signed_distance",
    "triangle_distances",
    "unit",
]


def closest_point_on_segment(a, b, p) -> np.ndarray:
    ab = b - a
    L2 = float(ab @ ab)
    if L2 < 1e-24:
        return a.copy()
    t = min(1.0, max(0.0, float((p - a) @ ab) / L2))
    return a + t * ab


def segment_distances(a, b, p) -> np.ndarray:
    """Distance of points p (N, 3) to a segment a-b: one segment (a, b of shape (3,)) for
    all points, or one per row (a, b of shape (N, 3))."""
    ab = np.asarray(b, float) - np.asarray(a, float)
    ap = p - a
    L2 = np.einsum("...i,...i->...", ab, ab)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(L2 > 0.0, np.einsum("...i,...i->...", ap, ab) / L2, 0.0)
    t = np.clip(np.nan_to_num(t), 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.sqrt(np.einsum("...i,...i->...", d, d))


def triangle_distances(a, b, c, p) -> np.ndarray:
    """|p - closest point of triangle a, b, c| row by row ((N, 3) each): the distance to
    the plane where p projects inside, else to the nearest edge."""
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=1)
    edges = np.minimum.reduce(
        [segment_distances(a, b, p), segment_distances(b, c, p), segment_distances(c, a, p)]
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        u = n / nn[:, None]
        h = np.einsum("ij,ij->i", p - a, u)
        x = p - h[:, None] * u  # projection onto the plane
        inside = np.ones(p.shape[0], bool)
        for v0, v1 in ((a, b), (b, c), (c, a)):
            inside &= np.einsum("ij,ij->i", np.cross(v1 - v0, x - v0), n) >= 0.0
    inside &= nn > 0.0
    return np.where(inside, np.abs(h), edges)


def closest_point_on_triangle(a, b, c, p) -> np.ndarray:
    """Closest point of the (filled) triangle abc to p (Ericson, Real-Time Collision
    Detection, 5.1.5); a degenerate triangle falls back to its edges."""
    ab, ac, ap = b - a, c - a, p - a
    n = cross3(ab, ac)
    if float(n @ n) < 1e-20 * max(float(ab @ ab), float(ac @ ac), 1e-30) ** 2:
        cands = [closest_point_on_segment(*s, p) for s in ((a, b), (b, c), (a, c))]
        return min(cands, key=lambda q: float((q - p) @ (q - p)))
    d1, d2 = float(ab @ ap), float(ac @ ap)
    if d1 <= 0 and d2 <= 0:
        return a.copy()
    found, d3, d4 = _vertex_or_edge(a, ab, ac, p, b, d1, d2, along_ab=True)
    if found is not None:
        return found
    vc = d1 * d4 - d3 * d2
    found, d5, d6 = _vertex_or_edge(a, ab, ac, p, c, d2, d1, along_ab=False)
    if found is not None:
        return found
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom)


def _vertex_or_edge(a, ab, ac, p, v, d_near, d_far, along_ab: bool):
    """Ericson's tests of the vertex v (b, or c) and the edge a-v of triangle a, b, c:
    (the closest point or None, ab.(p - v), ac.(p - v))."""
    s, t = float(ab @ (p - v)), float(ac @ (p - v))
    near, far = (s, t) if along_ab else (t, s)
    if near >= 0 and far <= near:
        return v.copy(), s, t
    w = d_near * far - near * d_far
    if w <= 0 and d_near >= 0 and near <= 0:
        return a + d_near / (d_near - near) * (ab if along_ab else ac), s, t
    return None, s, t


def point_triangle_distances(p, a, b, c) -> np.ndarray:
    """|p_i - closest point of triangle (a_j, b_j, c_j)| for every pair: points (N, 3),
    triangles (M, 3) each; returns (N, M). The plane distance where p projects inside
    the triangle, else the distance to its nearest edge."""

    def dot(x, y):
        return (x * y).sum(axis=-1)

    p = np.asarray(p, float)[:, None, :]
    a, b, c = (np.asarray(x, float)[None, :, :] for x in (a, b, c))
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = n / nn[..., None]
    h = dot(p - a, u)
    x = p - h[..., None] * u  # the projection onto each triangle's plane
    inside = nn > 0.0
    for v0, v1 in ((a, b), (b, c), (c, a)):
        inside = inside & (dot(np.cross(v1 - v0, x - v0), n) >= 0.0)

    def edge2(v0, v1):
        e = v1 - v0
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.clip(np.nan_to_num(dot(p - v0, e) / dot(e, e)), 0.0, 1.0)
        w = p - v0 - t[..., None] * e
        return dot(w, w)

    edges = np.sqrt(np.minimum(np.minimum(edge2(a, b), edge2(b, c)), edge2(c, a)))
    return np.where(inside, np.abs(h), edges)


class ConvexPolytope:
    """A convex polytope (a mesh's convex hull) by its boundary triangles, in its own
    frame: the signed distance of points to it, exact (negative inside).

    Inside, the distance to the boundary is the least distance to a facet plane. Outside,
    the closest point lies on a triangle whose plane has the point on its outer side (the
    point minus its projection is in the normal cone there), so only those triangles are
    measured: the plane distance where the point projects inside the triangle, else the
    distance to the triangle's nearest edge.
    """

    def __init__(self, vertices, triangles):
        self.vertices = np.asarray(vertices, float)
        triangles = np.asarray(triangles, int)
        a, b, c = (self.vertices[triangles[:, k]] for k in range(3))
        n = np.cross(b - a, c - a)  # the winding normal
        nn = np.linalg.norm(n, axis=1)
        keep = nn > 1e-14
        a, b, c, n = a[keep], b[keep], c[keep], n[keep] / nn[keep, None]
        centroid = self.vertices.mean(axis=0)
        out = np.where(np.einsum("ij,ij->i", n, a - centroid) < 0.0, -1.0, 1.0)
        self.normals = n * out[:, None]  # outward
        self.offsets = np.einsum("ij,ij->i", self.normals, a)
        # Per edge (a-b, b-c, c-a): its start, direction, squared length, and the in-plane
        # normal n x e that points into the triangle.
        self.starts = np.stack([a, b, c])
        self.edges = np.stack([b - a, c - b, a - c])
        self.lengths2 = np.einsum("kij,kij->ki", self.edges, self.edges)
        self.inward = np.cross(n[None, :, :], self.edges)

    def lower_bound(self, points: np.ndarray) -> np.ndarray:
        """The largest facet-plane distance of points (N, 3): exact inside, a lower bound
        outside."""
        return (np.atleast_2d(points) @ self.normals.T - self.offsets).max(axis=1)

    def bounds(self, points: np.ndarray):
        """(lower, upper) bounds of the signed distance of points (N, 3): the largest
        facet-plane distance (exact inside) and the distance to the nearest vertex."""
        points = np.ascontiguousarray(np.atleast_2d(np.asarray(points, float)))
        lower, upper = _polytope_bounds(points, self.normals, self.offsets, self.vertices)
        return lower, np.where(lower <= 0.0, lower, np.maximum(upper, lower))

    def signed_distance_gradient(self, points: np.ndarray):
        """(signed distance (N,), its gradient in the point (N, 3), a unit vector)."""
        return self._distances(points, None)

    def signed_distance(self, points: np.ndarray, upper=None) -> np.ndarray:
        """Signed distance of points (N, 3) in the polytope's frame. With `upper` (N,), a
        point whose lower bound is already >= upper gets that bound instead: a minimum
        over shapes is then still exact, for less work."""
        return self._distances(points, upper)[0]

    def _distances(self, points, upper):
        points = np.ascontiguousarray(np.atleast_2d(np.asarray(points, float)))
        n = points.shape[0]
        upper = np.full(n, np.inf) if upper is None else np.asarray(upper, float)
        return _polytope_distance_normal(
            points,
            np.ascontiguousarray(np.broadcast_to(upper, (n,))),
            self.normals,
            self.offsets,
            self.starts,
            self.edges,
            self.lengths2,
            self.inward,
        )


# The closest points of two segments, compiled: the barrier rows' and the known world's
# geometry (called per row at every tick).
@njit(cache=True)
def dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def _clamp01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit(cache=True)
def segment_closest(p1, q1, p2, q2):
    """The closest points of segments [p1, q1] and [p2, q2] as parameters (s, t):
    c1 = p1 + s (q1 - p1), c2 = p2 + t (q2 - p2); degenerate segments are points."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = dot3(d1, d1), dot3(d2, d2), dot3(d2, r)
    tiny = 1e-14
    if a <= tiny and e <= tiny:
        return 0.0, 0.0
    if a <= tiny:
        return 0.0, _clamp01(f / e)
    c = dot3(d1, r)
    if e <= tiny:
        return _clamp01(-c / a), 0.0
    b = dot3(d1, d2)
    denom = a * e - b * b
    s = _clamp01((b * f - c * e) / denom) if denom > tiny * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, _clamp01(-c / a)
    elif t > 1.0:
        t, s = 1.0, _clamp01((b - c) / a)
    return s, t


@njit(cache=True)
def segment_distance(p1, q1, p2, q2):
    """The distance between two segments."""
    s, t = segment_closest(p1, q1, p2, q2)
    g = p1 + s * (q1 - p1) - (p2 + t * (q2 - p2))
    return math.sqrt(dot3(g, g))


# The polytope's per-point loops, compiled (a mesh arm's near self-filter measures a
# thousand points against every link's hull on every camera frame): the same arithmetic
# as the numpy expressions they replace, without an (N, facets) temporary.
@njit(cache=True)
def _planes(x, y, z, normals, offsets, plane) -> float:
    """Writes the point's facet-plane distances into plane; returns the largest."""
    best = -np.inf
    for j in range(normals.shape[0]):
        plane[j] = x * normals[j, 0] + y * normals[j, 1] + z * normals[j, 2] - offsets[j]
        if plane[j] > best:
            best = plane[j]
    return best


@njit(cache=True)
def _polytope_bounds(points, normals, offsets, vertices):
    n, v = points.shape[0], vertices.shape[0]
    lower = np.empty(n)
    upper = np.empty(n)
    plane = np.empty(normals.shape[0])
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        best = _planes(x, y, z, normals, offsets, plane)
        near = np.inf
        for k in range(v):
            dx, dy, dz = x - vertices[k, 0], y - vertices[k, 1], z - vertices[k, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < near:
                near = d2
        lower[i] = best
        upper[i] = np.sqrt(near)
    return lower, upper


@njit(cache=True)
def _polytope_distance_normal(points, upper, normals, offsets, starts, edges, lengths2, inward):
    """Signed distances (N,) and their gradients in the point (N, 3): the facet's normal
    inside and where the closest point is inside a facet, else the unit vector from the
    closest edge point to the point (the lower bound's facet normal where `upper` cut
    the search short)."""
    n, m = points.shape[0], normals.shape[0]
    out = np.empty(n)
    grad = np.empty((n, 3))
    plane = np.empty(m)
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        d = _planes(x, y, z, normals, offsets, plane)
        if d <= 0.0 or not d < upper[i]:  # inside (exact), or no nearer than `upper`
            out[i] = d
            j = np.argmax(plane)
            grad[i, 0], grad[i, 1], grad[i, 2] = normals[j, 0], normals[j, 1], normals[j, 2]
            continue
        # Outside: the triangles whose plane has the point on its outer side.
        face = np.inf
        face_j = -1
        edge2 = np.inf
        gx, gy, gz = 0.0, 0.0, 0.0
        for j in range(m):
            if plane[j] <= 0.0:
                continue
            inside = True
            for e in range(3):
                wx = x - starts[e, j, 0]
                wy = y - starts[e, j, 1]
                wz = z - starts[e, j, 2]
                if wx * inward[e, j, 0] + wy * inward[e, j, 1] + wz * inward[e, j, 2] < 0.0:
                    inside = False
                ex, ey, ez = edges[e, j, 0], edges[e, j, 1], edges[e, j, 2]
                t = (wx * ex + wy * ey + wz * ez) / lengths2[e, j]
                t = min(max(t, 0.0), 1.0)
                rx, ry, rz = wx - t * ex, wy - t * ey, wz - t * ez
                r2 = rx * rx + ry * ry + rz * rz
                if r2 < edge2:
                    edge2 = r2
                    gx, gy, gz = rx, ry, rz
            if inside and plane[j] < face:
                face = plane[j]
                face_j = j
        edge = np.sqrt(edge2)
        if face_j >= 0 and face <= edge:
            out[i] = face
            grad[i, 0], grad[i, 1] = normals[face_j, 0], normals[face_j, 1]
            grad[i, 2] = normals[face_j, 2]
        else:
            out[i] = edge
            grad[i, 0], grad[i, 1], grad[i, 2] = gx / edge, gy / edge, gz / edge
    return out, grad


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors, without np.cross's per-call overhead."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def unit(v, eps: float = 1e-9):
    """v / |v|, or None when |v| <= eps."""
    n = float(np.linalg.norm(v))
    return v / n if n > eps else None


def cylinder_signed_distance(
    points: np.ndarray, X_WG: np.ndarray, radius: float, length: float
) -> np.ndarray:
    """Signed distance of points (N, 3) to a solid cylinder (axis z of its pose X_WG,
    4x4, centred, Drake's convention): negative inside."""
    R, t = X_WG[:3, :3], X_WG[:3, 3]
    p = (points - t) @ R
    h = np.abs(p[:, 2]) - 0.5 * length
    rho = np.hypot(p[:, 0], p[:, 1]) - radius
    outside = np.hypot(np.maximum(h, 0.0), np.maximum(rho, 0.0))
    inside = np.minimum(np.maximum(h, rho), 0.0)
    return outside + inside


def sphere_signed_distance(points: np.ndarray, center, radius: float) -> np.ndarray:
    return np.linalg.norm(points - np.asarray(center, float), axis=1) - radius


def segment_to_convex_min(fn, a, b, tol: float = 1e-10) -> float:
    """min over the segment a-b of a convex function of a point (golden-section search):
    the signed distance of a capsule's axis to a convex shape."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    lo, hi = 0.0, 1.0

    def f(t):
        return float(fn((a + t * (b - a))[None, :])[0])

    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    while hi - lo > tol:
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = f(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = f(x2)
    return min(f1, f2, f(0.0), f(1.0))


def segment_to_convex_shapes_min(fns, a, b, samples: int = 17, tol: float = 1e-10) -> float:
    """min over the segment a-b of min over fns, each a convex, 1-Lipschitz function of a
    point (signed distances to convex shapes), as exact as segment_to_convex_min for
    far fewer calls: every function is sampled at `samples` points in one call; a signed
    distance changes by at most the spacing delta between samples, so a function whose
    least sample less delta / 2 is above the best value found cannot hold the minimum,
    and the others are refined by golden-section search between the samples next to
    their least one (where a convex function's minimum over the segment lies)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.linspace(0.0, 1.0, samples)
    points = a + t[:, None] * (b - a)
    half = 0.5 * float(np.linalg.norm(b - a)) / (samples - 1)
    sampled = [np.asarray(fn(points), float) for fn in fns]
    order = sorted(range(len(fns)), key=lambda k: sampled[k].min())
    best = math.inf
    for k in order:
        values = sampled[k]
        if values.min() - half >= best:
            break
        i = int(np.argmin(values))
        lo, hi = t[max(i - 1, 0)], t[min(i + 1, samples - 1)]
        p, q = a + lo * (b - a), a + hi * (b - a)
        best = min(best, float(values[i]), segment_to_convex_min(fns[k], p, q, tol))
    return best


def closest_points_of_lines(p1, d1, p2, d2):
    """Closest points of two lines p + t d (unit d) and their distance."""
    w = p1 - p2
    b = float(d1 @ d2)
    denom = 1.0 - b * b
    if denom < 1e-18:  # parallel
        t1, t2 = 0.0, float(w @ d2)
    else:
        d, e = float(d1 @ w), float(d2 @ w)
        t1 = (b * e - d) / denom
        t2 = (e - b * d) / denom
    c1, c2 = p1 + t1 * d1, p2 + t2 * d2
    return c1, c2, float(np.linalg.norm(c1 - c2))


def distance_point_to_line(x, p, d) -> float:
    """Distance of point x to the line p + t d (unit d)."""
    w = x - p
    return float(np.linalg.norm(w - (w @ d) * d))
