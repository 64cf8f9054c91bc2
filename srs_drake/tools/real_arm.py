"""`srs-drake robot-sim` and `srs-drake control`: the two commands of a real arm.

Each starts its second process itself (robot-sim its camera, control its perception; see
assembly.real_arm) as `python -m srs_drake.tools.cli COMMAND ... --part NAME`, a child
that dies with its parent (Linux PR_SET_PDEATHSIG) and is ended when the parent ends.
The parent starts its real-time loop only once the child has built and warmed up its
diagram (it says "ready" on its stdout), so that no one-time cost competes with the loop.
The 1 kHz loops run in the SCHED_FIFO class where permitted (assembly.real_arm
.realtime_priority); the children in the normal class (a FIFO camera rendering for 15 ms
at a time starves the kernel's network work, and status messages are lost).
"""

from __future__ import annotations

import ctypes
import json
import logging
import math
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from srs_drake.tools.outputs import write_json, write_log

# How long a child may take to build and warm up: the first run on a machine compiles the
# numerical kernels (a minute or more).
CHILD_START_TIMEOUT = 300.0
READY = "ready"


def _die_with_parent() -> None:
    """The child ends when its parent does, however the parent ends (Linux)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class ChildProcess:
    """A command's second process (`... --part NAME`): start() launches it, wait_ready()
    waits until it says it is ready, calling check() every CHECK_PERIOD meanwhile (the
    parent's own watchdogs, e.g. no robot: check raises to give up), end() ends it."""

    CHECK_PERIOD = 0.1

    def __init__(self, argv: list[str], part: str, timeout: float = CHILD_START_TIMEOUT):
        self.cmd = [sys.executable, "-m", "srs_drake.tools.cli", *argv, "--part", part]
        self.part, self.timeout, self.process = part, timeout, None

    def start(self) -> None:
        self.process = subprocess.Popen(
            self.cmd, preexec_fn=_die_with_parent, stdout=subprocess.PIPE, text=True
        )

    def wait_ready(self, check=None) -> None:
        """RealArmError (3) if the child is not ready within timeout, or ended."""
        from srs_drake.assembly.real_arm import RealArmError

        end = time.monotonic() + self.timeout
        while time.monotonic() < end:
            if check is not None:
                check()
            ready, _, _ = select.select([self.process.stdout], [], [], self.CHECK_PERIOD)
            if ready:
                if self.process.stdout.readline().strip() == READY:
                    return
                break
        self.end()
        raise RealArmError(f"the {self.part} process did not start within {self.timeout:g} s", 3)

    def end(self) -> None:
        _end_child(self.process)


def _start_child(argv: list[str], part: str, timeout: float) -> ChildProcess:
    """The child process, once it is ready (RealArmError if it is not within timeout)."""
    child = ChildProcess(argv, part, timeout)
    child.start()
    child.wait_ready()
    return child


def _say_ready() -> None:
    print(READY, flush=True)


_ENDED = []


def _end_on_sigterm():
    """A stop function for realtime_simulator: "ended" once SIGTERM came (the parent
    ends its child this way), so that the simulation stops between steps."""
    signal.signal(signal.SIGTERM, lambda *_: _ENDED.append(True))
    return lambda root: "ended" if _ENDED else ""


def _end_child(child: subprocess.Popen | None) -> None:
    if child is None or child.poll() is not None:
        return
    child.terminate()
    try:
        child.wait(5.0)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


def _quiet_logging() -> None:
    """Warnings as one line each on stderr, no logger names or tracebacks."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    log = logging.getLogger("srs_drake")
    log.handlers[:] = [handler]
    log.propagate = False
    log.setLevel(logging.INFO)


def _scenario(args):
    from srs_drake.assembly.diagram import check_arm
    from srs_drake.assembly.scenario import Overrides, ScenarioError, load_scenario

    overrides = Overrides(list(args.set or []), args.scenario_text)
    s = load_scenario(args.name, args.scenarios, overrides)
    if args.lcm is not None:
        s.lcm_url = args.lcm
    if args.camera_lcm is not None:
        s.camera_lcm_url = args.camera_lcm
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ScenarioError(f"--duration must be > 0, got {args.duration}")
        s.duration = args.duration
    check_arm(s)
    return s


def _floats(text: str, n: int | None, what: str) -> list[float]:
    from srs_drake.assembly.scenario import ScenarioError

    try:
        values = [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        values = []
    if not values or (n is not None and len(values) != n) or not all(map(math.isfinite, values)):
        count = f"{n} " if n else ""
        raise ScenarioError(f"{what} must be {count}finite numbers, got {text!r}")
    return values


def cmd_robot_sim(args, argv: list[str]) -> int:
    from srs_drake.assembly import real_arm

    _quiet_logging()
    s = _scenario(args)
    q_start = _floats(args.start_q, 7, "--start-q") if args.start_q else None
    outages = []
    for text in args.camera_outage or []:
        a, b = _floats(text, 2, "--camera-outage")
        outages.append((a, a + b))
    if args.part == "camera":
        real_arm.warm_up(lambda lcm: real_arm.build_camera(s, lcm, outages))
        lcm = real_arm.make_lcm(s.lcm_url)
        built = real_arm.build_camera(s, lcm, outages, real_arm.image_bus(s, lcm))
        lag = real_arm.RealTimeLag.from_start_of(built.systems["experiment_clock"])
        sim = real_arm.realtime_simulator(built, _end_on_sigterm(), lag)
        scheduling = real_arm.device_priority()
        _say_ready()
        sim.ResetStatistics()  # real time from now
        t0 = time.perf_counter()
        lag.start()
        skipped = 0
        try:
            skipped = real_arm.advance_as_a_device(
                sim, s.driver.wait + s.duration + 5.0, s.first_camera().period
            )
        finally:
            status = (
                built.systems["depth_image_publisher"]
                .GetOutputPort("status")
                .Eval(
                    built.systems["depth_image_publisher"].GetMyContextFromRoot(sim.get_context())
                )
            )
            wall = time.perf_counter() - t0
            line = (
                f"robot-sim camera: {int(status[0])} frames published, {int(status[1])} "
                f"withheld, {skipped} skipped (late); real-time rate "
                f"{sim.get_context().get_time() / wall:.3f}, at most {lag.worst * 1e3:.0f} ms "
                f"behind real time; {scheduling}"
            )
            print(real_arm.format_dropped(real_arm.dropped_messages(built), line), file=sys.stderr)
        return 0
    child = None
    try:
        child = _start_child(argv, "camera", CHILD_START_TIMEOUT)
        built, logs, metrics = real_arm.run_robot_sim(s, s.duration, q_start)
    except real_arm.RealArmError as e:
        print(str(e), file=sys.stderr)
        return e.exit_code
    finally:
        if child is not None:
            child.end()
    folder = Path(args.out) / s.name
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "metrics.json", metrics, s)
    write_log(folder / "log.npz", logs)
    print(
        f"robot-sim {s.name}: min clearance {metrics['min_clearance_m'] * 100:+.1f} cm"
        f"{' (collided with ' + metrics['collided_with'] + ')' if metrics['collided'] else ''}"
        f", tip deviation {metrics['max_tip_position_deviation_m'] * 1e3:.1f} mm, "
        f"commands {metrics['command_rate']:.1%} of nominal; wrote {folder}"
    )
    return 0


def cmd_control(args, argv: list[str]) -> int:
    from srs_drake.assembly import real_arm
    from srs_drake.assembly.methods import get_method

    _quiet_logging()
    s = _scenario(args)
    method = args.method or s.method
    real_arm.check_control_method(method)
    if args.part == "perception":
        try:
            real_arm.run_perception(
                s, method, s.driver.wait + s.duration + 5.0, _say_ready, _end_on_sigterm()
            )
        except real_arm.RealArmError as e:
            print(str(e), file=sys.stderr)
            return e.exit_code
        return 0
    code, logs = 0, None
    child = ChildProcess(argv, "perception") if get_method(method).perceives else None
    try:
        metrics, _, logs = real_arm.run_control(
            s, method, s.duration, args.move_to_task, child=child
        )
    except real_arm.RealArmError as e:
        print(str(e), file=sys.stderr)
        metrics, code = getattr(e, "metrics", None), e.exit_code
    finally:
        if child is not None:
            child.end()
    if metrics is not None:
        print(real_arm.format_timing(metrics["timing"]))
        metrics = dict(metrics, scenario=s.name, exit_code=code)
        if args.out:
            folder = Path(args.out) / s.name
            folder.mkdir(parents=True, exist_ok=True)
            write_json(folder / "control.json", metrics, s)
            if logs:
                write_log(folder / "control_log.npz", logs)
        if args.json:
            print(json.dumps(metrics, default=str))
    return code
