"""What else an arm can hit besides the obstacle: the floor, the scenario's static boxes
and its own links.

Both are measured on the logged configurations after a run (like the obstacle's
clearance), for every method the same way:

- floor_clearance: the height above the floor (z = 0) of the lowest point of the arm's
  collision geometry, over the shapes that a joint beyond the first moves (the base, and
  what turns about joint 1's vertical axis, never changes its height; the base stands on
  the floor by design). Exact for spheres, cylinders and capsules; hulls by their vertices.
- box_clearance (BoxContact): the least signed distance of the arm's collision shapes to
  the scenario's static boxes (core.obstacle_path.BoxSpec), from SceneGraph's distance
  queries on a probe plant of the arm with the boxes welded to the world.
- SelfContact: the least signed distance between two of the arm's collision shapes,
  from SceneGraph's distance queries on a probe plant of the arm, except the pairs that
  touch by design: shapes of links at most two arm joints apart (around the spherical
  shoulder and wrist, links 1-3 and 5-7 turn about one point and their shells overlap in
  many configurations; a tool or gripper welded to a link counts as that link), and any
  pair in contact at q = 0 or at the task configuration. self_contact(model, q_task)
  keeps one per arm in a process: every caller asks it, none keeps a cache of its own.
"""

from __future__ import annotations

import numpy as np


def floor_clearance(geometry, q: np.ndarray) -> np.ndarray:
    """Per configuration of q (N, 7): the lowest point's height above z = 0 (m)."""
    heights = shape_heights(geometry, q)
    return heights.min(axis=1) if heights.shape[1] else np.full(heights.shape[0], np.inf)


def shape_heights(geometry, q, T=None) -> np.ndarray:
    """(N, shapes moved by a joint beyond the first): each shape's lowest point above
    z = 0, in the order of geometry.shapes (the oracle's floor constraints). T:
    geometry.joint_transforms(q) if already computed."""
    T = geometry.joint_transforms(np.atleast_2d(q)) if T is None else T
    out = [shape_height(entry, T) for entry in geometry.shapes if entry[0] >= 2]
    return np.stack(out, axis=1) if out else np.zeros((T.shape[0], 0))


def shape_height(entry, T: np.ndarray) -> np.ndarray:
    """One shape's lowest point above z = 0, (N,): entry (moved_by, shape, X0) of
    geometry.shapes, T the joint transforms (N, 8, 4, 4) of the rows wanted."""
    return shape_lowest(entry, T, point=False)[0]


def shape_lowest(entry, T: np.ndarray, point: bool = True):
    """(shape_height (N,), the lowest point in the world (N, 3), or None without
    `point`)."""
    moved_by, shape, X0 = entry
    X = T[:, moved_by] @ X0
    c, Rz = X[:, 2, 3], X[:, 2, :3]  # the centre's height, the frame's axes' z parts
    o, u = X[:, :3, 3], X[:, :3, 2]  # the centre, the frame's z axis (a primitive's axis)
    down = np.array([0.0, 0.0, -1.0])
    if shape.kind == "sphere":
        r = shape.dims[0]
        return c - r, (o + r * down if point else None)
    if shape.kind in ("capsule", "cylinder"):
        r, L = shape.dims
        a = np.abs(Rz[:, 2])
        end = None
        if point:
            end = o - (np.where(Rz[:, 2] < 0.0, -0.5, 0.5) * L)[:, None] * u  # the lower end
        if shape.kind == "capsule":
            return c - 0.5 * L * a - r, (end + r * down if point else None)
        rim = np.sqrt(np.maximum(0.0, 1.0 - a * a))
        if not point:
            return c - 0.5 * L * a - r * rim, None
        w = down - (u @ down)[:, None] * u  # down across the axis: to the lowest rim point
        w /= np.where(rim > 1e-12, rim, 1.0)[:, None]
        return c - 0.5 * L * a - r * rim, end + r * w
    heights = shape.polytope.vertices @ Rz.T  # (vertices, N)
    if not point:
        return c + heights.min(axis=0), None
    k = heights.argmin(axis=0)
    low = np.einsum("nij,nj->ni", X[:, :3, :3], shape.polytope.vertices[k]) + o
    return c + heights[k, np.arange(len(k))], low


def shape_height_jacobian(entry, T: np.ndarray, screws):
    """shape_height (N,) and its gradient in q (N, 7): turning joint i (axis a_i through
    p_i) moves the lowest point x at a_i x (x - p_i), whose z part is the height's rate
    (the envelope theorem); screws: geometry.joint_screws(T)."""
    z, x = shape_lowest(entry, T)
    m = entry[0]
    J = np.zeros((len(z), 7))
    J[:, :m] = np.cross(screws[0][:, :m], x[:, None] - screws[1][:, :m])[..., 2]
    return z, J


class _ProbePlant:
    """A continuous plant of the arm alone (and whatever `add` puts in its world) with
    its SceneGraph, for SceneGraph's distance queries at given configurations."""

    def __init__(self, model, add=None):
        from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
        from pydrake.systems.framework import DiagramBuilder

        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
        instance = model.add_to(plant)
        if add is not None:
            add(plant)
        plant.Finalize()
        self._diagram = builder.Build()
        self._ctx = self._diagram.CreateDefaultContext()
        self._plant, self._sg, self._instance = plant, sg, instance
        self._plant_ctx = plant.GetMyMutableContextFromRoot(self._ctx)
        self._sg_ctx = sg.GetMyContextFromRoot(self._ctx)

    def _query(self, q):
        self._plant.SetPositions(self._plant_ctx, self._instance, q)
        return self._sg.get_query_output_port().Eval(self._sg_ctx)

    def min_distance(self, q: np.ndarray, beyond: float) -> np.ndarray:
        """Per configuration of q (N, 7): the least signed distance of a pair the
        filters leave, or `beyond` where none comes closer than that (m)."""
        q = np.atleast_2d(q)
        out = np.full(len(q), beyond)
        for k, qk in enumerate(q):
            for r in self._query(qk).ComputeSignedDistancePairwiseClosestPoints(beyond):
                out[k] = min(out[k], r.distance)
        return out


