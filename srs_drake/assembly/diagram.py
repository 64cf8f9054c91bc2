"""build_diagram(scenario): the whole RVG pipeline around the arm plant (ARCHITECTURE.md 1).

ScriptedObstacle -> SceneGraph -> RgbdSensor (depth) -> DepthSensor (30 Hz) ->
ObstacleExtractor (30 Hz) -> ReactionVectorGenerator (120 ms) -> VectorOtg (1 ms) ->
AnalyticIk (1 ms) -> ImpedanceController -> MultibodyPlant (1 ms), with the speed scale
fed back from AnalyticIk to VectorOtg, ClearanceMonitor on SceneGraph, and loggers for
every signal a metric or a plot needs. TaskPoseSource gives the task pose (constant, or
moving along the scenario's task waypoints) to the RVG's attraction.

The method (srs_drake.assembly.scenario.METHODS) selects what reacts: "rvg" and "rvg-event" (the
event-triggered RVG) and "tip-only" (Gamma = {tip}) as above; "stop-only" keeps the
camera and extractor but no RVG: the vOTG follows the task and ProximitySpeedScale slows
it near the perceived obstacle; "none" (the baseline) leaves perception and reaction
out: the arm follows the task while the same obstacles move, and its clearance is
measured the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from srs_drake.assembly.scenario import METHODS, Scenario
from srs_drake.core.kinematics import SrsArm
from srs_drake.core.perception import ExtractorParams
from srs_drake.core.reaction import RvgParams
from srs_drake.core.votg import PoseOtgLimits
from srs_drake.plant.arm_plant import add_arm_plant, make_controller_plant
from srs_drake.plant.scene import add_depth_camera
from srs_drake.systems.analytic_ik import AnalyticIk
from srs_drake.systems.clearance_monitor import ClearanceMonitor
from srs_drake.systems.depth_sensor import DepthSensor, DepthSensorConfig
from srs_drake.systems.impedance_controller import ImpedanceController
from srs_drake.systems.obstacle_extractor import ObstacleExtractor
from srs_drake.systems.proximity_speed_scale import ProximitySpeedScale
from srs_drake.systems.reaction_vector_generator import ReactionVectorGenerator
from srs_drake.systems.scripted_obstacle import ObstacleSpec, ScriptedObstacle
from srs_drake.systems.task_pose_source import TaskPoseSource
from srs_drake.systems.vector_otg import VectorOtg


@dataclass
class BuiltDiagram:
    diagram: object
    scenario: Scenario
    avoidance: bool  # whether anything reacts to the obstacle (method != "none")
    arm: SrsArm
    plant: object
    instance: object
    scene_graph: object
    systems: dict = field(default_factory=dict)
    loggers: dict = field(default_factory=dict)
    visualizer: object = None
    method: str = "rvg"


def rvg_params(s: Scenario, method: str = "rvg") -> RvgParams:
    """The RVG parameters of a scenario; method "tip-only" sets Gamma = {tip}."""
    r = s.reaction
    return RvgParams(
        d_max=r.d_max,
        rho=r.rho,
        k_theta=r.k_theta,
        k_psi=r.k_psi,
        shape=r.shape,
        tip_point=r.tip_point,
        modes=("tip",) if method == "tip-only" else tuple(r.modes),
        attraction=r.attraction,
        omega_max=r.omega_max,
        psi_step_max=r.psi_step_max,
        signs=r.signs,
        weights=tuple(r.weights),
    )


def obstacle_specs(s: Scenario) -> list[ObstacleSpec]:
    """The scenario's obstacles (`obstacles`, or the single `obstacle`)."""
    return [
        ObstacleSpec(
            waypoints=tuple(tuple(float(x) for x in w) for w in o.waypoints),
            radius=o.radius,
            shape=o.shape,
            length=o.length,
            rpy=tuple(math.radians(a) for a in o.rpy_deg),
        )
        for o in (s.obstacles or [s.obstacle])
    ]


def rvg_trigger(s: Scenario, method: str) -> str:
    return "event" if method == "rvg-event" else s.reaction.trigger


