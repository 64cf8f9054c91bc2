"""The parsers of `srs-drake robot-sim` and `srs-drake control`, the two commands of a
real arm. Their handlers live in srs_drake.tools.real_arm, with the second process each
command starts (as `python -m srs_drake.tools.cli COMMAND ... --part NAME`, hence the
hidden --part option and the raw argv the handlers are given)."""

from __future__ import annotations

import argparse

from srs_drake.tools.commands.common import OVERRIDES, SCENARIOS, add_command, describe

LCM = (("--lcm",), {"metavar": "URL", "help": "the LCM URL (default: the scenario's lcm_url)"})
CAMERA_LCM = (
    ("--camera-lcm",),
    {"metavar": "URL", "help": "the depth images' LCM URL (default: camera_lcm_url)"},
)
DURATION = (("--duration",), {"type": float, "metavar": "S", "help": "override the duration (s)"})
# Which of a command's processes this one is (set by the command for its child only).
PART = (("--part",), {"choices": ["camera", "perception"], "help": argparse.SUPPRESS})
NAME = (("name",), {"metavar": "NAME", "help": "the scenario"})


def add_parsers(sub, exit_codes: str) -> None:
    """exit_codes: the sentence of the exit codes every command shares (cli's), which
    these two extend with their own 3."""
    _add_robot_sim(sub, exit_codes)
    _add_control(sub, exit_codes)


def _add_robot_sim(sub, exit_codes: str) -> None:
    add_command(
        sub,
        "robot-sim",
        help="play the robot over LCM: the arm, Drake's simulated iiwa driver, the camera",
        description=describe(_robot_sim),
        epilog=f"{exit_codes}, 3 no command arrived",
        options=(
            NAME,
            SCENARIOS,
            LCM,
            CAMERA_LCM,
            (("--out",), {"default": "results", "metavar": "DIR", "help": "output folder"}),
            DURATION,
            (
                ("--start-q",),
                {"metavar": "Q", "help": "start here (7 angles, rad; default q_task)"},
            ),
            (
                ("--camera-outage",),
                {"action": "append", "metavar": "START,LENGTH", "help": "stop the images (s)"},
            ),
            PART,
            *OVERRIDES,
        ),
        func=_robot_sim,
    )


def _add_control(sub, exit_codes: str) -> None:
    add_command(
        sub,
        "control",
        help="drive an arm over LCM (Drake's iiwa messages) with a depth camera",
        description=describe(_control),
        epilog=f"{exit_codes}, 3 stopped by a watchdog (no status)",
        options=(
            NAME,
            SCENARIOS,
            LCM,
            CAMERA_LCM,
            DURATION,
            (("--method",), {"metavar": "M", "help": "the method (default: the scenario's)"}),
            (
                ("--move-to-task",),
                {"action": "store_true", "help": "move slowly to q_task first if far from it"},
            ),
            (("--out",), {"metavar": "DIR", "help": "also write OUT/NAME/control.json"}),
            (("--json",), {"action": "store_true", "help": "print the metrics as JSON"}),
            PART,
            *OVERRIDES,
        ),
        func=_control,
    )


def _robot_sim(args) -> int:
    """Simulates the robot side of a real arm in real time: the arm's plant behind Drake's
    SimIiwaDriver (IIWA_STATUS out, IIWA_COMMAND in), the depth camera's compressed
    images, the scripted obstacle, which starts with the first command; --duration
    counts from then. Writes OUT/NAME/metrics.json and log.npz (ground truth, like run).
    """
    from srs_drake.tools.real_arm import cmd_robot_sim

    return cmd_robot_sim(args, args.argv)


def _control(args) -> int:
    """The controller a user points at a real arm: IIWA_STATUS and the camera's images in,
    IIWA_COMMAND out, in real time, with the scenario's method, vOTG and IK and a safety
    layer (limits, per-step budget, status and camera watchdogs). Perception runs in a
    process of its own. Prints its timing at the end.
    """
    from srs_drake.tools.real_arm import cmd_control

    return cmd_control(args, args.argv)
