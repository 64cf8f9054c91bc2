"""The diagrams of a real arm, split as the robot and its controller are: processes that
talk over LCM with Drake's own messages (plant.lcm_messages).

Robot side (`srs-drake robot-sim`; on hardware, Drake's iiwa driver and the camera's):
  robot   the arm's plant, Drake's SimIiwaDriver (position, or position + torque) fed by
          IIWA_COMMAND through IiwaCommandReceiver, IIWA_STATUS every status period
          through IiwaStatusSender, the scripted obstacle on the ExperimentClock (held
          until the first command), the ground-truth clearance and the logs.
  camera  the same arm posed from IIWA_STATUS (MultibodyPositionToGeometryPose), the
          obstacle on its own ExperimentClock, the rendered depth image through
          DepthSensor (the Kinect model) and DepthImagePublisher. A process of its own,
          as a camera is a device of its own: rendering and compressing a frame takes
          10-25 ms, which in the robot's process would delay its status by more than the
          controller's status watchdog allows.
Controller side (`srs-drake control`; the same code on a simulated and a real robot):
  command     CommandSafety (IIWA_STATUS in, the limited IIWA_COMMAND out, the status
              watchdog), the task, and the method's 1 kHz part: the CommandStream (vOTG +
              IK) following ReactionGate's pose target, or the QP peer's joint command
              (solved in the perception process: a solve takes 1-50 ms); optionally the
              impedance law's torque (less gravity, which the driver compensates) as the
              feed-forward. It publishes its pose command.
  perception  DepthImageReceiver (the camera watchdog), the front end (extractor, and
              the tracker where the method uses it) and the RVG (or the QP peer), on the
              status' arm state and the command process's pose command; it publishes
              the reaction (pose target, obstacle points, the QP's joint command) for
              ReactionGate. A process of its own so that the command loop never waits
              for an image (the paper's split).
Every process runs in real time (Simulator target rate 1) and with periodic events, so
the diagram never skips ahead. The perception process's extractor and tracker look for a
new frame every FRAME_POLL and process each once, as it arrives. The 1 kHz loops run in
the SCHED_FIFO class where the system permits (realtime_priority); the camera and
perception in the normal class.
"""

from __future__ import annotations

import dataclasses as dc
import gc
import logging
import math
import time

import numpy as np
from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image_array, lcmt_scope
from pydrake.geometry import SceneGraph
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import (
    IiwaCommandReceiver,
    IiwaControlMode,
    IiwaDriver,
    IiwaStatusReceiver,
    IiwaStatusSender,
    SimIiwaDriver,
)
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Gain,
    MatrixGain,
    Multiplexer,
)
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from srs_drake.assembly.diagram import PLANS, BuiltDiagram, DiagramAssembly
from srs_drake.assembly.scenario import Scenario, ScenarioError
from srs_drake.core.perception import CameraIntrinsics, look_at
from srs_drake.core.pose import POSE_SIZE, pack_pose
from srs_drake.plant.arm_plant import make_controller_plant
from srs_drake.plant.lcm_guard import MessageGuard, guarded_subscriber
from srs_drake.plant.lcm_messages import POSE_COMMAND_CHANNEL, REACTION_CHANNEL, encode_depth
from srs_drake.systems.clearance_monitor import ClearanceMonitor
from srs_drake.systems.command_safety import (
    STAGES,
    STATUS_TIMEOUT_PERIODS,
    STOPPED,
    CommandSafety,
    SafetyStatus,
)
from srs_drake.systems.depth_image_publisher import DepthImagePublisher
from srs_drake.systems.depth_image_receiver import DepthImageReceiver, ReceiverStatus
from srs_drake.systems.depth_sensor import DepthSensor
from srs_drake.systems.experiment_clock import ExperimentClock
from srs_drake.systems.impedance_controller import ImpedanceController
from srs_drake.systems.reaction_gate import ReactionGate
from srs_drake.systems.scripted_obstacle import ScriptedObstacle
from srs_drake.systems.vector_message_receiver import VectorMessageReceiver
from srs_drake.systems.vector_message_sender import VectorMessageSender

_log = logging.getLogger("srs_drake")

# The methods `control` runs: what the 1 kHz loop and the perception process need.
CONTROL_METHODS = (
    "rvg",
    "rvg-event",
    "tip-only",
    "rvg-plus",
    "rvg-plus-event",
    "qp",
    "qp-vel",
    "none",
)
# How often the perception process looks for a new frame (s).
FRAME_POLL = 2e-3
# ReactionGate: no reaction message for this many camera periods is a dead link.
LINK_TIMEOUT_PERIODS = 3
# How often the perception process sends its reaction (s).
REACTION_PERIOD = 0.005


class RealArmError(RuntimeError):
    """A safety stop of the controller or the robot; the message is one line and
    exit_code says which (2: refused to start, 3: a watchdog or a timeout)."""

    def __init__(self, message: str, exit_code: int = 3):
        super().__init__(message)
        self.exit_code = exit_code


def reaction_fields(k: int, qp: bool = False) -> dict[str, int]:
    """The vector the perception process sends (k obstacle points; the QP peer's joint
    command too)."""
    fields = {
        "pose_target": POSE_SIZE,
        "camera_stale": 1,
        "obstacle_points": 3 * k,
        "obstacle_found": k,
        "obstacle_remembered": k,
        "obstacle_velocity": 3 * k,
    }
    if qp:
        fields.update(desired_state=14, desired_acceleration=7)
    return fields