def build_diagram(
    scenario: Scenario,
    avoidance: bool = True,
    meshcat=None,
    log_period: float = 1e-3,
    method: str | None = None,
) -> BuiltDiagram:
    """The diagram of one scenario. method: one of METHODS (default: the scenario's, or
    "none" with avoidance=False). meshcat: a pydrake Meshcat to visualise in (or None)."""
    s = scenario
    method = method or (s.method if avoidance else "none")
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    perceive = method != "none"
    react = method in ("rvg", "rvg-event", "tip-only")
    q_task = np.asarray(s.arm.q_task, float)
    builder = DiagramBuilder()
    plant, scene_graph, instance = add_arm_plant(
        builder, time_step=s.arm.time_step, model=s.arm.model, q0=q_task, floor=True
    )
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    arm = SrsArm.from_plant(plant, instance)
    if not arm.within_limits(q_task):
        raise ValueError(f"scenario '{s.name}': arm.q_task is outside the joint limits")
    systems = {}

    def add(name, system):
        systems[name] = builder.AddNamedSystem(name, system)
        return systems[name]

    obstacle = add("scripted_obstacle", ScriptedObstacle(scene_graph, obstacle_specs(s)))
    builder.Connect(
        obstacle.GetOutputPort("geometry_pose"),
        scene_graph.get_source_pose_port(obstacle.source_id),
    )
    v = s.votg
    limits = PoseOtgLimits(
        v.position_a_max,
        v.position_v_max,
        v.orientation_a_max,
        v.orientation_v_max,
        v.arm_angle_a_max,
        v.arm_angle_v_max,
    )
    otg = add(
        "vector_otg",
        VectorOtg.from_configuration(
            arm, q_task, limits=limits, period=v.period, synchronized=v.synchronized
        ),
    )
    ik = add("analytic_ik", AnalyticIk(arm, q_task, period=v.period))
    controller = add(
        "impedance_controller",
        ImpedanceController(
            make_controller_plant(s.arm.model), s.arm.stiffness, s.arm.damping_ratio
        ),
    )
    monitor = add("clearance_monitor", ClearanceMonitor(scene_graph, plant, instance, obstacle))
    builder.Connect(scene_graph.get_query_output_port(), monitor.GetInputPort("geometry_query"))
    state = plant.get_state_output_port(instance)
    loggers = {}

    def log(name, port, period=log_period):
        loggers[name] = LogVectorOutput(port, builder, publish_period=period)
        loggers[name].set_name(f"log_{name}")

    task = add("task_pose", TaskPoseSource(arm, q_task, s.task.waypoints))
    K = s.reaction.num_points

    if perceive:
        c = s.camera
        camera, intr, R_WC, p_WC = add_depth_camera(
            builder,
            scene_graph,
            c.position,
            c.target,
            c.width,
            c.height,
            math.radians(c.fov_y_deg),
            name="rgbd_sensor",
        )
        systems["rgbd_sensor"] = camera
        sensor = add(
            "depth_sensor",
            DepthSensor(
                c.width,
                c.height,
                DepthSensorConfig(
                    period=c.period,
                    z_min=c.z_min,
                    z_max=c.z_max,
                    noise=c.noise,
                    pixel_dropout=c.pixel_dropout,
                    frame_drop=c.frame_drop,
                    latency_frames=c.latency_frames,
                    seed=c.seed,
                ),
            ),
        )
        builder.Connect(camera.depth_image_32F_output_port(), sensor.GetInputPort("depth_image_in"))
        extractor = add(
            "obstacle_extractor",
            ObstacleExtractor(
                arm,
                intr,
                R_WC,
                p_WC,
                ExtractorParams(
                    z_min=c.z_min,
                    z_max=c.z_max,
                    stride=c.stride,
                    self_margin=c.self_margin,
                    num_clusters=K,
                ),
                period=c.period,
            ),
        )
        builder.Connect(sensor.GetOutputPort("depth_image"), extractor.GetInputPort("depth_image"))
        builder.Connect(state, extractor.GetInputPort("arm_state"))
    if react:
        rvg = add(
            "reaction_vector_generator",
            ReactionVectorGenerator(
                arm,
                q_task,
                rvg_params(s, method),
                period=s.reaction.period,
                num_points=K,
                trigger=rvg_trigger(s, method),
                frame_period=s.camera.period,
            ),
        )
        for name in ("obstacle_points", "obstacle_found"):
            builder.Connect(extractor.GetOutputPort(name), rvg.GetInputPort(name))
        builder.Connect(state, rvg.GetInputPort("arm_state"))
        builder.Connect(task.get_output_port(), rvg.GetInputPort("task_pose"))
        builder.Connect(otg.GetOutputPort("pose_command"), rvg.GetInputPort("pose_command"))
        builder.Connect(rvg.GetOutputPort("pose_target"), otg.GetInputPort("pose_target"))
    else:
        builder.Connect(task.get_output_port(), otg.GetInputPort("pose_target"))
    speed_scale = ik.GetOutputPort("speed_scale")
    if method == "stop-only":
        scale = add(
            "proximity_speed_scale",
            ProximitySpeedScale(s.stop_only.d_thr, s.stop_only.scale_at_contact, K),
        )
        builder.Connect(speed_scale, scale.GetInputPort("speed_scale_in"))
        for name in ("obstacle_distance", "obstacle_found"):
            builder.Connect(extractor.GetOutputPort(name), scale.GetInputPort(name))
        speed_scale = scale.GetOutputPort("speed_scale")
        log("speed_scale", speed_scale)

    builder.Connect(otg.GetOutputPort("pose_command"), ik.GetInputPort("pose_command"))
    builder.Connect(speed_scale, otg.GetInputPort("speed_scale"))
    builder.Connect(ik.GetOutputPort("desired_state"), controller.GetInputPort("desired_state"))
    builder.Connect(
        ik.GetOutputPort("desired_acceleration"), controller.GetInputPort("desired_acceleration")
    )
    builder.Connect(state, controller.GetInputPort("estimated_state"))
    builder.Connect(controller.GetOutputPort("actuation"), plant.get_actuation_input_port(instance))

    log("arm_state", state)
    log("pose_command", otg.GetOutputPort("pose_command"))
    log("ik_status", ik.GetOutputPort("status"))
    log("obstacle_center", obstacle.GetOutputPort("p_WO"))
    log("task_pose", task.get_output_port())
    # Sampled every 10 ms: the exact clearance at every plant step is computed from the
    # state log afterwards (srs_drake.plant.arm_geometry); these are for plots and cross-checks.
    log("clearance", monitor.GetOutputPort("clearance"), 0.01)
    log("saturation", controller.GetOutputPort("saturation"), 0.01)
    if react:
        log("pose_target", systems["reaction_vector_generator"].GetOutputPort("pose_target"))
        log("rvg_status", systems["reaction_vector_generator"].GetOutputPort("status"))
        log("reaction", systems["reaction_vector_generator"].GetOutputPort("reaction"))
    if perceive:
        log("obstacle_points", systems["obstacle_extractor"].GetOutputPort("obstacle_points"))
        log("obstacle_found", systems["obstacle_extractor"].GetOutputPort("obstacle_found"))
        log("camera_status", systems["depth_sensor"].GetOutputPort("status"))
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

        from srs_drake.systems.replay_markers import ReplayMarkers

        markers = add("replay_markers", ReplayMarkers(scene_graph, K if perceive else 1))
        builder.Connect(
            markers.GetOutputPort("geometry_pose"),
            scene_graph.get_source_pose_port(markers.source_id),
        )
        builder.Connect(otg.GetOutputPort("pose_command"), markers.GetInputPort("pose_command"))
        if perceive:
            ex = systems["obstacle_extractor"]
            builder.Connect(
                ex.GetOutputPort("obstacle_points"), markers.GetInputPort("obstacle_points")
            )
            builder.Connect(
                ex.GetOutputPort("obstacle_found"), markers.GetInputPort("obstacle_found")
            )
        else:
            none = add("no_obstacle_point", ConstantVectorSource(np.zeros(4)))
            from pydrake.systems.primitives import Demultiplexer

            split = add("no_obstacle_split", Demultiplexer([3, 1]))
            builder.Connect(none.get_output_port(), split.get_input_port())
            builder.Connect(split.get_output_port(0), markers.GetInputPort("obstacle_points"))
            builder.Connect(split.get_output_port(1), markers.GetInputPort("obstacle_found"))

        visualizer = MeshcatVisualizer.AddToBuilder(
            builder,
            scene_graph,
            meshcat,
            MeshcatVisualizerParams(role=Role.kIllustration, publish_period=1 / 32),
        )
    diagram = builder.Build()
    diagram.set_name("srs_drake" if method == "rvg" else f"srs_drake_{method.replace('-', '_')}")
    return BuiltDiagram(
        diagram,
        s,
        method != "none",
        arm,
        plant,
        instance,
        scene_graph,
        systems,
        loggers,
        visualizer,
        method,
    )
