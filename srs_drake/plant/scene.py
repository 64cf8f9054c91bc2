"""The simulated scene around the arm: a floor, static boxes, the renderer and the depth
camera."""

from __future__ import annotations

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

from srs_drake.core.perception import CameraConfig, CameraIntrinsics, look_at

RENDERER = "vtk"


def add_floor(plant, size: float = 6.0) -> None:
    """A floor (top face at z = 0) the camera sees; before plant.Finalize()."""
    X = RigidTransform([0.0, 0.0, -0.01])
    plant.RegisterVisualGeometry(
        plant.world_body(), X, Box(size, size, 0.02), "floor", np.array([0.55, 0.55, 0.5, 1.0])
    )


def add_boxes(plant, boxes) -> None:
    """The scenario's static boxes (BoxSpec), welded to the world, rendered and shown;
    before plant.Finalize()."""
    for k, box in enumerate(boxes):
        X = RigidTransform(RotationMatrix(box.rotation()), np.asarray(box.position, float))
        color = np.array([0.62, 0.45, 0.3, 1.0])
        plant.RegisterVisualGeometry(plant.world_body(), X, Box(*box.size), f"box_{k}", color)


def add_depth_camera(builder, scene_graph, camera: CameraConfig | None = None, name="kinect"):
    """A depth-only RgbdSensor placed and sized as `camera` says (the paper's Kinect by
    default), and the VTK renderer if the scene has none.

    Returns (sensor, intrinsics, R_WC, p_WC). The renderer's depth range (0.1-10 m) is
    wider than the Kinect's; DepthSensor applies the camera's valid range.
    """
    camera = camera or CameraConfig()
    if not scene_graph.HasRenderer(RENDERER):
        scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    info = CameraInfo(width=camera.width, height=camera.height, fov_y=camera.fov_y)
    core = RenderCameraCore(RENDERER, info, ClippingRange(0.05, 12.0), RigidTransform())
    depth_camera = DepthRenderCamera(core, DepthRange(0.1, 10.0))
    p_WC = np.asarray(camera.position, float)
    R_WC = look_at(p_WC, camera.target)
    X_WC = RigidTransform(RotationMatrix(R_WC), p_WC)
    sensor = builder.AddNamedSystem(
        name, RgbdSensor(scene_graph.world_frame_id(), X_WC, depth_camera, False)
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor, CameraIntrinsics.from_camera_info(info), R_WC, p_WC
