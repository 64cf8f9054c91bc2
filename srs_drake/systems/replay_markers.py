"""ReplayMarkers: the closest obstacle point and the commanded tip, for Meshcat."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    MakePhongIllustrationProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from srs_drake.core.pose import POSE_SIZE

_FAR = np.array([0.0, 0.0, -10.0])  # where a marker waits while there is nothing to show


class ReplayMarkers(LeafSystem):
    """Two small spheres that follow the closest obstacle point the extractor reports
    (light blue, hidden when none is found) and the vOTG's commanded tip position (red).
    Illustration role only: Meshcat shows them, the camera and the dynamics never see
    them.

    .. pydrake_system::

        name: ReplayMarkers
        input_ports:
        - obstacle_points
        - obstacle_found
        - pose_command
        output_ports:
        - geometry_pose
    """

    def __init__(self, scene_graph, num_points: int = 1):
        super().__init__()
        self._source_id = scene_graph.RegisterSource("replay_markers")
        self._frames = []
        for name, color, r in (
            ("closest_point", (0.3, 0.8, 1.0, 1.0), 0.015),
            ("commanded_tip", (1.0, 0.1, 0.1, 0.8), 0.02),
        ):
            frame = scene_graph.RegisterFrame(self._source_id, GeometryFrame(name))
            geometry = GeometryInstance(RigidTransform(), Sphere(r), name)
            geometry.set_illustration_properties(MakePhongIllustrationProperties(color))
            scene_graph.RegisterGeometry(self._source_id, frame, geometry)
            self._frames.append(frame)
        # The extractor's k points; the first (the nearest to the arm) is shown.
        self._points = self.DeclareVectorInputPort("obstacle_points", 3 * num_points)
        self._found = self.DeclareVectorInputPort("obstacle_found", num_points)
        self._command = self.DeclareVectorInputPort("pose_command", POSE_SIZE)
        self.DeclareAbstractOutputPort(
            "geometry_pose",
            lambda: AbstractValue.Make(FramePoseVector()),
            self._calc,
            {self._points.ticket(), self._found.ticket(), self._command.ticket()},
        )

    @property
    def source_id(self):
        return self._source_id

    def _calc(self, context, output):
        poses = output.get_mutable_value()
        found = self._found.Eval(context)[0] > 0.5
        p = np.asarray(self._points.Eval(context))[:3] if found else _FAR
        poses.set_value(self._frames[0], RigidTransform(p))
        poses.set_value(self._frames[1], RigidTransform(self._command.Eval(context)[0:3]))
