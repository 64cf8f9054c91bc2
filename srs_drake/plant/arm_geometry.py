"""Exact arm-obstacle clearance for whole logs at once (numpy, vectorised over samples).

The arm's collision geometry is posed by product-of-exponentials FK read from the plant
at q = 0 (each joint: axis a through point p), so the clearance at every logged plant
step costs a few numpy operations per sample instead of one SceneGraph query per
geometry. Shapes: spheres, cylinders and capsules exactly; boxes, meshes and convex
meshes as their convex hulls (Drake's, the ones SceneGraph collides), each a
ConvexPolytope. ClearanceMonitor computes the same quantity inside a diagram from the
same shapes (arm_shape); a test checks that the two agree.

The self-filter's capsules come from the same geometry (capsule_radii): a primitive's
radius, and for a hull the largest distance of its vertices from the segment of the part
it belongs to (base column, upper arm, forearm, hand) at q = 0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from srs_drake.core.geometry import (
    ConvexPolytope,
    cylinder_signed_distance,
    segment_distances,
)
from srs_drake.core.so3 import axis_angle_matrix
from srs_drake.plant.arm_description import ModelError

_HULLS: dict = {}  # (mesh file, scale) -> ConvexPolytope


class ArmShape(NamedTuple):
    """One collision shape of the arm in its own frame."""

    kind: str  # "sphere", "cylinder", "capsule" or "polytope"
    dims: tuple  # (radius,), (radius, length), (radius, length), ()
    polytope: ConvexPolytope | None = None

    def local_signed_distance(self, p: np.ndarray, upper=None) -> np.ndarray:
        """Signed distance of points (N, 3) given in the shape's frame."""
        if self.kind == "sphere":
            return np.linalg.norm(p, axis=1) - self.dims[0]
        if self.kind == "cylinder":
            return cylinder_signed_distance(p, np.eye(4), *self.dims)
        if self.kind == "capsule":
            r, L = self.dims
            return segment_distances(np.array([0, 0, -L / 2]), np.array([0, 0, L / 2]), p) - r
        return self.polytope.signed_distance(p, upper)

    def local_signed_distance_gradient(self, p: np.ndarray, h: float = 1e-7):
        """(signed distance (N,), its gradient in the point (N, 3)): a hull's exact (the
        closest feature's direction), a primitive's by central differences of its closed
        form."""
        if self.kind == "polytope":
            return self.polytope.signed_distance_gradient(p)
        steps = [
            (self.local_signed_distance(p + e) - self.local_signed_distance(p - e)) / (2 * h)
            for e in h * np.eye(3)
        ]
        return self.local_signed_distance(p), np.stack(steps, axis=1)


