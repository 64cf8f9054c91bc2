"""build_diagram(scenario): the whole RVG pipeline around the arm plant.

ScriptedObstacle -> SceneGraph -> RgbdSensor (depth) -> DepthSensor (30 Hz) ->
ObstacleExtractor (30 Hz) -> ReactionVectorGenerator (120 ms) -> CommandStream (the vOTG
and the analytic IK in one 1 ms system, the IK's speed scale fed back to the vOTG inside)
-> ImpedanceController -> MultibodyPlant (1 ms), with ClearanceMonitor on SceneGraph, and
loggers for every signal a metric or a plot needs. TaskPoseSource gives the task pose (constant, or
moving along the scenario's task waypoints) to the RVG's attraction.

The method (METHODS) is the one switch, and it selects what reacts: "rvg" and "rvg-event"
(the event-triggered RVG) and "tip-only" (Gamma = {tip}) as above; "stop-only" keeps the
camera and extractor but no RVG: the vOTG follows the task and ProximitySpeedScale slows
it near the perceived obstacle (between CommandStream's speed-scale output and its
input); "qp" and "qp-vel" replace the RVG, the vOTG and the IK by QpVelocityDamper;
"none" (the baseline) leaves perception and reaction out: the arm follows the task while
the same obstacles move, and its clearance is measured the same way. The scenario's
parameter classes are handed to the systems as they are.
"""

import dataclasses as dc
import re
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, LogVectorOutput

from srs_drake.assembly.scenario import METHODS, Scenario, ScenarioError
from srs_drake.core.kinematics import SrsArm
from srs_drake.core.reaction import RvgParams, RvgPlusParams
from srs_drake.plant.arm_description import ModelError
from srs_drake.plant.arm_geometry import ArmGeometry
from srs_drake.plant.arm_plant import add_arm_plant, make_controller_plant
from srs_drake.plant.arm_preparation import prepare_arm
from srs_drake.plant.arm_reader import read_srs_arm, warn_srs_offset
from srs_drake.plant.scene import add_depth_camera
from srs_drake.systems.clearance_monitor import ClearanceMonitor
from srs_drake.systems.command_stream import CommandStream
from srs_drake.systems.depth_sensor import DepthSensor
from srs_drake.systems.impedance_controller import ImpedanceController
from srs_drake.systems.obstacle_extractor import ObstacleExtractor
from srs_drake.systems.obstacle_tracker import ObstacleTracker
from srs_drake.systems.proximity_speed_scale import ProximitySpeedScale
from srs_drake.systems.qp_controller import QpVelocityDamper
from srs_drake.systems.reaction_vector_generator import ReactionVectorGenerator
from srs_drake.systems.scripted_obstacle import ScriptedObstacle
from srs_drake.systems.task_pose_source import TaskPoseSource


@dataclass(frozen=True)
class MethodPlan:
    """What a method puts in the diagram."""

    perceives: bool  # camera, depth sensor and extractor
    reacts: bool  # the RVG sets the vOTG's target (else the task does)
    scales_speed: bool  # ProximitySpeedScale between the IK's governor and the vOTG
    qp: bool = False  # QpVelocityDamper commands the controller (no vOTG, IK or RVG)
    obstacle_velocity: bool = False  # the QP's dampers use the obstacle's velocity
    # The shared perception front end (front_end: the near self-filter, and with
    # `tracked` the ObstacleTracker's memory and velocities); the paper's front end else.
    shared_front_end: bool = False
    tracked: bool = False


PLANS = {
    "rvg": MethodPlan(True, True, False),
    "rvg-event": MethodPlan(True, True, False),
    "tip-only": MethodPlan(True, True, False),
    # stop-only: the near filter; no memory (its speed scale needs measured distances).
    "stop-only": MethodPlan(True, False, True, shared_front_end=True),
    "none": MethodPlan(False, False, False),
    "qp": MethodPlan(True, False, False, qp=True, shared_front_end=True, tracked=True),
    "qp-vel": MethodPlan(
        True, False, False, qp=True, obstacle_velocity=True, shared_front_end=True, tracked=True
    ),
    "rvg-plus": MethodPlan(True, True, False, shared_front_end=True, tracked=True),
    "rvg-plus-event": MethodPlan(True, True, False, shared_front_end=True, tracked=True),
    "rvg+memory": MethodPlan(True, True, False),
    "rvg+never-freeze": MethodPlan(True, True, False),
    "rvg+early": MethodPlan(True, True, False),
    "rvg+near-filter": MethodPlan(True, True, False),
}
assert tuple(PLANS) == METHODS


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

    @property
    def avoidance(self) -> bool:
        """Whether anything reacts to the obstacle (method != "none")."""
        return self.method != "none"


