"""The simulated scene around the arm: a floor, the renderer and the Kinect-like camera."""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import (
    Box,
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from srs_drake.core.perception import CameraIntrinsics, look_at

RENDERER = "vtk"
# The paper's Kinect (section V-A): 1.85 m from the base horizontally, 1 m high; 640x480,
# Kinect v1 vertical field of view 43 degrees. It looks at the arm's workspace.
KINECT_POSITION = (1.85, 0.0, 1.0)
KINECT_TARGET = (0.35, 0.0, 0.65)
KINECT_WIDTH, KINECT_HEIGHT = 640, 480
KINECT_FOV_Y = math.radians(43.0)


def add_floor(plant, size: float = 6.0) -> None:
    """A floor (top face at z = 0) the camera sees; before plant.Finalize()."""
    X = RigidTransform([0.0, 0.0, -0.01])
    plant.RegisterVisualGeometry(
        plant.world_body(), X, Box(size, size, 0.02), "floor", np.array([0.55, 0.55, 0.5, 1.0])
    )


def add_depth_camera(
    builder,
    scene_graph,
    position=KINECT_POSITION,
    target=KINECT_TARGET,
    width=KINECT_WIDTH,
    height=KINECT_HEIGHT,
    fov_y=KINECT_FOV_Y,
    name="kinect",
):
    """A depth-only RgbdSensor (and the VTK renderer if the scene has none).

    Returns (sensor, intrinsics, R_WC, p_WC). The renderer's depth range (0.1-10 m) is
    wider than the Kinect's; DepthSensor applies the Kinect's 0.8-4.0 m.
    """
    if not scene_graph.HasRenderer(RENDERER):
        scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    info = CameraInfo(width=width, height=height, fov_y=fov_y)
    core = RenderCameraCore(RENDERER, info, ClippingRange(0.05, 12.0), RigidTransform())
    depth_camera = DepthRenderCamera(core, DepthRange(0.1, 10.0))
    R_WC = look_at(position, target)
    X_WC = RigidTransform(RotationMatrix(R_WC), np.asarray(position, float))
    sensor = builder.AddNamedSystem(
        name, RgbdSensor(scene_graph.world_frame_id(), X_WC, depth_camera, False)
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor, CameraIntrinsics.from_camera_info(info), R_WC, np.asarray(position, float)
