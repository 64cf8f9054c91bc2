"""Exact arm-obstacle clearance for whole logs at once (numpy, vectorised over samples).

The arm's collision geometry (cylinders, spheres) is posed by product-of-exponentials
FK read from the plant at q = 0 (each joint: axis a through point p), so the clearance at
every logged plant step costs a few numpy operations per sample instead of one SceneGraph
query per geometry. ClearanceMonitor computes the same quantity inside a diagram; a test
checks that the two agree.
"""

from __future__ import annotations

import numpy as np

from srs_drake.core.geometry import cylinder_signed_distance
from srs_drake.core.so3 import axis_angle_matrix


class ArmGeometry:
    """The arm's proximity shapes and how they move with q."""

    def __init__(self, plant, scene_graph, instance, arm):
        from pydrake.geometry import Cylinder, Role, Sphere
        from pydrake.multibody.tree import RevoluteJoint

        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, instance, np.zeros(7))
        joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
        joints = [j for j in joints if isinstance(j, RevoluteJoint)]
        by_child = {j.child_body().index(): j for j in joints}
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
        self.shapes = []  # (number of joints moving it, kind, dims, X_WG at q = 0 (4x4))
        for b in plant.GetBodyIndices(instance):
            body = plant.get_body(b)
            moved_by = 0
            walk = body
            while walk.index() in by_child:  # count the arm joints between body and base
                moved_by = max(moved_by, order[by_child[walk.index()].index()] + 1)
                walk = by_child[walk.index()].parent_body()
            X_WB0 = body.EvalPoseInWorld(ctx).GetAsMatrix4()
            for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(b), Role.kProximity):
                shape = inspector.GetShape(g)
                X_BG = inspector.GetPoseInFrame(g).GetAsMatrix4()
                X0 = X_WB0 @ X_BG
                if isinstance(shape, Cylinder):
                    self.shapes.append((moved_by, "cylinder", (shape.radius(), shape.length()), X0))
                elif isinstance(shape, Sphere):
                    self.shapes.append((moved_by, "sphere", (shape.radius(),), X0))

    def capsule_radii(self) -> tuple[float, float, float, float]:
        """Radii of the capsules that cover the arm for the self-filter: the largest
        primitive radius on the base column (moved by at most joint 1), the upper arm
        (joints 2-3), the forearm (4-5) and the hand (6-7); 0 where a part has none."""
        radii = [0.0, 0.0, 0.0, 0.0]
        for moved_by, _, dims, _ in self.shapes:
            part = min(3, moved_by // 2)
            radii[part] = max(radii[part], float(dims[0]))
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

    def clearance(self, q: np.ndarray, centers: np.ndarray, radius: float) -> np.ndarray:
        """Signed clearance of a sphere obstacle (centres (N, 3)) at each sample (N,)."""
        T = self.joint_transforms(q)
        centers = np.atleast_2d(centers)
        d = np.full(centers.shape[0], np.inf)
        for moved_by, kind, dims, X0 in self.shapes:
            X = T[:, moved_by] @ X0  # (N, 4, 4)
            if kind == "sphere":
                di = np.linalg.norm(centers - X[:, :3, 3], axis=1) - dims[0]
            else:  # the cylinder in each sample's frame
                p = np.einsum("nji,nj->ni", X[:, :3, :3], centers - X[:, :3, 3])
                di = cylinder_signed_distance(p, np.eye(4), *dims)
            d = np.minimum(d, di)
        return d - radius
