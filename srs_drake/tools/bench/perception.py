"""Extraction next to the depth render, and the closed-loop real-time factors."""

from __future__ import annotations

import statistics
import time

import numpy as np

from srs_drake.tools.bench.timing import median_time_per_call


def bench_perception(quick: bool = False) -> dict[str, float]:
    """Obstacle extraction per 640x480 frame next to the depth render per frame (Drake's
    RenderEngineVtk), on the same scene: the arm, a floor and a 5 cm sphere; and a whole
    frame (render and extraction) with two cameras on opposite sides (two renders, the
    points fused) against one."""
    from pydrake.systems.framework import DiagramBuilder

    from srs_drake.core.obstacle_path import ObstacleSpec
    from srs_drake.core.perception import CameraConfig
    from srs_drake.plant.arm_plant import add_arm_plant
    from srs_drake.plant.arm_reader import load_srs_arm
    from srs_drake.plant.models import ARM
    from srs_drake.plant.scene import add_depth_camera
    from srs_drake.systems.obstacle_extractor import ObstacleExtractor
    from srs_drake.systems.scripted_obstacle import ScriptedObstacle

    arm = load_srs_arm(ARM)
    q = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])
    O = arm.points(q)["E"] + [0.0, 0.25, 0.0]
    builder = DiagramBuilder()
    plant, sg, inst = add_arm_plant(builder, q0=q, floor=True)
    obstacle = builder.AddSystem(ScriptedObstacle(sg, [ObstacleSpec(((0.0, *O),))]))
    builder.Connect(
        obstacle.GetOutputPort("geometry_pose"), sg.get_source_pose_port(obstacle.source_id)
    )
    camera, intr, R_WC, p_WC = add_depth_camera(builder, sg)
    opposite = CameraConfig(position=[-1.3, 0.0, 1.2], target=[0.35, 0.0, 0.6])
    camera_2, intr_2, R_2, p_2 = add_depth_camera(builder, sg, opposite, name="opposite")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    cam_ctx = camera.GetMyContextFromRoot(ctx)
    cam_ctx_2 = camera_2.GetMyContextFromRoot(ctx)
    plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
    repeats, calls = (5, 10) if quick else (9, 20)
    qs = [q + 0.01 * k for k in range(calls)]

    def render():
        for qk in qs:  # a new arm pose per frame, so nothing is cached
            plant.SetPositions(plant_ctx, inst, qk)
            camera.depth_image_32F_output_port().Eval(cam_ctx)

    t_render = median_time_per_call(render, 1, repeats) / calls
    depth = np.asarray(camera.depth_image_32F_output_port().Eval(cam_ctx).data)[:, :, 0].copy()
    depth[(depth < 0.8) | (depth > 4.0)] = 0.0
    extractor = ObstacleExtractor(arm, intr, R_WC, p_WC)
    t_extract = median_time_per_call(lambda: extractor.extract(depth, q), calls, repeats)
    fused = ObstacleExtractor(arm, intr, R_WC, p_WC, more_cameras=[(intr_2, R_2, p_2, opposite)])

    def frame(cameras):
        for qk in qs:
            plant.SetPositions(plant_ctx, inst, qk)
            depths = []
            for cam, c in cameras:
                d = np.asarray(cam.depth_image_32F_output_port().Eval(c).data)[:, :, 0]
                depths.append(np.where((d >= 0.8) & (d <= 4.0), d, 0.0))
            (extractor if len(depths) == 1 else fused).extract_all(depths, qk)

    t_one = median_time_per_call(lambda: frame([(camera, cam_ctx)]), 1, repeats) / calls
    t_two = (
        median_time_per_call(lambda: frame([(camera, cam_ctx), (camera_2, cam_ctx_2)]), 1, repeats)
        / calls
    )
    return {
        "render_depth_frame_ms": 1e3 * t_render,
        "extractor_frame_ms": 1e3 * t_extract,
        "extractor_vs_render": t_extract / t_render,
        "one_camera_frame_ms": 1e3 * t_one,
        "two_camera_frame_ms": 1e3 * t_two,
        "two_cameras_vs_one": t_two / t_one,
    }


def bench_loop(quick: bool = False) -> dict[str, float]:
    """Closed-loop real-time factors in one run: the whole diagram (camera 640x480 at
    30 Hz), the same without perception and reaction,
    a camera-only diagram (plant, SceneGraph, RgbdSensor, DepthSensor: the render bound),
    and the whole diagram on the KUKA iiwa 14 mesh description of scenarios/iiwa.yaml (when
    pybullet, which ships it, is installed) against the shipped primitive model's."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.plant.arm_plant import add_arm_plant
    from srs_drake.plant.scene import add_depth_camera
    from srs_drake.systems.depth_sensor import DepthSensor

    duration = 1.0 if quick else 3.0
    scenario = load_scenario("elbow")
    scenario.duration = duration

    def rtf(diagram) -> float:
        sim = Simulator(diagram)
        sim.Initialize()
        t0 = time.perf_counter()
        sim.AdvanceTo(duration)
        return duration / (time.perf_counter() - t0)

    def camera_only():
        builder = DiagramBuilder()
        plant, sg, inst = add_arm_plant(builder, q0=scenario.arm.q_task, floor=True)
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(7)))
        builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(inst))
        camera, _, _, _ = add_depth_camera(builder, sg, scenario.camera)
        sensor = builder.AddSystem(DepthSensor(scenario.camera))
        builder.Connect(camera.depth_image_32F_output_port(), sensor.GetInputPort("depth_image_in"))
        return builder.Build()

    reps = 1 if quick else 3
    out = {
        "realtime_factor": statistics.median(
            rtf(build_diagram(scenario).diagram) for _ in range(reps)
        ),
        "realtime_factor_no_camera": statistics.median(
            rtf(build_diagram(scenario, method="none").diagram) for _ in range(reps)
        ),
        "realtime_factor_camera_only": statistics.median(rtf(camera_only()) for _ in range(reps)),
    }
    out["realtime_factor_vs_camera_only"] = (
        out["realtime_factor"] / out["realtime_factor_camera_only"]
    )
    mesh = _mesh_arm_scenario(duration)
    if mesh is not None:
        out["realtime_factor_mesh_arm"] = statistics.median(
            rtf(build_diagram(mesh).diagram) for _ in range(reps)
        )
        out["mesh_arm_vs_shipped"] = out["realtime_factor_mesh_arm"] / out["realtime_factor"]
    return out


def _mesh_arm_scenario(duration: float):
    """iiwa.yaml's elbow experiment, or None (one line) if its description is missing."""
    from srs_drake.assembly.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario("elbow", "iiwa")
        from srs_drake.plant.arm_preparation import prepare_arm

        prepare_arm(scenario.arm)
    except (ScenarioError, ValueError) as e:
        print(f"bench: no mesh-arm row: {e}")
        return None
    scenario.duration = duration
    return scenario
