"""build_diagram(scenario): the whole RVG pipeline around the arm plant.

ScriptedObstacle -> SceneGraph -> RgbdSensor (depth) -> DepthSensor (30 Hz) ->
ObstacleExtractor (30 Hz) -> the method's reaction (the RVG every 120 ms) -> CommandStream
(the vOTG and the analytic IK in one 1 ms system, the IK's speed scale fed back to the vOTG
inside) -> ImpedanceController -> MultibodyPlant (1 ms), with ClearanceMonitor on
SceneGraph, and loggers for every signal a metric or a plot needs. TaskPoseSource gives
the task pose (constant, or moving along the scenario's task waypoints) to the RVG's
attraction.

The method is the one switch (assembly.methods: what perception it gets, which system
reacts, whether that system sets the command stream's pose target or commands the joint
controller itself); "none" (the baseline) leaves perception and reaction out: the arm
follows the task while the same obstacles move, and its clearance is measured the same
way. The scenario's parameter classes are handed to the systems as they are.

DiagramAssembly is the builder every pipeline variant uses (the run here, the oracle's
observation and certificate diagrams, the real arm's robot and controller sides): each
is a named function that calls its steps.
"""

import dataclasses
import re
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from srs_drake.assembly.arm_setup import check_arm, set_up_arm
from srs_drake.assembly.methods import Method, get_method
from srs_drake.assembly.scenario import Scenario
from srs_drake.core.kinematics import SrsArm
from srs_drake.plant.arm_geometry import ArmGeometry
from srs_drake.plant.arm_plant import make_controller_plant
from srs_drake.plant.scene import add_depth_camera
from srs_drake.systems.clearance_monitor import ClearanceMonitor
from srs_drake.systems.command_stream import CommandStream
from srs_drake.systems.depth_sensor import DepthSensor
from srs_drake.systems.impedance_controller import ImpedanceController
from srs_drake.systems.obstacle_extractor import ObstacleExtractor
from srs_drake.systems.obstacle_tracker import ObstacleTracker
from srs_drake.systems.proximity_speed_scale import ProximitySpeedScale
from srs_drake.systems.scripted_obstacle import ScriptedObstacle
from srs_drake.systems.task_pose_source import TaskPoseSource

__all__ = ["BuiltDiagram", "DiagramAssembly", "build_diagram", "check_arm", "rvg_params"]


@dataclass
class BuiltDiagram:
    diagram: object
    scenario: Scenario
    method: str
    arm: SrsArm
    plant: object
    instance: object
    scene_graph: object
    systems: dict = field(default_factory=dict)
    loggers: dict = field(default_factory=dict)
    visualizer: object = None
    geometry: ArmGeometry | None = None  # the arm's collision shapes and how they move
    model: object = None  # the PreparedArm the plant was built from
    # The LCM subscribers' message guards by subscriber name (plant.lcm_guard), on a
    # real arm's processes: their counts of dropped messages.
    guards: dict = field(default_factory=dict)
    method_spec: Method | None = None  # the registry's entry (or the variant's own)

    @property
    def avoidance(self) -> bool:
        """Whether anything reacts to the obstacle (method != "none")."""
        return self.method != "none"


def rvg_params(s: Scenario, method: str | Method = "rvg"):
    """The scenario's RVG parameters as the method runs them (assembly.methods)."""
    return (method if isinstance(method, Method) else get_method(method)).rvg_params(s)


def build_diagram(
    scenario: Scenario,
    meshcat=None,
    log_period: float = 1e-3,
    method: str | None = None,
) -> BuiltDiagram:
    """The diagram of one scenario. method: a registered method's name (default: the
    scenario's). meshcat: a pydrake Meshcat to visualise in (or None)."""
    a = DiagramAssembly(scenario, method or scenario.method, log_period)
    m = a.method_spec
    a.add_plant()
    a.add_obstacles()
    a.add_joint_control()
    if m.perceives:
        a.add_perception()
    a.add_method_system()
    a.add_loggers()
    if meshcat is not None:
        from srs_drake.assembly.visualization import add_meshcat

        a.visualizer = add_meshcat(a, meshcat)
    return a.build()


