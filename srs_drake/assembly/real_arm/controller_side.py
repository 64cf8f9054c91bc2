"""The controller side of a real arm (`srs-drake control`; the same code on a simulated and
a real robot): the command process's diagram and the perception process's.

  command     CommandSafety (IIWA_STATUS in, the limited IIWA_COMMAND out, the status
              watchdog), the task, and the method's 1 kHz part: the CommandStream (vOTG +
              IK) following ReactionGate's pose target, or the QP peer's joint command
              (solved in the perception process, beside the camera); optionally the
              impedance law's torque (less gravity, which the driver compensates) as the
              feed-forward. It publishes its pose command.
  perception  DepthImageReceiver (the camera watchdog), the front end (extractor, and
              the tracker where the method uses it) and the RVG (or the QP peer), on the
              status' arm state and the command process's pose command; it publishes
              the reaction (pose target, obstacle points, the QP's joint command) for
              ReactionGate. A process of its own so that the command loop never waits
              for an image (the paper's split).
The perception process's extractor and tracker look for a new frame every FRAME_POLL and
process each once, as it arrives.
"""

from __future__ import annotations

import numpy as np
from drake import lcmt_iiwa_status, lcmt_image_array, lcmt_scope
from pydrake.manipulation import IiwaStatusReceiver
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Gain,
    MatrixGain,
    Multiplexer,
)

from srs_drake.assembly.diagram import BuiltDiagram, DiagramAssembly
from srs_drake.assembly.real_arm.protocol import (
    FRAME_POLL,
    LINK_TIMEOUT_PERIODS,
    REACTION_PERIOD,
    add_lcm,
    reaction_fields,
    subscribe,
)
from srs_drake.assembly.scenario import Scenario
from srs_drake.core.perception import CameraIntrinsics, look_at
from srs_drake.core.pose import POSE_SIZE, pack_pose
from srs_drake.plant.lcm_messages import POSE_COMMAND_CHANNEL, REACTION_CHANNEL
from srs_drake.systems.command_safety import CommandSafety
from srs_drake.systems.depth_image_receiver import DepthImageReceiver, ReceiverStatus
from srs_drake.systems.impedance_controller import ImpedanceController
from srs_drake.systems.reaction_gate import ReactionGate
from srs_drake.systems.vector_message_receiver import VectorMessageReceiver
from srs_drake.systems.vector_message_sender import VectorMessageSender


def _status_state(a: DiagramAssembly, lcm) -> None:
    """a.state from IIWA_STATUS through Drake's IiwaStatusReceiver ([q, v])."""
    b = a.builder
    sub = subscribe(
        a, "status_subscriber", a.s.driver.status_channel, lcmt_iiwa_status, lcm, cpp=True
    )
    receiver = a.add("iiwa_status_receiver", IiwaStatusReceiver(7))
    b.Connect(sub.get_output_port(), receiver.GetInputPort("lcmt_iiwa_status"))
    mux = a.add("arm_state", Multiplexer([7, 7]))
    b.Connect(receiver.GetOutputPort("position_measured"), mux.get_input_port(0))
    b.Connect(receiver.GetOutputPort("velocity_estimated"), mux.get_input_port(1))
    a.use_state(mux.get_output_port())


# ------------------------------------------------------------------- perception
def build_perception(s: Scenario, method: str, lcm, image_lcm=None) -> BuiltDiagram:
    """The perception process's diagram (see the module docstring); the depth images
    come from `image_lcm` (their own bus; default `lcm`)."""
    a = DiagramAssembly(s, method, 0.01)
    b = a.builder
    a.add_plant_model()
    add_lcm(a, lcm)
    if image_lcm is not None and image_lcm is not lcm:
        a.add("image_lcm", LcmInterfaceSystem(image_lcm))
    _status_state(a, lcm)
    c = s.one_camera()
    images = subscribe(a, "image_subscriber", c.channel, lcmt_image_array, image_lcm or lcm)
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
    pose_sub = subscribe(
        a, "pose_command_subscriber", POSE_COMMAND_CHANNEL, lcmt_scope, lcm, size=POSE_SIZE
    )
    link = a.add(
        "pose_command_link",
        VectorMessageReceiver({"pose_command": POSE_SIZE}, task0, s.driver.status_period),
    )
    b.Connect(pose_sub.get_output_port(), link.GetInputPort("lcmt_scope"))
    a.use_pose_command(link.GetOutputPort("pose_command"))
    k = s.reaction.num_points
    plan = a.method_spec
    fields = reaction_fields(k, plan.joint_command)
    sender = a.add("reaction_sender", VectorMessageSender(fields))
    ports = dict(a.obstacle_ports)
    if plan.joint_command:  # here, beside the camera, not in the 1 kHz loop
        qp = a.add_reaction()
        for name in ("desired_state", "desired_acceleration"):
            ports[name] = qp.GetOutputPort(name)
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


