"""CommandSafety: the controller's last stage before a real arm: status in, a limited joint
command out over LCM, and the status watchdog."""

from __future__ import annotations

import logging
import math
import time
from typing import NamedTuple

import numpy as np
from drake import lcmt_iiwa_status
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.command_limits import limit_step
from srs_drake.plant.lcm_guard import MessageGuard
from srs_drake.plant.lcm_messages import iiwa_command
from srs_drake.systems.named_state import NamedGroups

_log = logging.getLogger("srs_drake")

# The status watchdog: no status for this many driver periods stops the controller.
STATUS_TIMEOUT_PERIODS = 3
# A slow approach to q_task (--move-to-task) runs at this fraction of the budget.
APPROACH_SCALE = 0.25

WAITING, APPROACHING, RUNNING, STOPPED = range(4)
STAGES = ("waiting", "approaching", "running", "stopped")


class SafetyStatus(NamedTuple):
    """The fields of the status port, in port order (counts since the start)."""

    stage: float  # WAITING, APPROACHING, RUNNING, STOPPED
    status_messages: float  # distinct IIWA_STATUS messages received
    status_gaps: float  # status periods missed (from the status' own utime)
    commands: float  # IIWA_COMMAND messages published
    limited_steps: float  # 1 kHz steps the limiter changed
    nonfinite: float  # steps whose desired position or torque was not finite
    last_status_time: float  # when the last status arrived (s, this clock)
    stop_time: float  # when the watchdog stopped (s; inf while running)
    silence: float  # the wall-clock time without status that stopped it (s; 0 before)


class SafetyClock(NamedTuple):
    """The watchdog's bookkeeping, a discrete state group in this order."""

    status_utime: float  # the last status' own utime (NaN: none yet)
    status_wall: float  # the wall time (perf_counter) it was handled (inf: none yet)
    start_wall: float  # the wall time of the first tick (NaN: before it)
    ticks: float  # ticks so far (every `every`-th publishes)


