"""The diagrams of a real arm, split as the robot and its controller are: processes that
talk over LCM with Drake's own messages (plant.lcm_messages).

  protocol         what the processes agree on: the methods `control` runs, the links'
                   rates, the reaction vector's layout, the LCM and its guarded
                   subscribers (RealArmError, make_lcm, subscribe, dropped_messages)
  robot_side       `srs-drake robot-sim`'s diagrams (a real robot has Drake's iiwa
                   driver and the camera's own instead): the robot (build_robot) and
                   the camera (build_camera), each a process of its own
  controller_side  `srs-drake control`'s diagrams, the same code on a simulated and a
                   real robot: the 1 kHz command process (build_command) and the
                   perception process (build_perception)
  runtime          running them in wall-clock time: warm_up, realtime_priority,
                   realtime_simulator, StatusListener, wait_for_message, HostSteal
  runs             the processes' runs and reports: run_control, run_perception,
                   run_robot_sim, their metrics, timing_report, check_start

The names the commands (tools.real_arm) and the tests use are re-exported here.
"""

from srs_drake.assembly.real_arm.controller_side import build_command, build_perception
from srs_drake.assembly.real_arm.protocol import (
    FRAME_POLL,
    LINK_TIMEOUT_PERIODS,
    REACTION_PERIOD,
    RealArmError,
    check_control_method,
    control_methods,
    dropped_messages,
    image_bus,
    make_lcm,
    reaction_fields,
)
from srs_drake.assembly.real_arm.robot_side import build_camera, build_robot
from srs_drake.assembly.real_arm.runs import (
    check_start,
    control_metrics,
    format_dropped,
    format_timing,
    robot_metrics,
    run_control,
    run_perception,
    run_robot_sim,
    timing_report,
)
from srs_drake.assembly.real_arm.runtime import (
    DEVICE_NICE,
    FIFO_PRIORITY,
    HostSteal,
    RealTimeLag,
    StatusListener,
    advance_as_a_device,
    device_priority,
    normal_priority,
    realtime_priority,
    realtime_simulator,
    wait_for_message,
    warm_up,
)

__all__ = [
    "control_methods",
    "DEVICE_NICE",
    "FIFO_PRIORITY",
    "HostSteal",
    "RealTimeLag",
    "FRAME_POLL",
    "LINK_TIMEOUT_PERIODS",
    "REACTION_PERIOD",
    "RealArmError",
    "StatusListener",
    "advance_as_a_device",
    "device_priority",
    "build_camera",
    "build_command",
    "build_perception",
    "build_robot",
    "check_control_method",
    "check_start",
    "control_metrics",
    "dropped_messages",
    "format_dropped",
    "format_timing",
    "image_bus",
    "make_lcm",
    "reaction_fields",
    "normal_priority",
    "realtime_priority",
    "realtime_simulator",
    "robot_metrics",
    "run_control",
    "run_perception",
    "run_robot_sim",
    "timing_report",
    "wait_for_message",
    "warm_up",
]
