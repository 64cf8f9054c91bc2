"""ClearanceMonitor: the ground-truth distance between the arm and the obstacles."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject, Role
from pydrake.systems.framework import LeafSystem

from srs_drake.core.geometry import (
    cylinder_signed_distance,
    segment_to_convex_shapes_min,
    sphere_signed_distance,
)
from srs_drake.plant.arm_geometry import arm_shape
from srs_drake.systems.callback_timing import timed


class ClearanceMonitor(LeafSystem):
    """Minimum signed distance between the arm's collision geometry and every scripted
    obstacle, from SceneGraph's geometry poses and exact distances (negative:
    penetration): spheres, cylinders and capsules as they are, boxes and meshes as their
    convex hulls (plant.arm_geometry.arm_shape). Not from the camera: this is the ground
    truth the metrics judge the method by. Evaluated whenever its output is (every plant
    step when logged).

    .. pydrake_system::

        name: ClearanceMonitor
        input_ports:
        - geometry_query
        output_ports:
        - clearance
        - clearance_per_obstacle
    """

    def __init__(self, scene_graph, plant, arm_instance, obstacle):
        super().__init__()
        inspector = scene_graph.model_inspector()
        self._arm = []  # (geometry id, ArmShape)
        for b in plant.GetBodyIndices(arm_instance):
            frame = plant.GetBodyFrameIdOrThrow(b)
            for g in inspector.GetGeometries(frame, Role.kProximity):
                self._arm.append((g, arm_shape(inspector, g)))
        self._obstacles = list(zip(obstacle.geometry_ids, obstacle.bodies))
        # An arm of spheres, cylinders and capsules only: SceneGraph's point query is exact
        # on them (it agrees with the functions below to 2e-16) and one C++ call.
        self._arm_ids = {g for g, _ in self._arm}
        self._primitive_arm = all(
            shape.kind in ("sphere", "cylinder", "capsule") for _, shape in self._arm
        )
        n = len(self._obstacles)
        self._query = self.DeclareAbstractInputPort(
            "geometry_query", AbstractValue.Make(QueryObject())
        )
        deps = {self._query.ticket()}
        self.DeclareVectorOutputPort("clearance", 1, self._calc_min, deps)
        self.DeclareVectorOutputPort("clearance_per_obstacle", n, self._calc_all, deps)

    def _shape_functions(self, query):
        """One signed-distance function per arm shape (each convex), points (N, 3)."""
        fns = []
        for g, shape in self._arm:
            X = query.GetPoseInWorld(g).GetAsMatrix4()
            if shape.kind == "cylinder":
                fns.append(lambda p, X=X, d=shape.dims: cylinder_signed_distance(p, X, *d))
            elif shape.kind == "sphere":
                fns.append(lambda p, c=X[:3, 3], r=shape.dims[0]: sphere_signed_distance(p, c, r))
            else:
                fns.append(
                    lambda p, X=X, s=shape: s.local_signed_distance((p - X[:3, 3]) @ X[:3, :3])
                )
        return fns

    def _point_clearance(self, query, c) -> float:
        """The least signed distance of point c to the arm's shapes: primitives exactly,
        then hulls in the order of their lower bounds while one can still be nearer."""
        if self._primitive_arm:
            ids = self._arm_ids
            return min(
                r.distance for r in query.ComputeSignedDistanceToPoint(c, np.inf) if r.id_G in ids
            )
        d, hulls = np.inf, []
        for g, shape in self._arm:
            X = query.GetPoseInWorld(g).GetAsMatrix4()
            p = ((c - X[:3, 3]) @ X[:3, :3])[None, :]
            if shape.kind == "polytope":
                hulls.append((float(shape.polytope.lower_bound(p)[0]), p, shape))
            elif shape.kind == "cylinder":
                d = min(d, float(cylinder_signed_distance(c[None, :], X, *shape.dims)[0]))
            elif shape.kind == "sphere":
                d = min(d, float(sphere_signed_distance(c[None, :], X[:3, 3], shape.dims[0])[0]))
            else:
                d = min(d, float(shape.local_signed_distance(p)[0]))
        for lower, p, shape in sorted(hulls, key=lambda h: h[0]):
            if lower >= d:
                break
            d = min(d, float(shape.polytope.signed_distance(p, upper=[d])[0]))
        return d

    def distances(self, query) -> np.ndarray:
        """Clearance to each obstacle (m): the minimum over the arm's shapes of the exact
        signed distance (sphere: at its centre, minus its radius; capsule: the minimum
        along its axis, a convex problem per shape, minus its radius)."""
        out = []
        for g, spec in self._obstacles:
            X = query.GetPoseInWorld(g)
            c = X.translation()
            if spec.shape == "sphere":
                d = self._point_clearance(query, np.asarray(c, float))
            else:
                fns = self._shape_functions(query)
                axis = X.rotation().matrix()[:, 2] * (0.5 * spec.length)
                d = segment_to_convex_shapes_min(fns, c - axis, c + axis)
            out.append(d - spec.radius)
        return np.array(out)

    @timed
    def _calc_all(self, context, output):
        output.SetFromVector(self.distances(self._query.Eval(context)))

    @timed
    def _calc_min(self, context, output):
        output.SetFromVector([self.distances(self._query.Eval(context)).min()])