def rvg_params(s: Scenario, method: str = "rvg") -> RvgParams:
    """The scenario's RVG parameters as the method runs them: "rvg-event" and
    "rvg-plus-event" set the event trigger, "tip-only" Gamma = {tip}."""
    if method in ("rvg-event", "rvg-plus-event"):
        return dc.replace(s.reaction, trigger="event")
    if method == "tip-only":
        return dc.replace(s.reaction, modes=["tip"])
    return s.reaction


def plus_params(s: Scenario, method: str) -> RvgPlusParams | None:
    """The fixes a method runs: all of the scenario's rvg_plus for "rvg-plus" and
    "rvg-plus-event", one alone for "rvg+<fix>", None (the paper's RVG) otherwise."""
    if method in ("rvg-plus", "rvg-plus-event"):
        return s.rvg_plus
    if method.startswith("rvg+"):
        return s.rvg_plus.only(method[4:].replace("-", "_"))
    return None


def check_arm(scenario: Scenario) -> None:
    """Reads the scenario's arm as build_diagram would (description, S-R-S structure,
    q_task within the limits) so that a run can refuse a bad model before it writes
    anything; ScenarioError naming the scenario, the key and the file."""
    try:
        DiagramAssembly(scenario, "none", 1e-3).add_plant()
    except ModelError as e:
        where = f"{scenario.source}: scenario '{scenario.name}'"
        raise ScenarioError(f"{where}: {e}") from None


def build_diagram(
    scenario: Scenario,
    meshcat=None,
    log_period: float = 1e-3,
    method: str | None = None,
) -> BuiltDiagram:
    """The diagram of one scenario. method: one of METHODS (default: the scenario's).
    meshcat: a pydrake Meshcat to visualise in (or None)."""
    method = method or scenario.method
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    plan = PLANS[method]
    a = DiagramAssembly(scenario, method, log_period)
    a.add_plant()
    a.add_obstacles()
    a.add_joint_control(plan.qp, plan.scales_speed)
    if plan.perceives:
        a.add_perception()
    if plan.qp:
        a.add_qp(plan.obstacle_velocity)
    elif plan.reacts:
        a.add_reaction()
    else:
        a.builder.Connect(a.task.get_output_port(), a.stream.GetInputPort("pose_target"))
    if plan.scales_speed:
        a.add_speed_scale()
    a.add_loggers()
    if meshcat is not None:
        a.add_meshcat(meshcat)
    return a.build()