def arm_shape(inspector, geometry_id) -> ArmShape:
    """The ArmShape of a SceneGraph geometry; ModelError for a shape it cannot measure."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, Sphere

    shape = inspector.GetShape(geometry_id)
    if isinstance(shape, Sphere):
        return ArmShape("sphere", (shape.radius(),))
    if isinstance(shape, Cylinder):
        return ArmShape("cylinder", (shape.radius(), shape.length()))
    if isinstance(shape, Capsule):
        return ArmShape("capsule", (shape.radius(), shape.length()))
    if isinstance(shape, Box):
        h = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
        faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1)]
        faces += [(2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
        return ArmShape("polytope", (), ConvexPolytope(corners, faces))
    if isinstance(shape, (Mesh, Convex)):
        key = (str(shape.source().path()), tuple(shape.scale3()))
        if key not in _HULLS:
            _HULLS[key] = _hull_polytope(shape.GetConvexHull())
        return ArmShape("polytope", (), _HULLS[key])
    raise ModelError(
        "arm.model",
        f"collision geometry '{inspector.GetName(geometry_id)}' is a {type(shape).__name__}: "
        "the clearance handles spheres, cylinders, capsules, boxes and meshes",
    )


def _hull_polytope(hull) -> ConvexPolytope:
    """A ConvexPolytope of Drake's PolygonSurfaceMesh hull (polygons fanned into
    triangles)."""
    vertices = np.array([hull.vertex(i) for i in range(hull.num_vertices())], float)
    data, triangles, k = hull.face_data(), [], 0
    while k < len(data):
        n, ids = data[k], data[k + 1 : k + 1 + data[k]]
        triangles += [(ids[0], ids[i], ids[i + 1]) for i in range(1, n - 1)]
        k += n + 1
    return ConvexPolytope(vertices, triangles)


class ArmGeometry:
    """The arm's proximity shapes and how they move with q."""

    def __init__(self, plant, scene_graph, instance, arm, tip_frame=None):
        from pydrake.geometry import Role
        from pydrake.multibody.tree import RevoluteJoint

        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, instance, np.zeros(7))
        every = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
        joints = [j for j in every if isinstance(j, RevoluteJoint)]
        by_child = {j.child_body().index(): j for j in every}  # welds too (a gripper's)
        order = {
            j.index(): k
            for k, j in enumerate(
                sorted(joints, key=lambda j: arm.position_indices.index(j.position_start()))
            )
        }
        self.axes, self.points = np.zeros((7, 3)), np.zeros((7, 3))
        for j in joints:
            k = order[j.index()]
            X = j.frame_on_parent().CalcPoseInWorld(ctx)
            self.axes[k] = X.rotation().matrix() @ np.asarray(j.revolute_axis(), float)
            self.points[k] = X.translation()
        inspector = scene_graph.model_inspector()
        self.shapes = []  # (number of joints moving it, ArmShape, X_WG at q = 0 (4x4))
        for b in plant.GetBodyIndices(instance):
            body = plant.get_body(b)
            moved_by = 0
            walk = body
            while walk.index() in by_child:  # count the arm joints between body and base
                inbound = by_child[walk.index()]
                if inbound.index() in order:
                    moved_by = max(moved_by, order[inbound.index()] + 1)
                walk = inbound.parent_body()
            X_WB0 = body.EvalPoseInWorld(ctx).GetAsMatrix4()
            for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(b), Role.kProximity):
                X_BG = inspector.GetPoseInFrame(g).GetAsMatrix4()
                self.shapes.append((moved_by, arm_shape(inspector, g), X_WB0 @ X_BG))
        # The tip at q = 0 on the actual plant (the arm's tip frame, else the formula's).
        if tip_frame is not None:
            self.X_WT0 = tip_frame.CalcPoseInWorld(ctx).GetAsMatrix4()
        else:
            R, p = arm.tip_pose_matrix(np.zeros(7))
            self.X_WT0 = np.eye(4)
            self.X_WT0[:3, :3], self.X_WT0[:3, 3] = R, p
        pts = arm.points(np.zeros(7))
        base = np.asarray(arm.p_WB, float)
        self._segments = [(base, pts["S"]), (pts["S"], pts["E"]), (pts["E"], pts["W"])]
        self._segments.append((pts["W"], pts["T"]))

    def capsule_radii(self) -> tuple[float, float, float, float]:
        """Radii of the capsules that cover the arm for the self-filter, for the base
        column (shapes moved by at most joint 1), the upper arm (joints 2-3), the forearm
        (4-5) and the hand (6-7), at q = 0: the largest primitive radius, or for a hull
        the largest distance of its vertices from that part's segment; 0 where a part
        has none."""
        radii = [0.0, 0.0, 0.0, 0.0]
        for moved_by, shape, X0 in self.shapes:
            part = min(3, moved_by // 2)
            if shape.kind == "polytope":
                v = shape.polytope.vertices @ X0[:3, :3].T + X0[:3, 3]
                r = float(segment_distances(*self._segments[part], v).max())
            else:
                r = float(shape.dims[0])
            radii[part] = max(radii[part], r)
        return tuple(radii)

    def joint_transforms(self, q: np.ndarray) -> np.ndarray:
        """Cumulative joint motions T_k(q) = exp(xi_1 q_1) ... exp(xi_k q_k), (N, 8, 4, 4)
        (T_0 = identity)."""
        q = np.atleast_2d(q)
        N = q.shape[0]
        T = np.tile(np.eye(4), (N, 8, 1, 1))
        for k in range(7):
            a, p = self.axes[k], self.points[k]
            R = axis_angle_matrix(a, q[:, k])
            E = np.tile(np.eye(4), (N, 1, 1))
            E[:, :3, :3] = R
            E[:, :3, 3] = p - R @ p
            T[:, k + 1] = T[:, k] @ E
        return T

    @property
    def has_hulls(self) -> bool:
        """Whether any collision shape is a hull (a mesh or a box)."""
        return any(shape.kind == "polytope" for _, shape, _ in self.shapes)

    def link_capsules(self) -> LinkCapsules:
        """One capsule per collision shape, moving with its link (for the self-filter of a
        mesh arm, where four part capsules would be far too thick)."""
        return LinkCapsules(self)

    def tip_poses(self, q: np.ndarray) -> np.ndarray:
        """The actual plant's tip poses X_WT(q), (N, 4, 4): exact also where the S-R-S
        formula is only fitted to a nearly S-R-S arm."""
        return self.joint_transforms(q)[:, 7] @ self.X_WT0

    def surface_distance(self, q, points: np.ndarray) -> np.ndarray:
        """Signed distance of points (M, 3) to the arm's collision geometry at one
        configuration q (the near self-filter's exact test)."""
        points = np.atleast_2d(points)
        if points.shape[0] == 0:
            return np.zeros(0)
        return self.clearance(np.asarray(q, float)[None, :], points, 0.0)

    def shape_clearances(self, q, centers: np.ndarray, radius: float, T=None) -> np.ndarray:
        """Signed clearance of a sphere obstacle to each collision shape, (N, shapes):
        configuration q[n] (N, 7) against centre centers[n] (N, 3), every shape exact
        (hulls too). For the oracle's constraints, one per shape (the least over shapes
        is not smooth). T: joint_transforms(q) if already computed."""
        T = self.joint_transforms(q) if T is None else T
        centers = np.atleast_2d(centers)
        return np.stack(
            [self.shape_clearance(j, T, centers, radius) for j in range(len(self.shapes))], axis=1
        )

    def shape_clearance(self, j: int, T: np.ndarray, centers: np.ndarray, radius: float):
        """shape_clearances' column j alone, (N,), from the joint transforms T (N, 8, 4, 4)
        of the rows wanted (the oracle measures only the pairs it constrains)."""
        moved_by, shape, X0 = self.shapes[j]
        X = T[:, moved_by] @ X0
        p = np.einsum("nji,nj->ni", X[:, :3, :3], centers - X[:, :3, 3])
        return shape.local_signed_distance(p) - radius

    def joint_screws(self, T: np.ndarray):
        """Each joint's axis and a point on it in the world at the configurations of the
        joint transforms T (N, 8, 4, 4): (a, p), (N, 7, 3) each."""
        R, o = T[:, :7, :3, :3], T[:, :7, :3, 3]
        a = np.einsum("nkij,kj->nki", R, self.axes)
        return a, np.einsum("nkij,kj->nki", R, self.points) + o

    def shape_clearance_jacobian(self, j: int, T, centers, radius: float, screws):
        """shape_clearance (N,) and its gradient in q (N, 7). By the envelope theorem, the
        clearance changes as the shape's surface moves along its outward normal n at the
        closest point: turning joint i (axis a_i through p_i) moves the shape so that the
        clearance to the fixed centre c changes at -n . (a_i x (c - p_i)); the joints
        beyond those that move the shape contribute 0. screws: joint_screws(T)."""
        moved_by, shape, X0 = self.shapes[j]
        X = T[:, moved_by] @ X0
        R = X[:, :3, :3]
        p = np.einsum("nji,nj->ni", R, centers - X[:, :3, 3])
        d, g = shape.local_signed_distance_gradient(p)
        n = np.einsum("nij,nj->ni", R, g)
        a, q = screws[0][:, :moved_by], screws[1][:, :moved_by]
        J = np.zeros((len(d), 7))
        J[:, :moved_by] = -np.einsum("ni,nki->nk", n, np.cross(a, centers[:, None] - q))
        return d - radius, J

    def clearance(self, q: np.ndarray, centers: np.ndarray, radius: float) -> np.ndarray:
        """Signed clearance of a sphere obstacle (centres (N, 3)) at each sample (N,); one
        configuration q (1, 7) serves every centre."""
        T = self.joint_transforms(q)
        centers = np.atleast_2d(centers)
        d = np.full(centers.shape[0], np.inf)
        hulls = []  # (points in the hull's frame, hull, lower bound)
        for moved_by, shape, X0 in self.shapes:
            X = T[:, moved_by] @ X0  # (N, 4, 4)
            if shape.kind == "sphere":
                d = np.minimum(d, np.linalg.norm(centers - X[:, :3, 3], axis=1) - shape.dims[0])
                continue
            if X.shape[0] == centers.shape[0]:
                p = np.einsum("nji,nj->ni", X[:, :3, :3], centers - X[:, :3, 3])
            else:  # one configuration for every centre
                p = (centers - X[0, :3, 3]) @ X[0, :3, :3]
            if shape.kind != "polytope":
                d = np.minimum(d, shape.local_signed_distance(p))
                continue
            lower, upper = shape.polytope.bounds(p)
            d = np.minimum(d, upper)  # the nearest vertex: an upper bound of the minimum
            hulls.append((p, shape.polytope, lower))
        # Exact only where a hull's lower bound is below the least upper bound.
        for p, hull, lower in hulls:
            d = np.minimum(d, np.where(lower < d, hull.signed_distance(p, upper=d), np.inf))
        return d - radius


class LinkCapsules:
    """A covering capsule per collision shape, fitted at q = 0: a hull's along its
    vertices' principal axis, with the least radius that covers every vertex and the
    shortest segment for it; a cylinder's along its axis; a sphere's of zero length.
    Called with q, the capsules in the world frame (perception.ArmCapsules)."""

    def __init__(self, geometry: ArmGeometry):
        self._geometry = geometry
        moved, a, b, r = [], [], [], []
        for moved_by, shape, X0 in geometry.shapes:
            ends, radius = _covering_capsule(shape, X0)
            moved.append(moved_by)
            a.append(ends[0])
            b.append(ends[1])
            r.append(radius)
        self.moved_by = np.array(moved)
        self.a0, self.b0, self.r = np.array(a), np.array(b), np.array(r)

    def __call__(self, q):
        from srs_drake.core.perception import ArmCapsules

        T = self._geometry.joint_transforms(np.asarray(q, float))[0][self.moved_by]  # (n, 4, 4)
        a = np.einsum("nij,nj->ni", T[:, :3, :3], self.a0) + T[:, :3, 3]
        b = np.einsum("nij,nj->ni", T[:, :3, :3], self.b0) + T[:, :3, 3]
        return ArmCapsules(a, b, self.r)


def _covering_capsule(shape, X0):
    """((a, b), r) in the world frame at q = 0 covering the shape."""
    R, t = X0[:3, :3], X0[:3, 3]
    if shape.kind == "sphere":
        return (t, t), float(shape.dims[0])
    if shape.kind in ("cylinder", "capsule"):
        half = 0.5 * shape.dims[1] * R[:, 2]
        return (t - half, t + half), float(shape.dims[0])
    v = shape.polytope.vertices @ R.T + t
    m = v.mean(axis=0)
    e = np.linalg.svd(v - m, full_matrices=False)[2][0]
    along = (v - m) @ e
    radial = np.linalg.norm((v - m) - np.outer(along, e), axis=1)
    r = float(radial.max())
    reach = np.sqrt(np.maximum(r * r - radial * radial, 0.0))
    lo, hi = float((along + reach).min()), float((along - reach).max())
    if lo > hi:  # a short blob: a sphere about its middle
        c = m + 0.5 * (lo + hi) * e
        return (c, c), float(np.linalg.norm(v - c, axis=1).max())
    return (m + lo * e, m + hi * e), r
