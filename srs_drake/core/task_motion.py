"""The task the arm follows: the tip pose and arm angle of a configuration, moved by
piecewise-linear offsets over time (pure numpy)."""

from __future__ import annotations

import numpy as np

__all__ = ["TaskMotion"]


class TaskMotion:
    """The task pose (p_WT, R_WT, psi) moved by rows [t, dx, dy, dz, dpsi] (s, m, rad):
    the offsets shift the tip position (world frame) and the arm angle; the tool
    orientation stays the task's. Before the first row and after the last the offsets are
    held; no rows: the constant task pose."""

    def __init__(self, p_WT, R_WT, psi: float, waypoints=()):
        self.p_WT, self.R_WT, self.psi = np.asarray(p_WT, float), np.asarray(R_WT, float), psi
        rows = np.asarray(waypoints, float).reshape(-1, 5) if len(waypoints) else np.zeros((0, 5))
        if rows.shape[0] and np.any(np.diff(rows[:, 0]) <= 0.0):
            raise ValueError("task waypoint times must increase")
        self.rows = rows

    @classmethod
    def from_configuration(cls, arm, q_task, waypoints=()) -> TaskMotion:
        """The task of holding (or following, with waypoints) the pose of q_task."""
        q_task = np.asarray(q_task, float)
        R, p = arm.tip_pose_matrix(q_task)
        return cls(p, R, arm.arm_angle(q_task), waypoints)

    def offset(self, t: float) -> np.ndarray:
        """[dx, dy, dz, dpsi] at time t."""
        if not self.rows.shape[0]:
            return np.zeros(4)
        return np.array([np.interp(t, self.rows[:, 0], self.rows[:, i]) for i in range(1, 5)])

    def pose(self, t: float):
        """(p_WT, R_WT, psi) at time t."""
        d = self.offset(t)
        return self.p_WT + d[:3], self.R_WT, self.psi + d[3]