def check_control_method(method: str) -> None:
    if method not in CONTROL_METHODS:
        raise ScenarioError(
            f"control runs the methods {', '.join(CONTROL_METHODS)}; got {method!r}"
        )


def make_lcm(url: str) -> DrakeLcm:
    if not url or "://" not in url:
        raise ScenarioError(
            f"lcm_url: {url!r} is not an LCM URL (e.g. udpm://239.241.129.92:20185?ttl=0)"
        )
    return DrakeLcm(url)


def _mode(s: Scenario) -> IiwaControlMode:
    if s.driver.control_mode == "position_and_torque":
        return IiwaControlMode.kPositionAndTorque
    return IiwaControlMode.kPositionOnly


def _lcm_system(a: DiagramAssembly, lcm) -> None:
    a.add("lcm", LcmInterfaceSystem(lcm))


def _subscribe(a: DiagramAssembly, name, channel, lcm_type, lcm, cpp=False, size=None):
    """A subscriber whose messages pass a MessageGuard (a.guards[name]): a message that
    does not decode, or holds the wrong sizes or a non-finite number, is dropped and
    counted, and never raises."""
    system, a.guards[name] = guarded_subscriber(channel, lcm_type, lcm, cpp, size)
    return a.add(name, system)


def dropped_messages(built: BuiltDiagram) -> dict[str, int]:
    """Per channel, how many messages its guards dropped (the largest count where two
    subscribers read one channel: each sees every message)."""
    out: dict[str, int] = {}
    for guard in built.guards.values():
        out[guard.channel] = max(out.get(guard.channel, 0), guard.dropped)
    return out


def _model_only(a: DiagramAssembly) -> None:
    """The arm's plant for its kinematics and geometry, outside the simulated diagram."""
    builder = DiagramBuilder()
    a.add_plant(builder)
    a.model_diagram = builder.Build()  # keeps the plant alive


# ----------------------------------------------------------------------- robot side
def build_robot(s: Scenario, lcm, q_start=None, log_period: float = 1e-3) -> BuiltDiagram:
    """The robot process's diagram (see the module docstring)."""
    a = DiagramAssembly(s, "none", log_period)
    b = a.builder
    a.add_plant()
    q0 = a.q_task if q_start is None else np.asarray(q_start, float)
    a.plant.SetDefaultPositions(a.instance, q0)
    _lcm_system(a, lcm)
    d = s.driver
    command_raw = _subscribe(a, "command_subscriber", d.command_channel, lcmt_iiwa_command, lcm)
    command = _subscribe(
        a, "command_subscriber_cpp", d.command_channel, lcmt_iiwa_command, lcm, cpp=True
    )
    clock = a.add("experiment_clock", ExperimentClock(d.status_period))
    b.Connect(command_raw.get_output_port(), clock.GetInputPort("lcmt_iiwa_command"))
    experiment_time = clock.GetOutputPort("experiment_time")
    spheres = all(o.shape == "sphere" for o in (s.obstacles or [s.obstacle]))
    if spheres:
        # The clearance to spheres is exact from the logs (metrics.true_clearance): the
        # obstacle stays out of the plant's SceneGraph, whose every contact query would
        # otherwise evaluate its pose (a Python call per plant step).
        a.obstacle = a.add(
            "scripted_obstacle",
            ScriptedObstacle(SceneGraph(), s.obstacles or [s.obstacle], clock_input=True),
        )
        b.Connect(experiment_time, a.obstacle.GetInputPort("clock"))
    else:
        a.add_obstacles(clock=experiment_time)
    a.add_task(clock=experiment_time)
    mode = _mode(s)
    config = IiwaDriver(
        control_mode="position_only"
        if mode == IiwaControlMode.kPositionOnly
        else "position_and_torque",
        lcm_status_period=d.status_period,
    )
    a.controller_plant = make_controller_plant(a.model)
    driver = SimIiwaDriver.AddToBuilder(b, a.plant, a.instance, config, a.controller_plant)
    a.systems["sim_iiwa_driver"] = driver
    receiver = a.add("iiwa_command_receiver", IiwaCommandReceiver(7, mode))
    b.Connect(command.get_output_port(), receiver.GetInputPort("lcmt_iiwa_command"))
    b.Connect(driver.GetOutputPort("position_measured"), receiver.GetInputPort("position_measured"))
    b.Connect(receiver.GetOutputPort("position"), driver.GetInputPort("position"))
    if mode == IiwaControlMode.kPositionAndTorque:
        b.Connect(receiver.GetOutputPort("torque"), driver.GetInputPort("torque"))
    sender = a.add("iiwa_status_sender", IiwaStatusSender(7))
    for name in (
        "position_commanded",
        "position_measured",
        "velocity_estimated",
        "torque_commanded",
        "torque_measured",
        "torque_external",
    ):
        b.Connect(driver.GetOutputPort(name), sender.GetInputPort(name))
    publisher = a.add(
        "status_publisher",
        LcmPublisherSystem.Make(
            d.status_channel, lcmt_iiwa_status, lcm, d.status_period, use_cpp_serializer=True
        ),
    )
    b.Connect(sender.get_output_port(), publisher.get_input_port())
    if not spheres:
        a.monitor = a.add(
            "clearance_monitor",
            ClearanceMonitor(a.scene_graph, a.plant, a.instance, a.obstacle),
        )
        b.Connect(a.scene_graph.get_query_output_port(), a.monitor.GetInputPort("geometry_query"))
        a.log("clearance", a.monitor.GetOutputPort("clearance"), 0.01)
    # Sampled at the status period: the obstacle and the task are Python systems, and a
    # 1 kHz log of them would cost the loop a fifth of its time.
    for name, port in (
        ("arm_state", a.state),
        ("obstacle_center", a.obstacle.GetOutputPort("p_WO")),
        ("task_pose", a.task.get_output_port()),
        ("position_commanded", driver.GetOutputPort("position_commanded")),
    ):
        a.log(name, port, d.status_period)
    a.log("clock_status", clock.GetOutputPort("status"))
    return a.build()


