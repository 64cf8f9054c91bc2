"""Running a real arm's diagram in wall-clock time: paying one-time costs before the loop
(warm_up), the SCHED_FIFO class for the 1 kHz loops (realtime_priority), a Simulator paced
at real time that ends on a stop reason (realtime_simulator), and listening for the
robot before the loop starts (StatusListener, wait_for_message), and how much of the
machine's CPU its hypervisor took meanwhile (HostSteal).

Every process runs in real time (Simulator target rate 1) and with periodic events, so
the diagram never skips ahead. The 1 kHz loops run in the SCHED_FIFO class where the
system permits; the camera and perception in the normal class.
"""

from __future__ import annotations

import gc
import logging
import math
import time

from drake import lcmt_iiwa_status
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    InitializeParams,
    Simulator,
    SimulatorConfig,
    SimulatorStatus,
)
from pydrake.systems.framework import EventStatus

from srs_drake.assembly.diagram import BuiltDiagram
from srs_drake.assembly.real_arm.protocol import RealArmError, make_lcm
from srs_drake.assembly.scenario import Scenario
from srs_drake.plant.lcm_guard import MessageGuard

# The real-time priority of the 1 kHz loops (robot-sim's and control's), when permitted.
FIFO_PRIORITY = 10
# The nice value of robot-sim's camera: below the machine's normal work.
DEVICE_NICE = 5


class HostSteal:
    """The share of this machine's CPU time that its hypervisor gave to other guests from
    this object's creation to share(): Linux's `steal` column of /proc/stat over all its
    columns up to steal (the guest columns are inside `user`). On a virtual machine whose
    host is oversubscribed, steal, not the code, is what leaves a 1 kHz loop tens of
    milliseconds late (no in-guest priority helps); a robot's own computer reads 0.
    share() is None where /proc/stat is not there."""

    def __init__(self, path: str = "/proc/stat"):
        self.path = path
        self._start = self.read()

    def read(self) -> tuple[int, int] | None:
        """(steal, total) in clock ticks since boot, or None."""
        try:
            with open(self.path) as f:
                fields = f.readline().split()
        except OSError:
            return None
        if len(fields) < 9 or fields[0] != "cpu":
            return None
        ticks = [int(v) for v in fields[1:9]]
        return ticks[7], sum(ticks)

    def share(self) -> float | None:
        now = self.read()
        if now is None or self._start is None:
            return None
        total = now[1] - self._start[1]
        return (now[0] - self._start[0]) / total if total > 0 else 0.0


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


def device_priority(nice: int = DEVICE_NICE) -> str:
    """Gives this process the nice value `nice` where the system permits it: the camera
    that robot-sim simulates, which on a real robot is a device of its own and takes
    nothing from the controller's computer. Here it shares the machine, and it must not
    take the CPU from the perception process or from the kernel's network work (a camera
    rendering above them delays status messages past control's watchdog): below them it
    takes what is left, and skips the frames it cannot make (advance_as_a_device).
    Returns "nice N", or "normal (the reason)"."""
    import os

    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except (AttributeError, OSError) as e:
        return f"normal ({getattr(e, 'strerror', None) or e})"
    return f"nice {nice}"


def normal_priority() -> None:
    """Back to the normal class once a 1 kHz loop has ended: what a process does after
    its loop (the metrics, the logs) must not starve the processes still running."""
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass


class RealTimeLag:
    """How far a simulation paced at real time fell behind the wall clock during the
    experiment: observe(root) at every step (the simulator's monitor); start() arms it
    just before the run (the steps of Initialize and of the set-up before it are not the
    run's). A paced simulation is never ahead, so the least (wall - simulated time) seen
    since start() is its on-time offset; `worst` is the most it fell behind that offset
    (s) while window(root) held (the experiment running; always, without a window) and
    `at` the simulated time it did (NaN until then). The offset is kept from before the
    window, so a process still behind from the others' start-up when the experiment
    begins counts as behind. A process that falls behind acts on an old world: the robot
    sends old states, the camera old frames, perception an old reaction."""

    def __init__(self, window=None):
        self._window = window
        self._armed = False
        self._least = math.inf
        self.worst, self.at = 0.0, math.nan

    @classmethod
    def from_start_of(cls, clock) -> RealTimeLag:
        """A meter whose window opens when `clock` (an ExperimentClock of the diagram)
        has seen the first command."""
        return cls(lambda root: clock.started(clock.GetMyContextFromRoot(root)))

    def start(self) -> None:
        self._armed = True

    def observe(self, root) -> None:
        if not self._armed:
            return
        t = root.get_time()
        behind = time.perf_counter() - t
        self._least = min(self._least, behind)
        if behind - self._least > self.worst and (self._window is None or self._window(root)):
            self.worst, self.at = behind - self._least, t


def realtime_simulator(built: BuiltDiagram, stop, lag: RealTimeLag | None = None) -> Simulator:
    """A Simulator paced at real time whose monitor ends the run when stop(context)
    returns a reason (a string), and feeds `lag` (if given) every step."""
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
        if lag is not None:
            lag.observe(root)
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


def advance_as_a_device(sim: Simulator, end: float, period: float) -> int:
    """Advances a simulator paced at real time (just reset) to `end` as a device keeps
    time: when it has fallen more than `period` behind the wall clock, it jumps to the
    present by whole periods (the phase held), dropping the frames it could not make,
    instead of catching up flat out (a camera rendering a burst of late frames holds a
    core that the reaction needs). Stops early on the monitor's termination. Returns
    the number of periods skipped."""
    ctx = sim.get_mutable_context()
    t0, wall0, skipped = ctx.get_time(), time.perf_counter(), 0
    while ctx.get_time() < end:
        status = sim.AdvanceTo(min(end, ctx.get_time() + period))
        if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
            break
        behind = (time.perf_counter() - wall0) - (ctx.get_time() - t0)
        if behind > period:
            k = math.floor(behind / period)
            ctx.SetTime(ctx.get_time() + k * period)
            # Drake asks for Initialize after a change of time (its initialization
            # events are not the run's: suppressed). It also resets the real-time pacing,
            # now on time again.
            sim.Initialize(InitializeParams(suppress_initialization_events=True))
            skipped += k
    return skipped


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
        """The newest status once a live one came (check() raising meanwhile): one that
        arrived after every status waiting in the socket was handled. A status is timed
        when it is handled, and those that waited through the start-up (its warm-up does
        not handle them) may be from a robot that has stopped since."""
        self.check()  # handles those waiting
        since = time.monotonic()
        while True:
            self._lcm.HandleSubscriptions(5)
            self.check()
            if self.latest is not None and self.arrival > since:
                return self.latest
