"""Meshcat beside a diagram: the arm and obstacles as SceneGraph draws them, and the
markers of a replay (the pose command's tip frame, the perceived obstacle points)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer


def add_meshcat(a, meshcat):
    """A MeshcatVisualizer (illustration role, 32 Hz) and ReplayMarkers in the
    DiagramAssembly a, on the pydrake Meshcat given; returns the visualizer."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

    from srs_drake.systems.replay_markers import ReplayMarkers

    b = a.builder
    perceives = a.extractor is not None
    num_points = a.s.reaction.num_points if perceives else 1
    markers = a.add("replay_markers", ReplayMarkers(a.scene_graph, num_points))
    b.Connect(
        markers.GetOutputPort("geometry_pose"),
        a.scene_graph.get_source_pose_port(markers.source_id),
    )
    b.Connect(a.command, markers.GetInputPort("pose_command"))
    if perceives:
        points = a.extractor.GetOutputPort("obstacle_points")
        found = a.extractor.GetOutputPort("obstacle_found")
    else:
        none = a.add("no_obstacle_point", ConstantVectorSource(np.zeros(4)))
        split = a.add("no_obstacle_split", Demultiplexer([3, 1]))
        b.Connect(none.get_output_port(), split.get_input_port())
        points, found = split.get_output_port(0), split.get_output_port(1)
    b.Connect(points, markers.GetInputPort("obstacle_points"))
    b.Connect(found, markers.GetInputPort("obstacle_found"))
    return MeshcatVisualizer.AddToBuilder(
        b,
        a.scene_graph,
        meshcat,
        MeshcatVisualizerParams(role=Role.kIllustration, publish_period=1 / 32),
    )