def build_camera(s: Scenario, lcm, outages=()) -> BuiltDiagram:
    """The camera process's diagram (see the module docstring)."""
    # The plant only carries the arm's geometry here: stepped at the frame rate.
    s = dc.replace(s, arm=dc.replace(s.arm, time_step=s.camera.period))
    a = DiagramAssembly(s, "none", 0.01)
    b = a.builder
    a.add_plant()
    # The arm is drawn where IIWA_STATUS says it is, not simulated.
    b.Disconnect(
        a.plant.get_geometry_pose_output_port(),
        a.scene_graph.get_source_pose_port(a.plant.get_source_id()),
    )
    _lcm_system(a, lcm)
    d = s.driver
    status = _subscribe(a, "status_subscriber", d.status_channel, lcmt_iiwa_status, lcm, cpp=True)
    receiver = a.add("iiwa_status_receiver", IiwaStatusReceiver(7))
    b.Connect(status.get_output_port(), receiver.GetInputPort("lcmt_iiwa_status"))
    to_pose = a.add("arm_pose", MultibodyPositionToGeometryPose(a.plant))
    b.Connect(receiver.GetOutputPort("position_measured"), to_pose.get_input_port())
    b.Connect(
        to_pose.get_output_port(), a.scene_graph.get_source_pose_port(a.plant.get_source_id())
    )
    command = _subscribe(a, "command_subscriber", d.command_channel, lcmt_iiwa_command, lcm)
    clock = a.add("experiment_clock", ExperimentClock(d.status_period, wall_clock=True))
    b.Connect(command.get_output_port(), clock.GetInputPort("lcmt_iiwa_command"))
    a.add_obstacles(clock=clock.GetOutputPort("experiment_time"))
    from srs_drake.plant.scene import add_depth_camera

    camera, _, _, _ = add_depth_camera(b, a.scene_graph, s.camera, name="rgbd_sensor")
    sensor = a.add("depth_sensor", DepthSensor(s.camera))
    b.Connect(camera.depth_image_32F_output_port(), sensor.GetInputPort("depth_image_in"))
    c = s.camera
    publisher = a.add(
        "depth_image_publisher",
        DepthImagePublisher(lcm, c.channel, c.width, c.height, c.period, outages, wall_stamps=True),
    )
    b.Connect(sensor.GetOutputPort("depth_image"), publisher.GetInputPort("depth_image"))
    b.Connect(sensor.GetOutputPort("capture_time"), publisher.GetInputPort("capture_time"))
    b.Connect(clock.GetOutputPort("experiment_time"), publisher.GetInputPort("clock"))
    a.log("camera_status", publisher.GetOutputPort("status"))
    return a.build()


# ------------------------------------------------------------------ controller side
def _status_state(a: DiagramAssembly, lcm) -> None:
    """a.state from IIWA_STATUS through Drake's IiwaStatusReceiver ([q, v])."""
    b = a.builder
    sub = _subscribe(
        a, "status_subscriber", a.s.driver.status_channel, lcmt_iiwa_status, lcm, cpp=True
    )
    receiver = a.add("iiwa_status_receiver", IiwaStatusReceiver(7))
    b.Connect(sub.get_output_port(), receiver.GetInputPort("lcmt_iiwa_status"))
    mux = a.add("arm_state", Multiplexer([7, 7]))
    b.Connect(receiver.GetOutputPort("position_measured"), mux.get_input_port(0))
    b.Connect(receiver.GetOutputPort("velocity_estimated"), mux.get_input_port(1))
    a.state = mux.get_output_port()


