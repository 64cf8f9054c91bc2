"""TaskPoseSource: the pose the arm should hold or follow, as a 13-vector over time."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from srs_drake.core.pose import POSE_SIZE, pack_pose


class TaskPoseSource(LeafSystem):
    """The task pose of `q_task` moved by piecewise-linear offsets: rows [t, dx, dy, dz,
    dpsi] (s, m, rad) shift the tip position (world frame) and the arm angle; the tool
    orientation stays the task's. Before the first row and after the last the offsets
    are held; no rows: the constant task pose. Computed from the time alone.

    .. pydrake_system::

        name: TaskPoseSource
        output_ports:
        - task_pose
    """

    def __init__(self, arm, q_task, waypoints=()):
        super().__init__()
        q_task = np.asarray(q_task, float)
        R, p = arm.tip_pose_matrix(q_task)
        self._p, self._R, self._psi = p, R, arm.arm_angle(q_task)
        rows = np.asarray(waypoints, float).reshape(-1, 5) if len(waypoints) else np.zeros((0, 5))
        if rows.shape[0] and np.any(np.diff(rows[:, 0]) <= 0.0):
            raise ValueError("TaskPoseSource: waypoint times must increase")
        self._rows = rows
        self.DeclareVectorOutputPort(
            "task_pose", POSE_SIZE, self._calc, prerequisites_of_calc={self.time_ticket()}
        )

    def offset(self, t: float) -> np.ndarray:
        """[dx, dy, dz, dpsi] at time t."""
        if not self._rows.shape[0]:
            return np.zeros(4)
        return np.array([np.interp(t, self._rows[:, 0], self._rows[:, i]) for i in range(1, 5)])

    def pose(self, t: float):
        """(p_WT, R_WT, psi) at time t."""
        d = self.offset(t)
        return self._p + d[:3], self._R, self._psi + d[3]

    def _calc(self, context, output):
        output.SetFromVector(pack_pose(*self.pose(context.get_time())))
