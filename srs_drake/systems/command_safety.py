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
from pydrake.systems.framework import LeafSystem

from srs_drake.core.command_limits import limit_step
from srs_drake.plant.lcm_guard import MessageGuard
from srs_drake.plant.lcm_messages import iiwa_command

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


class CommandSafety(LeafSystem):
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
    Nothing non-finite is ever published. Wall-clock times of the ticks are kept in
    `ticks` for the timing report.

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
        initial = {
            "stage": WAITING,
            "x": np.concatenate([q_start, np.zeros(7)]),
            "status_utime": None,
            "q": q_start.copy(),
            "v": np.zeros(7),
            "ticks": 0,
            "s": SafetyStatus(WAITING, 0, 0, 0, 0, 0, -math.inf, math.inf, 0.0),
            "status_wall": math.inf,
            "start_wall": None,
        }
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._tick, 0.0, self._update)
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("measured_state", 14, self._calc_measured, deps)
        self.DeclareVectorOutputPort("status", len(SafetyStatus._fields), self._calc_status, deps)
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
        x = dict(context.get_abstract_state(int(self._state)).get_value())
        s = x["s"]
        msg = self._status_in.Eval(context)
        if msg.num_joints == 7 and msg.utime != x["status_utime"]:
            q = np.asarray(msg.joint_position_measured, float)
            v = np.asarray(msg.joint_velocity_estimated, float)
            if np.all(np.isfinite(q)) and np.all(np.isfinite(v)):
                if x["status_utime"] is not None:
                    gap = round((msg.utime - x["status_utime"]) * 1e-6 / self._period) - 1
                    s = s._replace(status_gaps=s.status_gaps + max(0, gap))
                x["status_utime"], x["x"] = msg.utime, np.concatenate([q, v])
                x["status_wall"] = min(wall, self._handled)
                self.arrivals.append((msg.utime, x["status_wall"]))
                s = s._replace(status_messages=s.status_messages + 1, last_status_time=t)
                if x["stage"] == WAITING:
                    x["stage"] = APPROACHING if self._move else RUNNING
                    x["q"], x["v"] = q.copy(), np.zeros(7)
        if x["start_wall"] is None:
            x["start_wall"] = wall
        stage = x["stage"]
        if stage == WAITING and wall - x["start_wall"] > self._connect_timeout:
            # No robot answered: stop before anything was published.
            s = s._replace(stop_time=t, silence=wall - x["start_wall"])
            x["stage"] = STOPPED
        elif stage in (APPROACHING, RUNNING):
            # A status that came while this step computed is handled now (its time
            # taken), so that a stall of this process cannot look like the robot's.
            self._lcm.HandleSubscriptions(0)
            # Wall-clock, from when LCM handled the status: a late tick of this loop (a
            # long computation earlier in the step) finds the status that came meanwhile,
            # so only a robot that stopped reporting trips it.
            silence = time.perf_counter() - max(x["status_wall"], self._handled)
            if silence > self._timeout:
                self._publish(t, x["q"], None)  # hold the last command
                s = s._replace(commands=s.commands + 1, stop_time=t, silence=silence)
                x["stage"] = STOPPED
            else:
                published, limited, bad = self._step(context, t, x, stage)
                s = s._replace(
                    commands=s.commands + published,
                    limited_steps=s.limited_steps + limited,
                    nonfinite=s.nonfinite + bad,
                )
        x["s"] = s._replace(stage=x["stage"])
        x["ticks"] += 1
        state.get_mutable_abstract_state(int(self._state)).set_value(x)

    def _step(self, context, t, x, stage) -> tuple[bool, bool, bool]:
        """One limited step of the command (x updated); (published, limited, not finite)."""
        target = np.asarray(self._desired.Eval(context)[:7], float)
        bad = not np.all(np.isfinite(target))
        scale = APPROACH_SCALE if stage == APPROACHING else 1.0
        step = limit_step(x["q"], x["v"], target, self._tick, *self._limits, scale=scale)
        x["q"], x["v"] = step.q, step.v
        if stage == APPROACHING and not bad:
            if np.max(np.abs(step.q - target)) < 1e-3 and np.max(np.abs(step.v)) < 0.05:
                x["stage"] = RUNNING
        torque = None
        if self._torque is not None:
            torque = np.asarray(self._torque.Eval(context), float)
            if not np.all(np.isfinite(torque)):
                bad, torque = True, np.zeros(7)
        publish = x["ticks"] % self._every == 0
        if publish:
            self._publish(t, step.q, torque)
        return publish, step.limited, bad

    def _publish(self, t, q, torque):
        if not np.all(np.isfinite(q)):  # cannot happen (limit_step holds); never sent
            return
        msg = iiwa_command(round(t * 1e6), q, torque)
        self._lcm.Publish(self._channel, msg.encode(), t)

    def _calc_measured(self, context, output):
        output.SetFromVector(context.get_abstract_state(int(self._state)).get_value()["x"])

    def _calc_status(self, context, output):
        output.SetFromVector(list(context.get_abstract_state(int(self._state)).get_value()["s"]))