def build_perception(s: Scenario, method: str, lcm) -> BuiltDiagram:
    """The perception process's diagram (see the module docstring)."""
    a = DiagramAssembly(s, method, 0.01)
    b = a.builder
    _model_only(a)
    _lcm_system(a, lcm)
    _status_state(a, lcm)
    c = s.camera
    images = _subscribe(a, "image_subscriber", c.channel, lcmt_image_array, lcm)
    receiver = a.add(
        "depth_image_receiver", DepthImageReceiver(c, FRAME_POLL, c.channel, wall_clock=True)
    )
    b.Connect(images.get_output_port(), receiver.GetInputPort("lcmt_image_array"))
    intr = CameraIntrinsics.from_fov_y(c.width, c.height, c.fov_y)
    p_WC = np.asarray(c.position, float)
    a.add_front_end(
        receiver.GetOutputPort("depth_image"),
        receiver.GetOutputPort("capture_time"),
        intr,
        look_at(p_WC, c.target),
        p_WC,
        poll=FRAME_POLL,
    )
    a.add_task()
    task0 = pack_pose(*a.task.pose(0.0))
    pose_sub = _subscribe(
        a, "pose_command_subscriber", POSE_COMMAND_CHANNEL, lcmt_scope, lcm, size=POSE_SIZE
    )
    link = a.add(
        "pose_command_link",
        VectorMessageReceiver({"pose_command": POSE_SIZE}, task0, s.driver.status_period),
    )
    b.Connect(pose_sub.get_output_port(), link.GetInputPort("lcmt_scope"))
    a.command = link.GetOutputPort("pose_command")
    k = s.reaction.num_points
    plan = PLANS[method]
    fields = reaction_fields(k, plan.qp)
    sender = a.add("reaction_sender", VectorMessageSender(fields))
    ports = dict(a.obstacle_ports)
    if plan.qp:  # its solves take 1-50 ms: here, not in the 1 kHz loop
        a.controller_plant = make_controller_plant(a.model)
        a.add_qp(plan.obstacle_velocity, drive=False)
        for name in ("desired_state", "desired_acceleration"):
            ports[name] = a.qp.GetOutputPort(name)
        ports["pose_target"] = a.task.get_output_port()
    elif plan.reacts:
        rvg = a.add_reaction()
        ports["pose_target"] = rvg.GetOutputPort("pose_target")
        a.log("reaction", rvg.GetOutputPort("reaction"))
    else:
        ports["pose_target"] = a.task.get_output_port()
    pick = np.zeros((1, len(ReceiverStatus._fields)))
    pick[0, ReceiverStatus._fields.index("stale")] = 1.0
    stale = a.add("camera_stale", MatrixGain(pick))
    b.Connect(receiver.GetOutputPort("status"), stale.get_input_port())
    ports["camera_stale"] = stale.get_output_port()
    for name in fields:
        if name not in ports:  # the paper's front end: no memory, no velocity
            size = fields[name]
            source = a.add(f"no_{name}", ConstantVectorSource(np.zeros(size)))
            ports[name] = source.get_output_port()
        b.Connect(ports[name], sender.GetInputPort(name))
    publisher = a.add(
        "reaction_publisher",
        LcmPublisherSystem.Make(REACTION_CHANNEL, lcmt_scope, lcm, REACTION_PERIOD),
    )
    b.Connect(sender.get_output_port(), publisher.get_input_port())
    a.log("receiver_status", receiver.GetOutputPort("status"))
    a.log("obstacle_found", a.obstacle_ports["obstacle_found"])
    return a.build()


def build_command(
    s: Scenario, method: str, lcm, q_start, move_to_task: bool = False
) -> BuiltDiagram:
    """The command process's diagram (see the module docstring); q_start is the measured
    configuration at the start (the first command)."""
    a = DiagramAssembly(s, method, 1e-3)
    b = a.builder
    _model_only(a)
    _lcm_system(a, lcm)
    d = s.driver
    feedforward = d.control_mode == "position_and_torque"
    status = _subscribe(a, "status_subscriber", d.status_channel, lcmt_iiwa_status, lcm)
    safety = a.add(
        "command_safety",
        CommandSafety(
            a.arm,
            lcm,
            q_start,
            period=d.status_period,
            move_to_task=move_to_task,
            feedforward=feedforward,
            channel=d.command_channel,
            status_channel=d.status_channel,
            connect_timeout=d.connect_timeout,
        ),
    )
    b.Connect(status.get_output_port(), safety.GetInputPort("lcmt_iiwa_status"))
    a.state = safety.GetOutputPort("measured_state")
    a.add_task()
    plan = PLANS[method]
    a.controller_plant = make_controller_plant(a.model)
    if plan.perceives:
        k = s.reaction.num_points
        fields = reaction_fields(k, plan.qp)
        size = sum(fields.values())
        initial = np.zeros(size)
        initial[:POSE_SIZE] = pack_pose(*a.task.pose(0.0))
        sub = _subscribe(a, "reaction_subscriber", REACTION_CHANNEL, lcmt_scope, lcm, size=size)
        poll = min(REACTION_PERIOD, d.status_period)
        link = a.add("reaction_link", VectorMessageReceiver(fields, initial, poll))
        b.Connect(sub.get_output_port(), link.GetInputPort("lcmt_scope"))
        hold = np.concatenate([a.q_task, np.zeros(7)]) if plan.qp else None
        timeout = LINK_TIMEOUT_PERIODS * s.camera.period
        gate = a.add("reaction_gate", ReactionGate(k, timeout, poll, hold))
        b.Connect(a.task.get_output_port(), gate.GetInputPort("task_pose"))
        names = ["pose_target", "obstacle_found", "camera_stale", "age"]
        if plan.qp:
            names += ["desired_state", "desired_acceleration"]
        for name in names:
            b.Connect(link.GetOutputPort(name), gate.GetInputPort(name))
        a.obstacle_ports = {
            "obstacle_points": link.GetOutputPort("obstacle_points"),
            "obstacle_found": gate.GetOutputPort("obstacle_found"),
        }
        if plan.tracked:
            for name in ("obstacle_remembered", "obstacle_velocity"):
                a.obstacle_ports[name] = link.GetOutputPort(name)
        target = gate.GetOutputPort("pose_target")
        a.log("reacting", gate.GetOutputPort("reacting"))
        a.log("pose_target", target, d.status_period)
        a.log("obstacle_points", link.GetOutputPort("obstacle_points"), d.status_period)
        a.log("obstacle_found", gate.GetOutputPort("obstacle_found"), d.status_period)
    else:
        target = a.task.get_output_port()
    if plan.qp:  # the QP runs in the perception process; its joint command comes here
        source = gate
        a.command = gate.GetOutputPort("pose_target")
        a.desired_acceleration = gate.GetOutputPort("desired_acceleration")
    else:
        a.add_stream()
        b.Connect(target, a.stream.GetInputPort("pose_target"))
        source = a.stream
        a.log("ik_status", source.GetOutputPort("ik_status"))
    b.Connect(source.GetOutputPort("desired_state"), safety.GetInputPort("desired_state"))
    if feedforward:
        b.Connect(_feedforward(a, source), safety.GetInputPort("torque"))
    sender = a.add("pose_command_sender", VectorMessageSender({"pose_command": POSE_SIZE}))
    b.Connect(a.command, sender.GetInputPort("pose_command"))
    publisher = a.add(
        "pose_command_publisher",
        LcmPublisherSystem.Make(POSE_COMMAND_CHANNEL, lcmt_scope, lcm, d.status_period),
    )
    b.Connect(sender.get_output_port(), publisher.get_input_port())
    a.log("arm_state", a.state, d.status_period)
    a.log("pose_command", a.command, d.status_period)
    a.log("desired_acceleration", a.desired_acceleration, d.status_period)
    a.log("safety_status", safety.GetOutputPort("status"), d.status_period)
    return a.build()


