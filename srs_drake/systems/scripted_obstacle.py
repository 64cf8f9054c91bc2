"""ScriptedObstacle: obstacles moved along timed waypoints, as a SceneGraph source."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Capsule,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    RenderLabel,
    Rgba,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from srs_drake.core.obstacle_path import obstacle_bodies

OBSTACLE_LABEL_BASE = 100  # render label of obstacle body k: 100 + k (the arm's: body indices)


class ScriptedObstacle(LeafSystem):
    """Moves obstacles along timed waypoints (a person's arm: its three capsules along
    its reach); SceneGraph renders them (perception role, label 100 + k for body k) and
    Meshcat shows them (illustration role). They have no proximity
    role, so they never touch the arm's dynamics; ClearanceMonitor measures the true
    clearance from their shapes.

    .. pydrake_system::

        name: ScriptedObstacle
        input_ports:
        - clock (with clock_input)
        output_ports:
        - geometry_pose
        - p_WO

    p_WO is the centre of every obstacle body (3 n for n bodies: one per sphere or
    capsule, three per person's arm), for logging and metrics. With
    clock_input=True the paths follow an input port `clock` (1: the experiment's time,
    e.g. ExperimentClock's) instead of the simulator's time.
    """

    def __init__(self, scene_graph, obstacles, color=(0.9, 0.25, 0.2, 1.0), clock_input=False):
        super().__init__()
        self._clock = self.DeclareVectorInputPort("clock", 1) if clock_input else None
        time_ticket = self._clock.ticket() if clock_input else self.time_ticket()
        self._specs = tuple(obstacles)
        if not self._specs:
            raise ValueError("ScriptedObstacle needs at least one obstacle")
        for spec in self._specs:
            spec.validate()
        self._bodies = obstacle_bodies(self._specs)
        self._source_id = scene_graph.RegisterSource("scripted_obstacle")
        self._frame_ids, self._geometry_ids = [], []
        for k, spec in enumerate(self._bodies):
            frame_id = scene_graph.RegisterFrame(self._source_id, GeometryFrame(f"obstacle_{k}"))
            shape = (
                Sphere(spec.radius) if spec.shape == "sphere" else Capsule(spec.radius, spec.length)
            )
            geometry = GeometryInstance(RigidTransform(), shape, f"obstacle_{k}")
            geometry.set_illustration_properties(MakePhongIllustrationProperties(color))
            perception = PerceptionProperties()
            perception.AddProperty("phong", "diffuse", Rgba(*color))
            perception.AddProperty("label", "id", RenderLabel(OBSTACLE_LABEL_BASE + k))
            geometry.set_perception_properties(perception)
            self._geometry_ids.append(
                scene_graph.RegisterGeometry(self._source_id, frame_id, geometry)
            )
            self._frame_ids.append(frame_id)
        self.DeclareAbstractOutputPort(
            "geometry_pose",
            lambda: AbstractValue.Make(FramePoseVector()),
            self._calc_poses,
            {time_ticket},
        )
        self.DeclareVectorOutputPort(
            "p_WO", 3 * len(self._bodies), self._calc_centres, {time_ticket}
        )

    @property
    def source_id(self):
        return self._source_id

    @property
    def geometry_ids(self):
        return tuple(self._geometry_ids)

    @property
    def specs(self):
        """The scenario's obstacles."""
        return self._specs

    @property
    def bodies(self):
        """Their rigid bodies, in the order of geometry_ids and p_WO (core.obstacle_path)."""
        return self._bodies

    def _time(self, context) -> float:
        return context.get_time() if self._clock is None else float(self._clock.Eval(context)[0])

    def _calc_poses(self, context, output):
        t = self._time(context)
        poses = output.get_mutable_value()
        for body, frame_id in zip(self._bodies, self._frame_ids):
            R, p = body.pose(t)
            poses.set_value(frame_id, RigidTransform(RotationMatrix(R), p))

    def _calc_centres(self, context, output):
        t = self._time(context)
        output.SetFromVector(np.concatenate([b.position(t) for b in self._bodies]))