class DiagramAssembly:
    """The builder of one diagram, step by step (the steps of build_diagram)."""

    def __init__(self, s: Scenario, method: str, log_period: float):
        self.s, self.method, self.log_period = s, method, log_period
        self.q_task = np.asarray(s.arm.q_task, float)
        self.builder = DiagramBuilder()
        self.systems, self.loggers = {}, {}
        self.guards = {}  # LCM message guards by subscriber name (real-arm processes)
        self.visualizer = None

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
        s = self.s
        self.model = prepare_arm(s.arm)
        self.plant, self.scene_graph, self.instance = add_arm_plant(
            builder or self.builder,
            time_step=s.arm.time_step,
            model=self.model,
            q0=None,
            floor=True,
        )
        self.plant.set_name("plant")
        self.scene_graph.set_name("scene_graph")
        tip = self.plant.GetFrameByName(self.model.tip_frame_name, self.instance)
        try:
            self.arm = read_srs_arm(self.plant, self.instance, tip, self.model.srs_tolerance)
        except ValueError as e:
            raise ModelError("arm.model", f"{self.model.source}: {e}") from None
        warn_srs_offset(self.arm, self.plant, self.instance, tip, self.model.source)
        if not self.arm.within_limits(self.q_task):
            limits = ", ".join(
                f"{a:.3g}..{b:.3g}" for a, b in zip(self.arm.q_lower, self.arm.q_upper)
            )
            raise ModelError(
                "arm.q_task",
                f"{self.model.source}: {list(self.q_task)} is outside the joint limits [{limits}]",
            )
        self.plant.SetDefaultPositions(self.instance, self.q_task)
        self.state = self.plant.get_state_output_port(self.instance) if builder is None else None
        self.geometry = ArmGeometry(self.plant, self.scene_graph, self.instance, self.arm, tip)

    def add_obstacles(self, clock=None):
        """The scripted obstacles, on the simulator's time or on a clock port."""
        specs = self.s.obstacles or [self.s.obstacle]
        self.obstacle = self.add(
            "scripted_obstacle",
            ScriptedObstacle(self.scene_graph, specs, clock_input=clock is not None),
        )
        if clock is not None:
            self.builder.Connect(clock, self.obstacle.GetInputPort("clock"))
        self.builder.Connect(
            self.obstacle.GetOutputPort("geometry_pose"),
            self.scene_graph.get_source_pose_port(self.obstacle.source_id),
        )

    def add_joint_control(self, qp: bool = False, scales_speed: bool = False):
        """The controller and, unless the QP commands it, the CommandStream driving it."""
        s = self.s
        self.controller_plant = make_controller_plant(self.model)
        self.controller = self.add(
            "impedance_controller",
            ImpedanceController(
                self.controller_plant,
                s.arm.stiffness,
                s.arm.damping_ratio,
                plant_time_step=s.arm.time_step,
                # Both command sources emit backward differences: the QP's integrator
                # every plant step, the IK every vOTG period.
                reference_period=s.arm.time_step if qp else s.votg.period,
            ),
        )
        self.monitor = self.add(
            "clearance_monitor",
            ClearanceMonitor(self.scene_graph, self.plant, self.instance, self.obstacle),
        )
        self.builder.Connect(
            self.scene_graph.get_query_output_port(), self.monitor.GetInputPort("geometry_query")
        )
        self.add_task()
        if not qp:
            self.add_stream(scales_speed)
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
        plus = plus_params(self.s, self.method)
        if plus is not None and plus.never_freeze:
            # The path the feasibility step checks is the straight one: the groups must
            # arrive together to take it.
            votg = dc.replace(votg, synchronized=True)
        self.stream = self.add(
            "command_stream",
            CommandStream(self.arm, self.q_task, votg, speed_scale_input=scales_speed),
        )
        self.command = self.stream.GetOutputPort("pose_command")
        self.desired_acceleration = self.stream.GetOutputPort("desired_acceleration")

    def add_perception(self):
        """The rendered camera, DepthSensor and the front end."""
        s, b = self.s, self.builder
        camera, intr, R_WC, p_WC = add_depth_camera(
            b, self.scene_graph, s.camera, name="rgbd_sensor"
        )
        self.systems["rgbd_sensor"] = camera
        sensor = self.add("depth_sensor", DepthSensor(s.camera))
        b.Connect(camera.depth_image_32F_output_port(), sensor.GetInputPort("depth_image_in"))
        self.add_front_end(
            sensor.GetOutputPort("depth_image"),
            sensor.GetOutputPort("capture_time"),
            intr,
            R_WC,
            p_WC,
        )

    def add_front_end(self, depth_image, capture_time, intr, R_WC, p_WC, poll: float = 0.0):
        """The extractor (and the tracker, if the method's plan says so) on a depth image
        port and its capture time; obstacle_ports are what the method reads. poll > 0:
        frames arrive when they arrive (over LCM); extractor and tracker check every poll
        seconds for a new one."""
        s, b = self.s, self.builder
        g = self.geometry
        # A mesh arm: a capsule per link; primitives: one per part (base, upper arm,
        # forearm, hand) of the largest primitive radius. The near filter of rvg-plus:
        # per-link capsules on every arm, and obstacle points near the arm kept.
        plan, plus = PLANS[self.method], plus_params(s, self.method)
        near = plan.shared_front_end or (plus is not None and plus.near_filter)
        links = g.link_capsules() if g.has_hulls or near else None
        self.extractor = self.add(
            "obstacle_extractor",
            ObstacleExtractor(
                self.arm,
                intr,
                R_WC,
                p_WC,
                s.camera,
                s.extractor,
                s.reaction.num_points,
                g.capsule_radii(),
                links,
                g.surface_distance if near else None,
                poll=poll,
                front_end=s.front_end,
            ),
        )
        if poll > 0.0:
            b.Connect(capture_time, self.extractor.GetInputPort("capture_time"))
            capture_time = self.extractor.GetOutputPort("frame_time")
        b.Connect(depth_image, self.extractor.GetInputPort("depth_image"))
        b.Connect(self.state, self.extractor.GetInputPort("arm_state"))
        # What the method reads: the extractor's points, or the tracker's.
        self.obstacle_ports = {
            n: self.extractor.GetOutputPort(n) for n in ("obstacle_points", "obstacle_found")
        }
        if plan.tracked:
            tracker = self.add(
                "obstacle_tracker",
                ObstacleTracker(s.front_end, s.reaction.num_points, s.camera.period, poll),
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

    def add_reaction(self):
        b = self.builder
        params = rvg_params(self.s, self.method)
        rvg = self.add(
            "reaction_vector_generator",
            ReactionVectorGenerator(
                self.arm,
                self.q_task,
                params,
                self.s.camera.period,
                plus_params(self.s, self.method),
                self.geometry.capsule_radii(),
                front_end=self.s.front_end,
                tracked=PLANS[self.method].tracked,
            ),
        )
        self.connect_obstacle(rvg)
        b.Connect(self.state, rvg.GetInputPort("arm_state"))
        b.Connect(self.task.get_output_port(), rvg.GetInputPort("task_pose"))
        b.Connect(self.command, rvg.GetInputPort("pose_command"))
        if getattr(self, "stream", None) is not None:
            b.Connect(rvg.GetOutputPort("pose_target"), self.stream.GetInputPort("pose_target"))
        return rvg

    def add_qp(self, obstacle_velocity: bool, drive: bool = True):
        """The QP peer between the perception and the controller (drive=False: its
        desired state goes elsewhere, e.g. to a robot)."""
        s, b = self.s, self.builder
        plant = self.controller_plant
        tip = plant.GetFrameByName(self.model.tip_frame_name)
        qp = self.add(
            "qp_velocity_damper",
            QpVelocityDamper(
                plant,
                self.arm,
                tip,
                self.q_task,
                s.qp,
                radii=self.geometry.capsule_radii(),
                num_points=s.reaction.num_points,
                votg=s.votg,
                time_step=s.arm.time_step,
                frame_period=s.camera.period,
                obstacle_velocity=obstacle_velocity,
                front_end=s.front_end,
                tracked=PLANS[self.method].tracked,
            ),
        )
        b.Connect(self.state, qp.GetInputPort("arm_state"))
        b.Connect(self.task.get_output_port(), qp.GetInputPort("task_pose"))
        self.connect_obstacle(qp)
        if drive:
            self.drive(qp)
        self.qp = qp
        self.command = qp.GetOutputPort("pose_command")
        self.desired_acceleration = qp.GetOutputPort("desired_acceleration")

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

    def add_meshcat(self, meshcat):
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

        from srs_drake.systems.replay_markers import ReplayMarkers

        b = self.builder
        perceives = "obstacle_extractor" in self.systems
        num_points = self.s.reaction.num_points if perceives else 1
        markers = self.add("replay_markers", ReplayMarkers(self.scene_graph, num_points))
        b.Connect(
            markers.GetOutputPort("geometry_pose"),
            self.scene_graph.get_source_pose_port(markers.source_id),
        )
        b.Connect(self.command, markers.GetInputPort("pose_command"))
        if perceives:
            points = self.extractor.GetOutputPort("obstacle_points")
            found = self.extractor.GetOutputPort("obstacle_found")
        else:
            none = self.add("no_obstacle_point", ConstantVectorSource(np.zeros(4)))
            split = self.add("no_obstacle_split", Demultiplexer([3, 1]))
            b.Connect(none.get_output_port(), split.get_input_port())
            points, found = split.get_output_port(0), split.get_output_port(1)
        b.Connect(points, markers.GetInputPort("obstacle_points"))
        b.Connect(found, markers.GetInputPort("obstacle_found"))
        self.visualizer = MeshcatVisualizer.AddToBuilder(
            b,
            self.scene_graph,
            meshcat,
            MeshcatVisualizerParams(role=Role.kIllustration, publish_period=1 / 32),
        )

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
        )