def _feedforward(a: DiagramAssembly, source):
    """The impedance law's torque less gravity (the driver compensates gravity itself)."""
    b, s = a.builder, a.s
    controller = a.add(
        "impedance_controller",
        ImpedanceController(a.controller_plant, s.arm.stiffness, s.arm.damping_ratio),
    )
    for name in ("desired_state", "desired_acceleration"):
        b.Connect(source.GetOutputPort(name), controller.GetInputPort(name))
    b.Connect(a.state, controller.GetInputPort("estimated_state"))
    gravity = a.add(
        "gravity",
        InverseDynamics(
            a.controller_plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation
        ),
    )
    b.Connect(a.state, gravity.get_input_port_estimated_state())
    minus = a.add("minus_gravity", Gain(-1.0, 7))
    b.Connect(gravity.get_output_port_generalized_force(), minus.get_input_port())
    total = a.add("feedforward", Adder(2, 7))
    b.Connect(controller.GetOutputPort("actuation"), total.get_input_port(0))
    b.Connect(minus.get_output_port(), total.get_input_port(1))
    return total.get_output_port()


# ------------------------------------------------------------------------- running
def wait_for_message(url: str, channel: str, lcm_type, timeout: float):
    """The first good message on channel (decoded, through a MessageGuard: bad ones are
    dropped) and the monotonic time it arrived, or (None, None) after timeout seconds.
    Uses an LCM of its own, dropped afterwards."""
    lcm = DrakeLcm(url)
    guard = MessageGuard(channel, lcm_type)
    got = []

    def take(data):
        msg = guard.decode(data)
        if msg is not None and not got:
            got.append((msg, time.monotonic()))

    lcm.Subscribe(channel, take)
    end = time.monotonic() + timeout
    while not got and time.monotonic() < end:
        lcm.HandleSubscriptions(20)
    return got[0] if got else (None, None)


def warm_up(build, seconds: float = 0.3, feed=None) -> None:
    """Builds a throwaway copy of a diagram on an in-process LCM and simulates it as fast
    as it can, so that one-time costs (compiling the numerical kernels, the renderer's
    first frame) are paid before the real-time run and not by its first ticks."""
    lcm = DrakeLcm("memq://warm-up")
    built = build(lcm)
    if feed is not None:
        feed(lcm)
    sim = Simulator(built.diagram)
    log = logging.getLogger("srs_drake")
    level = log.level
    log.setLevel(logging.ERROR)  # its warnings (no frames, a blank one) are not the run's
    try:
        sim.Initialize()
        sim.AdvanceTo(seconds)
    finally:
        log.setLevel(level)


# The real-time priority of the 1 kHz loops (robot-sim's and control's), when permitted.
FIFO_PRIORITY = 10


def realtime_priority(priority: int = FIFO_PRIORITY) -> str:
    """Puts this process in the SCHED_FIFO class (priority FIFO_PRIORITY, not inherited by
    children) where the system permits it, as a robot's control loop runs: a frame being
    rendered or processed in another process then cannot delay a tick. Returns "fifo", or
    "normal" with the reason it stayed in the normal class."""
    import os

    try:
        policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except (AttributeError, OSError) as e:
        return f"normal ({getattr(e, 'strerror', None) or e})"
    return "fifo"