class CommandSafety(NamedGroups, LeafSystem):
    """Every `tick` (1 ms): takes the newest IIWA_STATUS (an LcmSubscriberSystem's Python
    message) as the measured state, and moves the joint command one step toward the
    desired position within the joint limits and the velocity and acceleration budget
    (core.command_limits.limit_step, from the last command, not from the measurement);
    every `period` (the driver's status period) publishes it as IIWA_COMMAND on `lcm`,
    with `torque` as the feed-forward if that input is connected (zeros if not finite).

    Stages: waiting (nothing is published before the first status; the first command is
    the measured position; no status within connect_timeout of wall-clock time from the
    first tick stops it, nothing ever published), approaching (with move_to_task, the
    budget scaled by APPROACH_SCALE until the command reaches the desired position),
    running, and stopped:
    no status for STATUS_TIMEOUT_PERIODS periods (or status_timeout s) of wall-clock
    time (the status arrives in real time and is timed when LCM handles it, at the start
    of a step: a late tick of this loop finds the status that came meanwhile, so it
    cannot trip the watchdog) publishes the last command once more
    (hold) and stops for good; the runner ends the simulation and exits with code 3.
    Nothing non-finite is ever published.

    State: named discrete groups, "measured" ([q, v] of the last status), "command" ([q,
    v] of the limited command), "status" (SafetyStatus, the stage with it) and "clock"
    (SafetyClock). The update is unrestricted so that the systems updating at the same
    tick (the command stream's discrete update) see this tick's measurement, as Drake
    applies unrestricted updates before discrete ones. Outside the Context, and never
    read back into it but through the wall clock: `ticks` and `arrivals`, diagnostic logs
    for the timing report ((simulator time, wall time) of each tick; (utime, wall time)
    of each new status), and the wall time LCM last handled a good status (`_handled`,
    set by this system's own LCM callback: a reading of the wall clock, as
    time.perf_counter() is).

    .. pydrake_system::

        name: CommandSafety
        input_ports:
        - lcmt_iiwa_status
        - desired_state
        - torque (with feedforward)
        output_ports:
        - measured_state
        - status

    status has the fields of SafetyStatus; measured_state is [q, v] of the last status
    (q_start, 0 before the first).
    """

    def __init__(
        self,
        arm,
        lcm,
        q_start,
        period: float = 0.005,
        tick: float = 1e-3,
        move_to_task: bool = False,
        feedforward: bool = False,
        channel: str = "IIWA_COMMAND",
        status_channel: str = "IIWA_STATUS",
        status_timeout: float | None = None,
        connect_timeout: float = math.inf,
    ):
        super().__init__()
        # The watchdog's silence (s): STATUS_TIMEOUT_PERIODS status periods unless given
        # (a test that feeds statuses in simulated time, not real time, gives a long one).
        self._timeout = (
            STATUS_TIMEOUT_PERIODS * float(period) if status_timeout is None else status_timeout
        )
        # Waiting for the first status longer than this (s, wall clock, from the first
        # tick) stops the controller before it ever published (driver.connect_timeout).
        self._connect_timeout = float(connect_timeout)
        self._arm, self._lcm, self._channel = arm, lcm, channel
        self._period, self._tick = float(period), float(tick)
        self._every = max(1, round(self._period / self._tick))
        self._move = bool(move_to_task)
        self._limits = (arm.q_lower, arm.q_upper, arm.velocity_limits, arm.acceleration_limits)
        q_start = np.asarray(q_start, float)
        self._status_in = self.DeclareAbstractInputPort(
            "lcmt_iiwa_status", AbstractValue.Make(lcmt_iiwa_status())
        )
        self._desired = self.DeclareVectorInputPort("desired_state", 14)
        self._torque = self.DeclareVectorInputPort("torque", 7) if feedforward else None
        x0 = np.concatenate([q_start, np.zeros(7)])
        initial = {
            "measured": x0,
            "command": x0,
            "status": SafetyStatus(WAITING, 0, 0, 0, 0, 0, -math.inf, math.inf, 0.0),
            "clock": SafetyClock(math.nan, math.inf, math.nan, 0),
        }
        self._groups = {
            name: self.DeclareDiscreteState(BasicVector(np.asarray(x, float)))
            for name, x in initial.items()
        }
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._tick, 0.0, self._update)
        self.DeclareStateOutputPort("measured_state", self._groups["measured"])
        self.DeclareStateOutputPort("status", self._groups["status"])
        self.ticks: list[tuple[float, float]] = []  # (simulator time, wall time)
        # When each status was handled (LCM's handling at the start of a step, before
        # this step's computations): the watchdog's clock.
        self._handled = math.inf
        # Only a status that passes the guard is a sign of life for the watchdog.
        self._status_check = MessageGuard(status_channel, lcmt_iiwa_status)
        lcm.Subscribe(status_channel, self._on_status)
        self.arrivals: list[tuple[int, float]] = []  # (status utime, wall time it was seen)

    def _on_status(self, data) -> None:
        if self._status_check.why_not(data)[0] is not None:
            self._handled = time.perf_counter()

    @property
    def period(self) -> float:
        return self._period

    def _update(self, context, state):
        wall = time.perf_counter()
        t = context.get_time()
        self.ticks.append((t, wall))
        s = SafetyStatus(*self._read(context, "status"))
        c = SafetyClock(*self._read(context, "clock"))
        stage = int(s.stage)
        command = None  # [q, v] when this tick sets it
        msg = self._status_in.Eval(context)
        if msg.num_joints == 7 and msg.utime != c.status_utime:
            q = np.asarray(msg.joint_position_measured, float)
            v = np.asarray(msg.joint_velocity_estimated, float)
            if np.all(np.isfinite(q)) and np.all(np.isfinite(v)):
                if not math.isnan(c.status_utime):
                    gap = round((msg.utime - c.status_utime) * 1e-6 / self._period) - 1
                    s = s._replace(status_gaps=s.status_gaps + max(0, gap))
                c = c._replace(status_utime=msg.utime, status_wall=min(wall, self._handled))
                self._write(state, "measured", np.concatenate([q, v]))
                self.arrivals.append((msg.utime, c.status_wall))
                s = s._replace(status_messages=s.status_messages + 1, last_status_time=t)
                if stage == WAITING:
                    stage = APPROACHING if self._move else RUNNING
                    command = (q.copy(), np.zeros(7))
        if math.isnan(c.start_wall):
            c = c._replace(start_wall=wall)
        if stage == WAITING and wall - c.start_wall > self._connect_timeout:
            # No robot answered: stop before anything was published.
            s = s._replace(stop_time=t, silence=wall - c.start_wall)
            stage = STOPPED
        elif stage in (APPROACHING, RUNNING):
            if command is None:
                x = self._read(context, "command")
                command = (x[:7], x[7:])
            # A status that came while this step computed is handled now (its time
            # taken), so that a stall of this process cannot look like the robot's.
            self._lcm.HandleSubscriptions(0)
            # Wall-clock, from when LCM handled the status: a late tick of this loop (a
            # long computation earlier in the step) finds the status that came meanwhile,
            # so only a robot that stopped reporting trips it.
            silence = time.perf_counter() - max(c.status_wall, self._handled)
            if silence > self._timeout:
                self._publish(t, command[0], None)  # hold the last command
                s = s._replace(commands=s.commands + 1, stop_time=t, silence=silence)
                stage = STOPPED
            else:
                command, stage, published, limited, bad = self._step(
                    context, t, command, stage, int(c.ticks)
                )
                s = s._replace(
                    commands=s.commands + published,
                    limited_steps=s.limited_steps + limited,
                    nonfinite=s.nonfinite + bad,
                )
            self._write(state, "command", np.concatenate(command))
        self._write(state, "status", s._replace(stage=stage))
        self._write(state, "clock", c._replace(ticks=c.ticks + 1))

    def _step(self, context, t, command, stage, ticks):
        """One limited step of the command: (the new [q, v], the stage, published,
        limited, not finite)."""
        target = np.asarray(self._desired.Eval(context)[:7], float)
        bad = not np.all(np.isfinite(target))
        scale = APPROACH_SCALE if stage == APPROACHING else 1.0
        step = limit_step(*command, target, self._tick, *self._limits, scale=scale)
        if stage == APPROACHING and not bad:
            if np.max(np.abs(step.q - target)) < 1e-3 and np.max(np.abs(step.v)) < 0.05:
                stage = RUNNING
        torque = None
        if self._torque is not None:
            torque = np.asarray(self._torque.Eval(context), float)
            if not np.all(np.isfinite(torque)):
                bad, torque = True, np.zeros(7)
        publish = ticks % self._every == 0
        if publish:
            self._publish(t, step.q, torque)
        return (step.q, step.v), stage, publish, step.limited, bad

    def _publish(self, t, q, torque):
        if not np.all(np.isfinite(q)):  # cannot happen (limit_step holds); never sent
            return
        msg = iiwa_command(round(t * 1e6), q, torque)
        self._lcm.Publish(self._channel, msg.encode(), t)
