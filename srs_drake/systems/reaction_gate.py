"""ReactionGate: the perception process's reaction, or the task pose when it is not live."""

from __future__ import annotations

import logging

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.pose import POSE_SIZE

_log = logging.getLogger("srs_drake")


class ReactionGate(LeafSystem):
    """Passes the reaction that arrives from the perception process (its pose target and
    its obstacle points' found flags) while it is live: a message younger than `timeout`
    whose camera is not stale. Otherwise the pose target is the task pose and no
    obstacle point is found: the arm keeps its task and does not react. One warning line
    when the link dies and one when it returns (the camera's own outages are reported by
    the perception process). With hold_state (the QP peer, whose reaction is a joint
    command: desired_state and desired_acceleration in and out) the fallback is that
    state (the task's configuration at rest), which the command limiter approaches
    within the budget; a live joint command is held to first order between messages
    (q + v age).

    .. pydrake_system::

        name: ReactionGate
        input_ports:
        - task_pose
        - pose_target
        - obstacle_found
        - camera_stale
        - age
        - desired_state (with hold_state)
        - desired_acceleration (with hold_state)
        output_ports:
        - pose_target
        - obstacle_found
        - reacting
        - desired_state (with hold_state)
        - desired_acceleration (with hold_state)

    reacting is 1 while the reaction is passed.
    """

    def __init__(self, num_points: int, timeout: float, poll: float = 1e-3, hold_state=None):
        super().__init__()
        self._timeout = float(timeout)
        self._hold = None if hold_state is None else np.asarray(hold_state, float)
        self._task = self.DeclareVectorInputPort("task_pose", POSE_SIZE)
        self._target = self.DeclareVectorInputPort("pose_target", POSE_SIZE)
        self._found = self.DeclareVectorInputPort("obstacle_found", num_points)
        self._stale = self.DeclareVectorInputPort("camera_stale", 1)
        self._age = self.DeclareVectorInputPort("age", 1)
        # [reacting, link lost (1 after the first message stopped coming)]
        self._flags = self.DeclareDiscreteState(BasicVector([0.0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(poll, 0.0, self._update)
        deps = {self.discrete_state_ticket(self._flags)}
        self.DeclareVectorOutputPort(
            "pose_target",
            POSE_SIZE,
            self._calc_target,
            deps | {self._task.ticket(), self._target.ticket()},
        )
        self.DeclareVectorOutputPort(
            "obstacle_found", num_points, self._calc_found, deps | {self._found.ticket()}
        )
        self.DeclareVectorOutputPort(
            "reacting",
            1,
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._flags).value()[:1]),
            deps,
        )
        if self._hold is not None:  # a peer whose reaction is a joint command (the QP)
            self._x_d = self.DeclareVectorInputPort("desired_state", 14)
            self._a_d = self.DeclareVectorInputPort("desired_acceleration", 7)
            self.DeclareVectorOutputPort(
                "desired_state",
                14,
                self._calc_state,
                deps | {self._x_d.ticket(), self._age.ticket()},
            )
            self.DeclareVectorOutputPort(
                "desired_acceleration", 7, self._calc_acceleration, deps | {self._a_d.ticket()}
            )

    def _update(self, context, discrete_state):
        reacting, lost = context.get_discrete_state(self._flags).value()
        age = float(self._age.Eval(context)[0])
        link = age <= self._timeout
        live = link and self._stale.Eval(context)[0] < 0.5
        if not link and np.isfinite(age) and not lost:
            _log.warning(
                "control: no reaction from the perception process for %.3f s: holding the "
                "task pose, not reacting",
                age,
            )
            lost = 1.0
        elif link and lost:
            _log.warning("control: the perception process is back; reacting")
            lost = 0.0
        discrete_state.get_mutable_vector(self._flags).SetFromVector([float(live), lost])

    def _live(self, context) -> bool:
        return context.get_discrete_state(self._flags)[0] > 0.5

    def _calc_target(self, context, output):
        port = self._target if self._live(context) else self._task
        output.SetFromVector(port.Eval(context))

    def _calc_state(self, context, output):
        if not self._live(context):
            output.SetFromVector(self._hold)
            return
        # A first-order hold between messages: the position moves on with the velocity
        # the message carries, instead of in steps at the message rate.
        x = np.array(self._x_d.Eval(context))
        age = min(float(self._age.Eval(context)[0]), self._timeout)
        x[:7] += x[7:] * max(age, 0.0)
        output.SetFromVector(x)

    def _calc_acceleration(self, context, output):
        live = self._live(context)
        output.SetFromVector(self._a_d.Eval(context) if live else np.zeros(7))

    def _calc_found(self, context, output):
        live = self._live(context)
        output.SetFromVector(self._found.Eval(context) if live else np.zeros(output.size()))