def realtime_simulator(built: BuiltDiagram, stop) -> Simulator:
    """A Simulator paced at real time whose monitor ends the run when stop(context)
    returns a reason (a string)."""
    sim = Simulator(built.diagram)
    # A fixed 1 ms step: SimIiwaDriver's filters are continuous states, and the default
    # error-controlled integrator now and then takes 15-20 ms of wall time for one 1 ms
    # step (every 0.7 s here), longer than the status watchdog allows the robot to fall
    # silent. (Its filters' time constant is 10 ms: explicit RK2 at 1 ms is accurate.)
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme="runge_kutta2",
            max_step_size=1e-3,
            use_error_control=False,
            target_realtime_rate=1.0,
        ),
        sim,
    )

    def monitor(root):
        reason = stop(root)
        if reason:
            return EventStatus.ReachedTermination(built.diagram, reason)
        return EventStatus.DidNothing()

    sim.set_monitor(monitor)
    sim.Initialize()
    # What exists now lives for the whole run: kept out of the garbage collector's scans,
    # whose full collections would otherwise pause a 1 kHz loop for tens of milliseconds.
    gc.collect()
    gc.freeze()
    return sim


def logs_of(built: BuiltDiagram, context, start: float = 0.0, end: float = math.inf) -> dict:
    """Every logger's samples in [start, end], with times from start."""
    logs = {}
    for name, logger in built.loggers.items():
        log = logger.FindLog(context)
        t, x = log.sample_times(), log.data()
        keep = (t >= start - 1e-9) & (t <= end + 1e-9)
        logs[name] = (t[keep] - start, x[:, keep].copy())
    return logs


def check_start(s: Scenario, arm, q, move_to_task: bool) -> None:
    """RealArmError (exit 2) if the measured q is outside the joint limits, or farther
    than driver.start_tolerance from arm.q_task without move_to_task."""
    q = np.asarray(q, float)
    if q.shape != (7,) or not np.all(np.isfinite(q)):
        raise RealArmError(
            f"control: the measured configuration {list(q)} is not 7 finite angles", 2
        )
    if not arm.within_limits(q):
        raise RealArmError(
            f"control: the measured configuration {np.round(q, 3).tolist()} is outside the "
            "joint limits; move the arm inside them first",
            2,
        )
    err = np.abs(q - np.asarray(s.arm.q_task, float))
    j = int(np.argmax(err))
    if err[j] > s.driver.start_tolerance and not move_to_task:
        raise RealArmError(
            f"control: the arm is {err[j]:.3f} rad from arm.q_task at joint {j + 1} "
            f"(measured {q[j]:.3f}, task {s.arm.q_task[j]:.3f}; driver.start_tolerance "
            f"{s.driver.start_tolerance:g}); move it there first, or pass --move-to-task to "
            "go there at a quarter of the budget",
            2,
        )


def timing_report(ticks, status: SafetyStatus, period: float, tick: float = 1e-3) -> dict:
    """The command loop's wall-clock timing from (sim time, wall time) pairs of its ticks:
    lateness (how long after its due time a tick ran, against the earliest tick) median,
    p99 and max (ms), the real-time rate, and the status and command rates."""
    if len(ticks) < 2:
        return {"ticks": len(ticks)}
    t, w = np.asarray(ticks).T
    late = (w - t) - np.min(w - t)
    span = t[-1] - t[0]
    expected = span / period
    return {
        "ticks": int(t.size),
        "tick_lateness_median_ms": float(np.median(late) * 1e3),
        "tick_lateness_p99_ms": float(np.percentile(late, 99) * 1e3),
        "tick_lateness_max_ms": float(late.max() * 1e3),
        "ticks_late_over_1ms": int(np.count_nonzero(late > 1e-3)),
        "realtime_rate": float(span / (w[-1] - w[0])),
        "status_messages": int(status.status_messages),
        "status_rate": float(status.status_messages / expected) if expected else math.nan,
        "status_missed": int(status.status_gaps),
        "commands": int(status.commands),
        "command_rate": float(status.commands / expected) if expected else math.nan,
    }


def format_timing(timing: dict) -> str:
    if "tick_lateness_p99_ms" not in timing:
        return "control timing: too few ticks"
    return format_dropped(
        timing.get("dropped_messages", {}),
        (
            "control timing: tick lateness median {tick_lateness_median_ms:.3f} ms, p99 "
            "{tick_lateness_p99_ms:.3f} ms, max {tick_lateness_max_ms:.2f} ms; real-time rate "
            "{realtime_rate:.3f}; status {status_rate:.1%} of nominal ({status_missed} missed); "
            "commands {command_rate:.1%} of nominal; scheduling {scheduling}"
        ).format(**{"scheduling": "?", **timing}),
    )


def format_dropped(dropped: dict[str, int], line: str) -> str:
    """line, followed by the bad messages dropped per channel where there were any."""
    bad = {channel: n for channel, n in dropped.items() if n}
    if not bad:
        return line
    return line + "; bad messages dropped: " + ", ".join(f"{c} {n}" for c, n in bad.items())


