"""The robot side of a real arm as `srs-drake robot-sim` simulates it (a real robot has
Drake's iiwa driver and the camera's own instead): the robot's diagram and the camera's,
each in a process of its own.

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
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from drake import lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.manipulation import (
    IiwaCommandReceiver,
    IiwaControlMode,
    IiwaDriver,
    IiwaStatusReceiver,
    IiwaStatusSender,
    SimIiwaDriver,
)
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from srs_drake.assembly.diagram import BuiltDiagram, DiagramAssembly
from srs_drake.assembly.real_arm.protocol import add_lcm, subscribe
from srs_drake.assembly.scenario import Scenario
from srs_drake.core.obstacle_path import obstacle_bodies
from srs_drake.systems.depth_image_publisher import DepthImagePublisher
from srs_drake.systems.depth_sensor import DepthSensor
from srs_drake.systems.experiment_clock import ExperimentClock

# What the driver sends back, every one of SimIiwaDriver's outputs IiwaStatusSender reads.
_STATUS_FIELDS = (
    "position_commanded",
    "position_measured",
    "velocity_estimated",
    "torque_commanded",
    "torque_measured",
    "torque_external",
)


def _mode(s: Scenario) -> IiwaControlMode:
    if s.driver.control_mode == "position_and_torque":
        return IiwaControlMode.kPositionAndTorque
    return IiwaControlMode.kPositionOnly


def build_robot(s: Scenario, lcm, q_start=None, log_period: float = 1e-3) -> BuiltDiagram:
    """The robot process's diagram (see the module docstring)."""
    a = DiagramAssembly(s, "none", log_period)
    b = a.builder
    a.add_plant()
    q0 = a.q_task if q_start is None else np.asarray(q_start, float)
    a.plant.SetDefaultPositions(a.instance, q0)
    add_lcm(a, lcm)
    d = s.driver
    command_raw = subscribe(a, "command_subscriber", d.command_channel, lcmt_iiwa_command, lcm)
    command = subscribe(
        a, "command_subscriber_cpp", d.command_channel, lcmt_iiwa_command, lcm, cpp=True
    )
    clock = a.add("experiment_clock", ExperimentClock(d.status_period))
    b.Connect(command_raw.get_output_port(), clock.GetInputPort("lcmt_iiwa_command"))
    experiment_time = clock.GetOutputPort("experiment_time")
    spheres = _add_robot_obstacle(a, experiment_time)
    a.add_task(clock=experiment_time)
    driver = _add_driver(a, lcm, command)
    if not spheres:
        monitor = a.add_clearance_monitor()
        a.log("clearance", monitor.GetOutputPort("clearance"), 0.01)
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


def _add_robot_obstacle(a: DiagramAssembly, experiment_time) -> bool:
    """The scripted obstacle on the experiment's clock; whether every obstacle is a
    sphere (then it stays out of the plant's SceneGraph, see below)."""
    s = a.s
    spheres = all(o.shape == "sphere" for o in obstacle_bodies(s.obstacles or [s.obstacle]))
    # The clearance to spheres is exact from the logs (metrics.true_clearance): they stay
    # out of the plant's SceneGraph, whose every contact query would otherwise evaluate
    # their pose (a Python call per plant step).
    a.add_obstacles(clock=experiment_time, in_scene=not spheres)
    return spheres