class DiagramAssembly:
    """The builder of one diagram, step by step (the steps of build_diagram). Every
    field is declared here; the steps set them."""

    def __init__(self, s: Scenario, method: str | Method, log_period: float):
        """method: a registered method's name, or a Method itself (a pipeline variant
        that borrows a front end without being a method a scenario can name)."""
        spec = method if isinstance(method, Method) else get_method(method)
        self.s, self.method, self.log_period = s, spec.name, log_period
        self.method_spec: Method = spec
        self.q_task = np.asarray(s.arm.q_task, float)
        self.builder = DiagramBuilder()
        self.systems, self.loggers = {}, {}
        self.guards = {}  # LCM message guards by subscriber name (real-arm processes)
        self.visualizer = None
        # The arm (add_plant): description, plant, scene graph, instance, SrsArm,
        # geometry; model_diagram keeps a plant built outside this diagram alive.
        self.model = self.plant = self.scene_graph = self.instance = None
        self.arm = self.geometry = self.model_diagram = None
        self.state = None  # the arm's [q, v] port
        self.controller_plant = self.controller = None
        self.obstacle = self.monitor = self.task = None
        # The command: the stream (vOTG + IK) or the method's joint-commanding system.
        self.stream = self.reaction = None
        self.command = self.desired_acceleration = None
        self.extractor = None
        self.obstacle_ports: dict = {}  # what perception offers the method

    def add(self, name, system):
        self.systems[name] = self.builder.AddNamedSystem(name, system)
        return self.systems[name]

    def log(self, name, port, period=None):
        logger = LogVectorOutput(port, self.builder, publish_period=period or self.log_period)
        logger.set_name(f"log_{name}")
        self.loggers[name] = logger

    def add_plant(self, builder=None):
        """The arm's plant (with the floor) in this diagram, or, given another builder, in
        that one (a process that only reads the arm's state from a robot needs the
        plant's kinematics and geometry, not its dynamics)."""
        setup = set_up_arm(self.s, builder or self.builder)
        self.model, self.plant, self.scene_graph = setup.model, setup.plant, setup.scene_graph
        self.instance, self.arm, self.geometry = setup.instance, setup.arm, setup.geometry
        self.state = self.plant.get_state_output_port(self.instance) if builder is None else None

    def add_plant_model(self):
        """The arm's plant for its kinematics and geometry only, outside this diagram (a
        process that reads the arm's state from a robot); kept alive here."""
        builder = DiagramBuilder()
        self.add_plant(builder)
        self.model_diagram = builder.Build()

    def add_controller_plant(self):
        """The controller's model of the arm (the plant without the floor)."""
        self.controller_plant = make_controller_plant(self.model)
        return self.controller_plant

    def use_state(self, port):
        """The arm's [q, v] comes from port (a robot's status) instead of the plant."""
        self.state = port

    def use_pose_command(self, port):
        """The pose command the reaction reads comes from port (another process)."""
        self.command = port

    def use_obstacle_ports(self, ports: dict):
        """What perception offers the method comes from these ports (another process)."""
        self.obstacle_ports = dict(ports)

    def add_obstacles(self, clock=None, in_scene: bool = True):
        """The scripted obstacles, on the simulator's time or on a clock port; with
        in_scene=False outside the plant's SceneGraph (their poses then cost no contact
        query a Python call: the clearance to spheres is computed from the logs)."""
        from pydrake.geometry import SceneGraph

        specs = self.s.obstacles or [self.s.obstacle]
        scene = self.scene_graph if in_scene else SceneGraph()
        self.obstacle = self.add(
            "scripted_obstacle", ScriptedObstacle(scene, specs, clock_input=clock is not None)
        )
        if clock is not None:
            self.builder.Connect(clock, self.obstacle.GetInputPort("clock"))
        if in_scene:
            self.builder.Connect(
                self.obstacle.GetOutputPort("geometry_pose"),
                self.scene_graph.get_source_pose_port(self.obstacle.source_id),
            )

    def add_clearance_monitor(self):
        """ClearanceMonitor: the ground-truth distance of the arm to the obstacles."""
        self.monitor = self.add(
            "clearance_monitor",
            ClearanceMonitor(self.scene_graph, self.plant, self.instance, self.obstacle),
        )
        self.builder.Connect(
            self.scene_graph.get_query_output_port(), self.monitor.GetInputPort("geometry_query")
        )
        return self.monitor

    def add_joint_control(self):
        """The controller and, unless the method commands the joints itself, the
        CommandStream driving it."""
        s, m = self.s, self.method_spec
        self.add_controller_plant()
        self.controller = self.add(
            "impedance_controller",
            ImpedanceController(
                self.controller_plant,
                s.arm.stiffness,
                s.arm.damping_ratio,
                plant_time_step=s.arm.time_step,
                # Both command sources emit backward differences: the QP's integrator
                # every plant step, the IK every vOTG period.
                reference_period=s.arm.time_step if m.joint_command else s.votg.period,
            ),
        )
        self.add_clearance_monitor()
        self.add_task()
        if not m.joint_command:
            self.add_stream(m.speed_scale)
            self.drive(self.stream)

    def add_task(self, clock=None):
        """TaskPoseSource (on the simulator's time, or on a clock port)."""
        self.task = self.add(
            "task_pose",
            TaskPoseSource(self.arm, self.q_task, self.s.task.waypoints, clock is not None),
        )
        if clock is not None:
            self.builder.Connect(clock, self.task.GetInputPort("clock"))

    def add_stream(self, scales_speed: bool = False):
        """The CommandStream (vOTG + IK) whose pose target the method sets."""
        votg = self.s.votg
        plus = self.method_spec.plus_params(self.s)
        if plus is not None and plus.never_freeze:
            # The path the feasibility step checks is the straight one: the groups must
            # arrive together to take it.
            votg = dataclasses.replace(votg, synchronized=True)
        self.stream = self.add(
            "command_stream",
            CommandStream(self.arm, self.q_task, votg, speed_scale_input=scales_speed),
        )
        self.command = self.stream.GetOutputPort("pose_command")
        self.desired_acceleration = self.stream.GetOutputPort("desired_acceleration")

    def add_perception(self):
        """The rendered cameras, a DepthSensor each, and the front end (one camera: the
        systems rgbd_sensor and depth_sensor; camera k > 0 adds rgbd_sensor_k and
        depth_sensor_k)."""
        s, b = self.s, self.builder
        views = []
        for k, config in enumerate(s.all_cameras()):
            suffix = f"_{k}" if k else ""
            camera, intr, R_WC, p_WC = add_depth_camera(
                b, self.scene_graph, config, name=f"rgbd_sensor{suffix}"
            )
            self.systems[f"rgbd_sensor{suffix}"] = camera
            sensor = self.add(f"depth_sensor{suffix}", DepthSensor(config))
            b.Connect(camera.depth_image_32F_output_port(), sensor.GetInputPort("depth_image_in"))
            views.append((sensor, intr, R_WC, p_WC, config))
        sensor, intr, R_WC, p_WC, _ = views[0]
        self.add_front_end(
            sensor.GetOutputPort("depth_image"),
            sensor.GetOutputPort("capture_time"),
            intr,
            R_WC,
            p_WC,
            more_cameras=[
                (other.GetOutputPort("depth_image"), i, R, p, c) for other, i, R, p, c in views[1:]
            ],
        )

    def add_front_end(
        self, depth_image, capture_time, intr, R_WC, p_WC, poll: float = 0.0, more_cameras=()
    ):
        """The extractor (and the tracker, if the method's plan says so) on a depth image
        port and its capture time; obstacle_ports are what the method reads. poll > 0:
        frames arrive when they arrive (over LCM); extractor and tracker check every poll
        seconds for a new one. more_cameras: (depth image port, intrinsics, R_WC, p_WC,
        CameraConfig) of each further camera, fused by the extractor."""
        s, b = self.s, self.builder
        g = self.geometry
        # A mesh arm: a capsule per link; primitives: one per part (base, upper arm,
        # forearm, hand) of the largest primitive radius. The near filter of rvg-plus:
        # per-link capsules on every arm, and obstacle points near the arm kept.
        m = self.method_spec
        plus = m.plus_params(s)
        near = m.shared_front_end or (plus is not None and plus.near_filter)
        links = g.link_capsules() if g.has_hulls or near else None
        self.extractor = self.add(
            "obstacle_extractor",
            ObstacleExtractor(
                self.arm,
                intr,
                R_WC,
                p_WC,
                s.first_camera(),
                s.extractor,
                s.reaction.num_points,
                g.capsule_radii(),
                links,
                g.surface_distance if near else None,
                poll=poll,
                front_end=s.front_end,
                boxes=s.boxes,
                more_cameras=[(i, R, p, c) for _, i, R, p, c in more_cameras],
            ),
        )
        for k, (port, *_) in enumerate(more_cameras, start=1):
            b.Connect(port, self.extractor.GetInputPort(f"depth_image_{k}"))
        if poll > 0.0:
            b.Connect(capture_time, self.extractor.GetInputPort("capture_time"))
            capture_time = self.extractor.GetOutputPort("frame_time")
        b.Connect(depth_image, self.extractor.GetInputPort("depth_image"))
        b.Connect(self.state, self.extractor.GetInputPort("arm_state"))
        # What the method reads: the extractor's points, or the tracker's.
        self.obstacle_ports = {
            n: self.extractor.GetOutputPort(n) for n in ("obstacle_points", "obstacle_found")
        }
        if m.tracked:
            tracker = self.add(
                "obstacle_tracker",
                ObstacleTracker(s.front_end, s.reaction.num_points, s.first_camera().period, poll),
            )
            for name in ("obstacle_points", "obstacle_found"):
                b.Connect(self.extractor.GetOutputPort(name), tracker.GetInputPort(name))
            b.Connect(capture_time, tracker.GetInputPort("capture_time"))
            self.obstacle_ports = {
                "obstacle_points": tracker.GetOutputPort("points"),
                "obstacle_found": tracker.GetOutputPort("used"),
                "obstacle_remembered": tracker.GetOutputPort("remembered"),
                "obstacle_velocity": tracker.GetOutputPort("velocity"),
            }

    def add_method_system(self):
        """The method's reaction system (assembly.methods), wired: its pose target into
        the command stream, or, for a joint command, driving the controller; without
        one the stream follows the task. Then stop-only's speed scale."""
        m, b = self.method_spec, self.builder
        if m.reaction is not None:
            self.reaction = m.reaction(self)
        if m.joint_command:
            self.drive(self.reaction)
            self.use_joint_command(self.reaction)
        else:
            target = (
                self.reaction.GetOutputPort("pose_target")
                if m.reacts
                else self.task.get_output_port()
            )
            b.Connect(target, self.stream.GetInputPort("pose_target"))
        if m.speed_scale:
            self.add_speed_scale()

    def add_reaction(self):
        """The method's reaction system alone, inputs wired (the real arm's perception
        process sends its outputs over LCM)."""
        self.reaction = self.method_spec.reaction(self)
        return self.reaction

    def use_joint_command(self, source, pose_command: str = "pose_command"):
        """The pose command and desired acceleration come from source (a system that
        commands the joints itself, or what relays its command), not a command stream."""
        self.command = source.GetOutputPort(pose_command)
        self.desired_acceleration = source.GetOutputPort("desired_acceleration")

    def connect_obstacle(self, system):
        """The method's obstacle inputs from what perception offers it (obstacle_ports)."""
        for name, port in self.obstacle_ports.items():
            if system.HasInputPort(name):
                self.builder.Connect(port, system.GetInputPort(name))

    def drive(self, source):
        """The controller follows source's desired_state and desired_acceleration and
        drives the plant."""
        b = self.builder
        for name in ("desired_state", "desired_acceleration"):
            b.Connect(source.GetOutputPort(name), self.controller.GetInputPort(name))
        b.Connect(self.state, self.controller.GetInputPort("estimated_state"))
        b.Connect(
            self.controller.GetOutputPort("actuation"),
            self.plant.get_actuation_input_port(self.instance),
        )

    def add_speed_scale(self):
        """stop-only: ProximitySpeedScale between the IK's speed scale and the vOTG's."""
        b = self.builder
        scale = self.add(
            "proximity_speed_scale",
            ProximitySpeedScale(self.s.stop_only, self.s.reaction.num_points),
        )
        b.Connect(self.stream.GetOutputPort("speed_scale"), scale.GetInputPort("speed_scale_in"))
        for name in ("obstacle_distance", "obstacle_found"):
            b.Connect(self.extractor.GetOutputPort(name), scale.GetInputPort(name))
        b.Connect(scale.GetOutputPort("speed_scale"), self.stream.GetInputPort("speed_scale"))
        self.log("speed_scale", scale.GetOutputPort("speed_scale"))

    def add_loggers(self):
        self.log("arm_state", self.state)
        self.log("pose_command", self.command)
        self.log("desired_acceleration", self.desired_acceleration)
        if "command_stream" in self.systems:
            self.log("ik_status", self.stream.GetOutputPort("ik_status"))
        if "qp_velocity_damper" in self.systems:
            self.log("qp_status", self.systems["qp_velocity_damper"].GetOutputPort("status"))
        if "path_barrier" in self.systems:
            self.log("barrier_status", self.systems["path_barrier"].GetOutputPort("status"))
        self.log("obstacle_center", self.obstacle.GetOutputPort("p_WO"))
        self.log("task_pose", self.task.get_output_port())
        # Sampled every 10 ms: the exact clearance at every plant step is computed from the
        # state log afterwards (plant.arm_geometry); these are for plots and cross-checks.
        self.log("clearance", self.monitor.GetOutputPort("clearance"), 0.01)
        self.log("saturation", self.controller.GetOutputPort("saturation"), 0.01)
        rvg = self.systems.get("reaction_vector_generator")
        if rvg is not None:
            for name, port in (("pose_target", "pose_target"), ("rvg_status", "status")):
                self.log(name, rvg.GetOutputPort(port))
            self.log("reaction", rvg.GetOutputPort("reaction"))
        if "obstacle_extractor" in self.systems:
            for name in ("obstacle_points", "obstacle_found"):
                self.log(name, self.extractor.GetOutputPort(name))
            self.log("camera_status", self.systems["depth_sensor"].GetOutputPort("status"))

    def build(self) -> BuiltDiagram:
        diagram = self.builder.Build()
        m = self.method
        diagram.set_name("srs_drake" if m == "rvg" else "srs_drake_" + re.sub(r"\W", "_", m))
        return BuiltDiagram(
            diagram,
            self.s,
            m,
            self.arm,
            self.plant,
            self.instance,
            self.scene_graph,
            self.systems,
            self.loggers,
            self.visualizer,
            self.geometry,
            self.model,
            self.guards,
            self.method_spec,
        )
