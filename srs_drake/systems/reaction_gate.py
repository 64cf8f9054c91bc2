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
    obstacle point is found: the arm keeps its task and does not react (a method that
    commands the joints itself, run in the command process on the gated points, then
    sees no obstacle and follows the task). One warning line when the link dies and one
    when it returns (the camera's own outages are reported by the perception process).

    .. pydrake_system::

        name: ReactionGate
        input_ports:
        - task_pose
        - pose_target
        - obstacle_found
        - camera_stale
        - age
        output_ports:
        - pose_target
        - obstacle_found
        - reacting

    reacting is 1 while the reaction is passed.
    """

    def __init__(self, num_points: int, timeout: float, poll: float = 1e-3):
        super().__init__()
        self._timeout = float(timeout)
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

    def _calc_found(self, context, output):
        live = self._live(context)
        output.SetFromVector(self._found.Eval(context) if live else np.zeros(output.size()))
