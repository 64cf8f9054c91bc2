"""TaskPoseSource: the pose the arm should hold or follow, as a 13-vector over time."""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem

from srs_drake.core.pose import POSE_SIZE, pack_pose
from srs_drake.core.task_motion import TaskMotion


class TaskPoseSource(LeafSystem):
    """The task pose of `q_task` moved by piecewise-linear offsets (core.task_motion: rows
    [t, dx, dy, dz, dpsi] shift the tip position and the arm angle), computed from the
    time alone: the simulator's, or with clock_input=True the input port `clock` (the
    experiment's time on the robot side, ExperimentClock).

    .. pydrake_system::

        name: TaskPoseSource
        input_ports:
        - clock (with clock_input)
        output_ports:
        - task_pose
    """

    def __init__(self, arm, q_task, waypoints=(), clock_input=False):
        super().__init__()
        self._motion = TaskMotion.from_configuration(arm, q_task, waypoints)
        self._clock = self.DeclareVectorInputPort("clock", 1) if clock_input else None
        ticket = self._clock.ticket() if clock_input else self.time_ticket()
        self.DeclareVectorOutputPort(
            "task_pose", POSE_SIZE, self._calc, prerequisites_of_calc={ticket}
        )

    @property
    def motion(self) -> TaskMotion:
        return self._motion

    def pose(self, t: float):
        """(p_WT, R_WT, psi) at time t."""
        return self._motion.pose(t)

    def _calc(self, context, output):
        t = context.get_time() if self._clock is None else float(self._clock.Eval(context)[0])
        output.SetFromVector(pack_pose(*self._motion.pose(t)))