def _add_driver(a: DiagramAssembly, lcm, command):
    """Drake's SimIiwaDriver behind IiwaCommandReceiver (the command subscriber's
    messages) and IiwaStatusSender (IIWA_STATUS every status period), as a real iiwa's
    driver talks; returns the driver."""
    b, d = a.builder, a.s.driver
    mode = _mode(a.s)
    config = IiwaDriver(
        control_mode="position_only"
        if mode == IiwaControlMode.kPositionOnly
        else "position_and_torque",
        lcm_status_period=d.status_period,
    )
    driver = SimIiwaDriver.AddToBuilder(b, a.plant, a.instance, config, a.add_controller_plant())
    a.systems["sim_iiwa_driver"] = driver
    receiver = a.add("iiwa_command_receiver", IiwaCommandReceiver(7, mode))
    b.Connect(command.get_output_port(), receiver.GetInputPort("lcmt_iiwa_command"))
    b.Connect(driver.GetOutputPort("position_measured"), receiver.GetInputPort("position_measured"))
    b.Connect(receiver.GetOutputPort("position"), driver.GetInputPort("position"))
    if mode == IiwaControlMode.kPositionAndTorque:
        b.Connect(receiver.GetOutputPort("torque"), driver.GetInputPort("torque"))
    sender = a.add("iiwa_status_sender", IiwaStatusSender(7))
    for name in _STATUS_FIELDS:
        b.Connect(driver.GetOutputPort(name), sender.GetInputPort(name))
    publisher = a.add(
        "status_publisher",
        LcmPublisherSystem.Make(
            d.status_channel, lcmt_iiwa_status, lcm, d.status_period, use_cpp_serializer=True
        ),
    )
    b.Connect(sender.get_output_port(), publisher.get_input_port())
    return driver


def build_camera(s: Scenario, lcm, outages=(), image_lcm=None) -> BuiltDiagram:
    """The camera process's diagram (see the module docstring): the arm's status and the
    first command from `lcm`, the depth images published on `image_lcm` (the images' own
    bus; default `lcm`)."""
    # The plant only carries the arm's geometry here: stepped at the frame rate.
    s = dc.replace(s, arm=dc.replace(s.arm, time_step=s.one_camera().period))
    a = DiagramAssembly(s, "none", 0.01)
    b = a.builder
    a.add_plant()
    # The arm is drawn where IIWA_STATUS says it is, not simulated.
    b.Disconnect(
        a.plant.get_geometry_pose_output_port(),
        a.scene_graph.get_source_pose_port(a.plant.get_source_id()),
    )
    add_lcm(a, lcm)
    d = s.driver
    status = subscribe(a, "status_subscriber", d.status_channel, lcmt_iiwa_status, lcm, cpp=True)
    receiver = a.add("iiwa_status_receiver", IiwaStatusReceiver(7))
    b.Connect(status.get_output_port(), receiver.GetInputPort("lcmt_iiwa_status"))
    to_pose = a.add("arm_pose", MultibodyPositionToGeometryPose(a.plant))
    b.Connect(receiver.GetOutputPort("position_measured"), to_pose.get_input_port())
    b.Connect(
        to_pose.get_output_port(), a.scene_graph.get_source_pose_port(a.plant.get_source_id())
    )
    command = subscribe(a, "command_subscriber", d.command_channel, lcmt_iiwa_command, lcm)
    clock = a.add("experiment_clock", ExperimentClock(d.status_period, wall_clock=True))
    b.Connect(command.get_output_port(), clock.GetInputPort("lcmt_iiwa_command"))
    a.add_obstacles(clock=clock.GetOutputPort("experiment_time"))
    from srs_drake.plant.scene import add_depth_camera

    camera, _, _, _ = add_depth_camera(b, a.scene_graph, s.first_camera(), name="rgbd_sensor")
    sensor = a.add("depth_sensor", DepthSensor(s.first_camera()))
    b.Connect(camera.depth_image_32F_output_port(), sensor.GetInputPort("depth_image_in"))
    c = s.first_camera()
    publisher = a.add(
        "depth_image_publisher",
        DepthImagePublisher(
            image_lcm or lcm, c.channel, c.width, c.height, c.period, outages, wall_stamps=True
        ),
    )
    b.Connect(sensor.GetOutputPort("depth_image"), publisher.GetInputPort("depth_image"))
    b.Connect(sensor.GetOutputPort("capture_time"), publisher.GetInputPort("capture_time"))
    b.Connect(clock.GetOutputPort("experiment_time"), publisher.GetInputPort("clock"))
    a.log("camera_status", publisher.GetOutputPort("status"))
    return a.build()