# ---------------------------------------------------------------------- command
def build_command(
    s: Scenario, method: str, lcm, q_start, move_to_task: bool = False, connect_timeout=None
) -> BuiltDiagram:
    """The command process's diagram (see the module docstring); q_start is the measured
    configuration at the start (the first command); connect_timeout is CommandSafety's
    wait for the first status from the loop's first tick (default driver.connect_timeout).
    """
    a = DiagramAssembly(s, method, 1e-3)
    b = a.builder
    a.add_plant_model()
    add_lcm(a, lcm)
    d = s.driver
    feedforward = d.control_mode == "position_and_torque"
    status = subscribe(a, "status_subscriber", d.status_channel, lcmt_iiwa_status, lcm)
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
            connect_timeout=d.connect_timeout if connect_timeout is None else connect_timeout,
        ),
    )
    b.Connect(status.get_output_port(), safety.GetInputPort("lcmt_iiwa_status"))
    a.use_state(safety.GetOutputPort("measured_state"))
    a.add_task()
    plan = a.method_spec
    a.add_controller_plant()
    if plan.perceives:
        gate = _add_reaction_link(a, lcm, plan)
        target = gate.GetOutputPort("pose_target")
    else:
        target = a.task.get_output_port()
    if plan.joint_command:  # solved in the perception process; its command comes here
        source = gate
        a.use_joint_command(gate, pose_command="pose_target")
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


def _add_reaction_link(a: DiagramAssembly, lcm, plan):
    """The perception process's reaction as the command process receives it: the link
    (VectorMessageReceiver) and ReactionGate (the reaction, or the task pose when the link
    or the camera is dead) for the method's plan; sets a.obstacle_ports and returns the
    gate."""
    s, b, d = a.s, a.builder, a.s.driver
    k = s.reaction.num_points
    fields = reaction_fields(k, plan.joint_command)
    size = sum(fields.values())
    initial = np.zeros(size)
    initial[:POSE_SIZE] = pack_pose(*a.task.pose(0.0))
    sub = subscribe(a, "reaction_subscriber", REACTION_CHANNEL, lcmt_scope, lcm, size=size)
    poll = min(REACTION_PERIOD, d.status_period)
    link = a.add("reaction_link", VectorMessageReceiver(fields, initial, poll))
    b.Connect(sub.get_output_port(), link.GetInputPort("lcmt_scope"))
    hold = np.concatenate([a.q_task, np.zeros(7)]) if plan.joint_command else None
    timeout = LINK_TIMEOUT_PERIODS * s.first_camera().period
    gate = a.add("reaction_gate", ReactionGate(k, timeout, poll, hold))
    b.Connect(a.task.get_output_port(), gate.GetInputPort("task_pose"))
    names = ["pose_target", "obstacle_found", "camera_stale", "age"]
    if plan.joint_command:
        names += ["desired_state", "desired_acceleration"]
    for name in names:
        b.Connect(link.GetOutputPort(name), gate.GetInputPort(name))
    ports = {
        "obstacle_points": link.GetOutputPort("obstacle_points"),
        "obstacle_found": gate.GetOutputPort("obstacle_found"),
    }
    if plan.tracked:
        for name in ("obstacle_remembered", "obstacle_velocity"):
            ports[name] = link.GetOutputPort(name)
    a.use_obstacle_ports(ports)
    a.log("reacting", gate.GetOutputPort("reacting"))
    a.log("pose_target", gate.GetOutputPort("pose_target"), d.status_period)
    a.log("obstacle_points", link.GetOutputPort("obstacle_points"), d.status_period)
    a.log("obstacle_found", gate.GetOutputPort("obstacle_found"), d.status_period)
    return gate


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