class StatusListener:
    """The robot's IIWA_STATUS during the controller's start-up, on an LCM of its own
    opened at construction, so that the connect timeout runs from the controller's start,
    beside its warm-up and its child's. No thread: the messages wait in the socket and
    are handled at each check() (a listening thread would halve the start-up's pace, the
    GIL passing back and forth). check() raises RealArmError (3) when no good status came
    within driver.connect_timeout of the start, or when the stream stopped: no new status
    for START_SILENCE."""

    START_SILENCE = 0.5  # s without a status during start-up: the robot is gone

    def __init__(self, s: Scenario):
        self._channel, self._url = s.driver.status_channel, s.lcm_url
        self._timeout = s.driver.connect_timeout
        self._guard = MessageGuard(self._channel, lcmt_iiwa_status)
        self._lcm = make_lcm(s.lcm_url)
        self.started = time.monotonic()
        self.latest, self.arrival = None, -math.inf
        self._lcm.Subscribe(self._channel, self._take)

    def _take(self, data) -> None:
        msg = self._guard.decode(data)
        if msg is not None:
            self.latest, self.arrival = msg, time.monotonic()

    def check(self) -> None:
        while self._lcm.HandleSubscriptions(0) > 0:
            pass
        now = time.monotonic()
        where = f"{self._channel} on {self._url}"
        if self.latest is None and now - self.started > self._timeout:
            n = self._guard.dropped
            dropped = f" ({n} bad messages dropped)" if n else ""
            raise RealArmError(
                f"control: no {where} within driver.connect_timeout {self._timeout:g} s"
                f"{dropped} (is the robot's driver running, on this LCM URL, with a multicast "
                "route?); nothing was sent",
                3,
            )
        if self.latest is not None and now - self.arrival > self.START_SILENCE:
            raise RealArmError(
                f"control: {where} stopped {now - self.arrival:.1f} s ago, before the first "
                "command; nothing was sent",
                3,
            )

    def fresh(self):
        """The newest status once one is fresh (check() raising meanwhile)."""
        while True:
            self.check()
            if self.latest is not None and time.monotonic() - self.arrival < 0.1:
                return self.latest
            self._lcm.HandleSubscriptions(5)


def run_control(s: Scenario, method: str, duration: float, move_to_task: bool = False, child=None):
    """The command process: listens for the robot's status from its start (StatusListener)
    while it warms up and starts `child` (an object with start() and wait_ready(check),
    the perception process), checks the start, runs for duration seconds in real time.
    Returns (metrics, built, logs); RealArmError on a refusal (2), on no robot or a
    watchdog stop (3), with the metrics in its `metrics` once the loop ran."""
    d = s.driver
    listener = StatusListener(s)
    if child is not None:
        child.start()
    warm_up(lambda lcm: build_command(s, method, lcm, s.arm.q_task))
    if child is not None:
        child.wait_ready(listener.check)
    first = listener.fresh()
    del listener  # its LCM closes
    q0 = np.asarray(first.joint_position_measured, float)
    lcm = make_lcm(s.lcm_url)
    built = build_command(s, method, lcm, q0, move_to_task)
    check_start(s, built.arm, q0, move_to_task)
    safety = built.systems["command_safety"]

    def stop(root):
        ctx = safety.GetMyContextFromRoot(root)
        st = SafetyStatus(*safety.GetOutputPort("status").Eval(ctx))
        return "status watchdog" if st.stage == STOPPED else ""

    sim = realtime_simulator(built, stop)
    scheduling = realtime_priority()
    sim.ResetStatistics()  # real time from now
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    st = SafetyStatus(*safety.GetOutputPort("status").Eval(safety.GetMyContextFromRoot(ctx)))
    logs = logs_of(built, ctx)
    timing = timing_report(safety.ticks, st, d.status_period)
    timing["scheduling"] = scheduling
    timing["dropped_messages"] = dropped_messages(built)
    if len(safety.arrivals) > 1:
        utime, wall = np.asarray(safety.arrivals).T
        timing["status_arrival_gap_max_ms"] = float(np.diff(wall).max() * 1e3)
        timing["status_utime_gap_max_ms"] = float(np.diff(utime).max() * 1e-3)
    metrics = control_metrics(built, logs, st, timing, method, duration)
    if st.stage == STOPPED and st.status_messages == 0:
        e = RealArmError(
            f"control: no {d.status_channel} on {s.lcm_url} within driver.connect_timeout "
            f"{d.connect_timeout:g} s of the control loop's start (the robot stopped "
            "reporting during the start-up); nothing was sent",
            3,
        )
        e.metrics = metrics
        raise e
    if st.stage == STOPPED:
        e = RealArmError(
            f"control: no {d.status_channel} for {st.silence * 1e3:.1f} ms (more than "
            f"{STATUS_TIMEOUT_PERIODS} status periods of {d.status_period * 1e3:g} ms) at "
            f"t={st.stop_time:.3f} s: held the last command and stopped",
            3,
        )
        e.metrics = metrics
        raise e
    return metrics, built, logs


def control_metrics(built, logs, st: SafetyStatus, timing, method, duration) -> dict:
    from srs_drake.assembly.metrics import acceleration_ratios, command_failures

    arm = built.arm
    t, x = logs["arm_state"]
    m = {
        "method": method,
        "duration_s": duration,
        "stage": STAGES[int(st.stage)],
        "stop_time_s": st.stop_time if math.isfinite(st.stop_time) else None,
        "last_status_time_s": st.last_status_time,
        "silence_s": st.silence if st.stage == STOPPED else None,
        "limited_steps": int(st.limited_steps),
        "nonfinite_steps": int(st.nonfinite),
        "ik_failures": command_failures(logs),
        "max_joint_speed_ratio": float((np.abs(x[7:]) / arm.velocity_limits[:, None]).max())
        if x.size
        else math.nan,
        **acceleration_ratios(arm, t, x[7:], logs.get("desired_acceleration")),
        "timing": timing,
    }
    if "reacting" in logs:
        r = logs["reacting"][1][0]
        m["reacting_share"] = float(r.mean()) if r.size else 0.0
    return m


