"""ExperimentClock: the scenario's time, started by the controller's first command."""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from drake import lcmt_iiwa_command
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem


class ClockStatus(NamedTuple):
    """The fields of the clock's status port, in port order."""

    started: float  # 1 once a command has arrived
    start_time: float  # the simulator time of the first command (s; inf before)


class ExperimentClock(LeafSystem):
    """Holds the experiment's clock at 0 until the first IIWA_COMMAND arrives, then runs
    with the simulator's: the robot side publishes its status from the start, but the
    obstacle's path (and the task's) begin when the controller does, so that two
    processes started a second apart run the same experiment. Polls the command input
    every `period` for a command with a new utime.

    With wall_clock=True the experiment's time is the wall-clock time since the first
    command was seen (the camera's process: a camera sees the world at the present
    instant, also when its own simulation falls behind real time; the robot's process
    keeps real time, so the two clocks agree). The wall time the first command was seen
    is discrete state too (the group "wall_start", NaN before); the output reads the wall
    clock against it, as a camera's clock does.

    .. pydrake_system::

        name: ExperimentClock
        input_ports:
        - lcmt_iiwa_command
        output_ports:
        - experiment_time
        - status
    """

    def __init__(self, period: float = 1e-3, wall_clock: bool = False):
        super().__init__()
        self._wall = bool(wall_clock)
        self._msg = self.DeclareAbstractInputPort(
            "lcmt_iiwa_command", AbstractValue.Make(lcmt_iiwa_command())
        )
        self._status = self.DeclareDiscreteState(BasicVector([0.0, np.inf]))
        self._last_utime = self.DeclareDiscreteState(BasicVector([-1.0]))
        self._wall_start = self.DeclareDiscreteState(BasicVector([np.nan]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "experiment_time",
            1,
            self._calc_time,
            {
                self.time_ticket(),
                self.discrete_state_ticket(self._status),
                self.discrete_state_ticket(self._wall_start),
            },
        )
        self.DeclareStateOutputPort("status", self._status)

    def _update(self, context, discrete_state):
        msg = self._msg.Eval(context)
        last = context.get_discrete_state(self._last_utime).value()[0]
        if msg.num_joints == 0 or msg.utime == last:
            return
        started, start = context.get_discrete_state(self._status).value()
        if not started:
            started, start = 1.0, context.get_time()
            if self._wall:
                discrete_state.get_mutable_vector(self._wall_start).SetFromVector(
                    [time.monotonic()]
                )
        discrete_state.get_mutable_vector(self._status).SetFromVector([started, start])
        discrete_state.get_mutable_vector(self._last_utime).SetFromVector([msg.utime])

    def _calc_time(self, context, output):
        start = context.get_discrete_state(self._status).value()[1]
        if self._wall:
            wall_start = context.get_discrete_state(self._wall_start).value()[0]
            now = 0.0 if np.isnan(wall_start) else time.monotonic() - wall_start
            output.SetFromVector([now if start < float("inf") else 0.0])
            return
        output.SetFromVector([max(0.0, context.get_time() - start)])

    def start_time(self, context) -> float:
        return float(context.get_discrete_state(self._status).value()[1])

    def started(self, context) -> bool:
        """Whether the first command has come (the experiment running)."""
        return bool(context.get_discrete_state(self._status).value()[0])