class BoxContact(_ProbePlant):
    """The least signed distance between the arm's collision shapes and the scenario's
    static boxes, from SceneGraph's distance queries on a probe plant of the arm with
    the boxes welded to the world (exact for every shape pair Drake measures)."""

    def __init__(self, model, boxes):
        from pydrake.geometry import (
            Box,
            CollisionFilterDeclaration,
            GeometrySet,
            ProximityProperties,
            Role,
        )
        from pydrake.math import RigidTransform, RotationMatrix

        def add(plant):
            for k, box in enumerate(boxes):
                X = RigidTransform(RotationMatrix(box.rotation()), np.asarray(box.position, float))
                plant.RegisterCollisionGeometry(
                    plant.world_body(), X, Box(*box.size), f"box_{k}", ProximityProperties()
                )

        super().__init__(model, add)
        plant, sg = self._plant, self._sg
        inspector = sg.model_inspector()
        arm = [
            g
            for b in plant.GetBodyIndices(self._instance)
            for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(b), Role.kProximity)
        ]
        sg.collision_filter_manager(self._sg_ctx).Apply(
            CollisionFilterDeclaration().ExcludeWithin(GeometrySet(arm))
        )

    def min_distance(self, q: np.ndarray, beyond: float = 10.0) -> np.ndarray:
        """Per configuration of q (N, 7): the least signed distance to a box (m), or
        `beyond` where every box is farther."""
        return super().min_distance(q, beyond)


def box_clearance(model, q: np.ndarray, boxes) -> np.ndarray:
    """Per configuration of q (N, 7): the least signed distance of the arm (its
    PreparedArm `model`) to the boxes (m), inf without boxes."""
    if not boxes:
        return np.full(np.atleast_2d(q).shape[0], np.inf)
    return box_contact(model, boxes).min_distance(q)


_BOX_CONTACTS: dict = {}


def box_contact(model, boxes) -> BoxContact:
    """The arm's BoxContact for these boxes, built the first time this process asks."""
    key = (model.file, tuple((tuple(b.size), tuple(b.position), tuple(b.rpy_deg)) for b in boxes))
    if key not in _BOX_CONTACTS:
        _BOX_CONTACTS[key] = BoxContact(model, boxes)
    return _BOX_CONTACTS[key]


class SelfContact(_ProbePlant):
    """The least distance between the arm's own collision shapes (the pairs that touch
    by design excluded), at given configurations."""

    def __init__(self, model, q_task):
        from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role

        super().__init__(model)
        plant, sg, instance = self._plant, self._sg, self._instance
        inspector = sg.model_inspector()
        geometries = {
            b: inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(b), Role.kProximity)
            for b in plant.GetBodyIndices(instance)
        }
        manager = sg.collision_filter_manager(self._sg_ctx)
        depth = _arm_joints_below(plant, instance)
        bodies = list(geometries)
        for i, a in enumerate(bodies):
            for b in bodies[i:]:
                if abs(depth[a] - depth[b]) <= 2 and geometries[a] and geometries[b]:
                    manager.Apply(
                        CollisionFilterDeclaration().ExcludeBetween(
                            GeometrySet(geometries[a]), GeometrySet(geometries[b])
                        )
                    )
        for q in (np.zeros(7), np.asarray(q_task, float)):
            for a, b in self._pairs_within(q, 0.0):
                manager.Apply(
                    CollisionFilterDeclaration().ExcludeBetween(GeometrySet(a), GeometrySet(b))
                )

    def _pairs_within(self, q, distance: float):
        found = self._query(q).ComputeSignedDistancePairwiseClosestPoints(distance)
        return [(r.id_A, r.id_B) for r in found]

    def min_distance(self, q: np.ndarray, beyond: float = 0.05) -> np.ndarray:
        """Per configuration of q (N, 7): the least distance between two shapes that may
        not touch, or `beyond` where none comes closer than that (m)."""
        return super().min_distance(q, beyond)


# One SelfContact per arm (its model file and task configuration) and process: each builds
# a probe plant of its own, and a worker judges many runs and draws of the same arm (the
# run metrics and the oracle's certificates alike).
_SELF_CONTACTS: dict = {}


def self_contact(model, q_task) -> SelfContact:
    """The arm's SelfContact, built the first time this process asks for it."""
    key = (model.file, tuple(q_task))
    if key not in _SELF_CONTACTS:
        _SELF_CONTACTS[key] = SelfContact(model, q_task)
    return _SELF_CONTACTS[key]


def _arm_joints_below(plant, instance) -> dict:
    """Body index -> the number of moving joints between it and the base."""
    inbound = {}
    for ji in plant.GetJointIndices(instance):
        joint = plant.get_joint(ji)
        inbound[joint.child_body().index()] = joint
    out = {}
    for b in plant.GetBodyIndices(instance):
        n, body = 0, plant.get_body(b)
        while body.index() in inbound:
            joint = inbound[body.index()]
            n += joint.num_positions() > 0
            body = joint.parent_body()
        out[b] = n
    return out