def run_perception(s: Scenario, method: str, duration: float, ready=None, stop=None) -> None:
    """The perception process: builds and warms up (then calls ready()) and runs for
    duration seconds (or until its parent ends it)."""
    lcm = make_lcm(s.lcm_url)
    c = s.camera

    def a_frame(lcm):  # a wall 2 m away, for the extractor's kernels
        frame = encode_depth(np.full((c.height, c.width), 2.0, np.float32), 0)
        lcm.Publish(c.channel, frame.encode(), 0.0)

    warm_up(lambda lcm: build_perception(s, method, lcm), feed=a_frame)
    built = build_perception(s, method, lcm)
    link = built.systems["pose_command_link"]
    timeout = s.driver.connect_timeout
    ended = []

    def stop_or_orphaned(root):
        reason = stop(root) if stop is not None else ""
        if not reason and root.get_time() > timeout:
            age = link.GetOutputPort("age").Eval(link.GetMyContextFromRoot(root))[0]
            reason = "" if math.isfinite(age) else "no command process"
        if reason:
            ended.append(reason)
        return reason

    sim = realtime_simulator(built, stop_or_orphaned)
    if ready is not None:
        ready()
    sim.ResetStatistics()  # real time from now, not from the warm-up
    sim.AdvanceTo(duration)
    line = format_dropped(dropped_messages(built), "control perception: ended")
    if line != "control perception: ended":
        _log.warning(line)
    if ended and ended[0] == "no command process":
        raise RealArmError(
            f"control perception: no {POSE_COMMAND_CHANNEL} on {s.lcm_url} within "
            f"driver.connect_timeout {timeout:g} s of its start (is its command process "
            "running?); nothing was sent",
            3,
        )


def run_robot_sim(s: Scenario, duration: float, q_start=None):
    """The robot process: publishes status from the start, holds the experiment's clock
    until the first command, then runs duration seconds of it. Returns (built, logs,
    metrics) with the logs of the experiment's window; RealArmError if no command came
    within driver.wait seconds."""
    lcm = make_lcm(s.lcm_url)
    warm_up(lambda lcm: build_robot(s, lcm, q_start))
    built = build_robot(s, lcm, q_start)
    # Every command as LCM hands it over (the command rate; the receiver keeps only the
    # newest, so counting what it holds would miss two that arrive within one step).
    arrivals = []
    check = MessageGuard(s.driver.command_channel, lcmt_iiwa_command)

    def arrived(data):
        if check.why_not(data)[0] is not None:
            arrivals.append(time.perf_counter())

    lcm.Subscribe(s.driver.command_channel, arrived)
    clock = built.systems["experiment_clock"]
    wait = s.driver.wait

    lag = [math.inf, 0.0, 0.0]  # (wall - sim) at its least, the largest lag behind it, when

    def stop(root):
        t = root.get_time()
        behind = time.perf_counter() - t
        lag[0] = min(lag[0], behind)
        if behind - lag[0] > lag[1]:
            lag[1], lag[2] = behind - lag[0], t
        start = clock.start_time(clock.GetMyContextFromRoot(root))
        if math.isfinite(start):
            return "done" if t >= start + duration - 1e-9 else ""
        return "no command" if t > wait else ""

    sim = realtime_simulator(built, stop)
    scheduling = realtime_priority()
    sim.ResetStatistics()  # real time from now
    t0 = time.perf_counter()
    sim.AdvanceTo(wait + duration + 1.0)
    wall = time.perf_counter() - t0
    ctx = sim.get_context()
    start = clock.start_time(clock.GetMyContextFromRoot(ctx))
    if not math.isfinite(start):
        raise RealArmError(
            f"robot-sim: no {s.driver.command_channel} on {s.lcm_url} within {wait:g} s", 3
        )
    logs = logs_of(built, ctx, start, start + duration)
    metrics = robot_metrics(built, logs, duration)
    arrived = np.asarray(arrivals)
    within = int(np.count_nonzero(arrived < arrived[0] + duration)) if arrived.size else 0
    metrics["commands_received"] = within
    metrics["command_rate"] = float(within * s.driver.status_period / duration)
    metrics["realtime_factor"] = float(ctx.get_time() / wall)
    metrics["scheduling"] = scheduling
    metrics["max_lag_behind_real_time_s"] = lag[1]
    metrics["max_lag_at_s"] = lag[2] - start
    metrics["dropped_messages"] = dropped_messages(built)
    return built, logs, metrics


def robot_metrics(built, logs, duration) -> dict:
    """run's metrics from the robot's ground truth (the IK's failures are the
    controller's: not known here)."""
    from srs_drake.assembly.metrics import arm_metrics, contact_metrics, true_clearance

    m = arm_metrics(built, logs)
    clearance = true_clearance(built, logs)
    logs["true_clearance"] = (logs["arm_state"][0], clearance[None, :])
    out = {
        "scenario": built.scenario.name,
        "method": "robot-sim",
        "duration_s": duration,
        "min_clearance_m": float(clearance.min()),
        **contact_metrics(built, logs, clearance),
        "all_finite": m["finite"],
    }
    out.update({k: v for k, v in m.items() if k not in ("finite", "_deviations", "ik_failures")})
    return out
