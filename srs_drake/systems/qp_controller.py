"""QpVelocityDamper: the reactive QP peer (NEO, Haviland and Corke, RA-L 2021, on the
velocity damper of Faverjon and Tournassoud) with exactly the RVG's inputs.

At each tick of `period` it solves a QP over the joint velocities qdot and a task slack
delta (6), the rows from the arm's own kinematics and the QP by DAQP (core.damper_qp):

    min  1/2 lambda |qdot|^2 + 1/2 mu |qdot - qdot_ref|^2 + 1/2 w |delta|^2
         + 1/2 w_s |sigma|^2
    s.t. J(q) qdot + delta = nu                       (the tip twist toward the task pose)
         n^T J_c(q) qdot - sigma_j <= xi (d - d_s) / (d_i - d_s) [+ n^T v_o],  sigma >= 0
                                                      per segment and point (row j)
         joint dampers, |qdot| <= v_max, |qdot - qdot_prev| <= a_max period

nu is a proportional twist toward the task pose (saturated at the vOTG's tip speeds);
qdot_ref = k_null (q_ref - q) pulls the redundancy (the arm angle) back to the task's,
q_ref the analytic IK of the task pose at the task's arm angle. A damper row exists for
each arm segment (S-E, E-W, W-T) and perceived obstacle point whose distance d to the
segment's surface (its capsule radius from the arm's collision geometry) is below the
influence distance d_i: n is the unit vector from the segment's closest point c to the
obstacle point, J_c the translational Jacobian of c on its link. With `obstacle_velocity`
(method qp-vel) the perceived point's velocity v_o, differenced between camera frames,
moves each bound by n^T v_o. Joint dampers: qdot_i <= eta (q_max - q - rho_s) / (rho_i -
rho_s) within rho_i of a limit (and likewise below). The obstacle dampers carry a slack
sigma of large weight w_s: when they cannot all hold within the velocity and acceleration
bounds, they yield by the least they must (the command keeps pushing away as hard as the
arm can) instead of the QP being infeasible. a_max is the arm's acceleration budget (its
acceleration limits, or QpParams.acceleration); where a joint damper and the acceleration
bound disagree, the acceleration bound holds. If the solver still fails, the command brakes
toward rest within a_max (counted as infeasible).

Every plant step the command is integrated into the impedance controller's desired
position, velocity and acceleration (the velocity follows qdot within a_max). The
parameters are NEO's published example (d_i 0.3 m, d_s 0.05 m, xi 1) and the joint
damper of its reference implementation (rho_i 0.9 rad, rho_s 0.05 rad, eta 1).
"""

import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.damper_qp import (
    DaqpDamperQp,
    joint_box,
    qp_budget,
    tick_constants,
    tick_rows,
)
from srs_drake.core.known_world import world_array, world_pairs
from srs_drake.core.peer_settings import QpParams
from srs_drake.core.pose import POSE_SIZE, unpack_pose
from srs_drake.core.srs_fk import branch_flags
from srs_drake.systems.callback_timing import timed
from srs_drake.systems.joint_command_ports import declare_joint_command_outputs


class QpStatus(NamedTuple):
    """The fields of the QP system's status port, in port order."""

    solves: float
    infeasible: float  # solves that failed: the command braked
    dampers: float  # active obstacle damper rows in the last solve
    min_distance: float  # least perceived surface distance in the last solve (m; inf: none)
    relaxed: float  # solves in which the obstacle dampers had to yield (their slack > 0)


class QpSolution(NamedTuple):
    qdot: np.ndarray
    ok: bool
    A: np.ndarray  # damper rows (m, 7) and their bounds ub (m,)
    ub: np.ndarray
    lower: np.ndarray  # the qdot box of this solve
    upper: np.ndarray
    min_distance: float = math.inf  # least perceived surface distance (m)
    relaxed: bool = False  # whether the obstacle dampers had to yield


class DamperQp:
    """The QP of one tick (module docstring): the tip's Jacobian and the damper rows from
    the arm's own kinematics (core.damper_qp, compiled), solved by DAQP in a persistent,
    warm-started workspace. For an arm that is only nearly S-R-S the rows are those of
    the S-R-S model fitted to its axes, as its representative points already are."""

    def __init__(self, arm, params: QpParams, radii, num_points, votg, boxes=()):
        self.arm, self.p = arm, params
        self.radii = np.asarray(radii, float)
        self.k = int(num_points)
        # The known world: the scene's floor (z = 0), the base column, the declared boxes.
        self._world = world_array(0.0, boxes)
        self.v_max, self.a_max = qp_budget(arm, params)
        self.v_tip = (votg.position_v_max, votg.orientation_v_max)
        self._constants = tick_constants(
            arm, self.radii, self.v_max, self.a_max, params, self.v_tip, params.null_cost
        )
        self._qp = DaqpDamperQp(
            self.k,
            params.velocity_cost,
            params.null_cost,
            params.slack_cost,
            params.damper_slack_cost,
            world_pairs(self._world),
        )
        self._no_velocity = np.zeros((self.k, 3))
        # A cache, not state: the task's configuration (the IK of the task pose on the
        # arm's current branch) for the last (task pose, branch); it is a function of
        # them alone (one solution per branch and arm angle).
        self._q_ref_cache = (None, None)

    def _task_configuration(self, q, task_pose):
        key = (task_pose.tobytes(), branch_flags(self.arm, q))
        if self._q_ref_cache[0] == key:
            return self._q_ref_cache[1]
        p_task, R_task, psi_task = unpack_pose(task_pose)
        q_ref = task_configuration(self.arm, q, p_task, R_task, psi_task)
        if q_ref is not q and not self.arm.any_shift:  # solved, and q played no part
            self._q_ref_cache = (key, q_ref)
        return q_ref

    def solve(self, q, qdot_prev, task_pose, points, found, v_obstacle=None) -> QpSolution:
        """qdot for the arm at q (previous command qdot_prev) toward task_pose (13), with
        perceived points (k, 3), their flags (k,) and velocities (k, 3) or None."""
        q = np.asarray(q, float)
        task_pose = np.asarray(task_pose, float)
        q_ref = self._task_configuration(q, task_pose)
        use_velocity = v_obstacle is not None
        rows, ub, count, d_min, lower, upper = tick_rows(
            q,
            np.asarray(qdot_prev, float),
            task_pose,
            q_ref,
            np.asarray(points, float).reshape(self.k, 3),
            np.asarray(found, bool),
            np.asarray(v_obstacle, float) if use_velocity else self._no_velocity,
            use_velocity,
            self._constants,
            self._world,
            self.p.known_world,
            *self._qp.problem,
        )
        qdot, sigma, ok = self._qp.solve()
        relaxed = bool(ok and count and sigma[:count].max() > 1e-6)
        if not ok:  # brake: toward rest within the acceleration bound
            step = self.a_max * self.p.period
            qdot = qdot_prev - np.clip(qdot_prev, -step, step)
        return QpSolution(qdot, ok, rows[:count], ub[:count], lower, upper, d_min, relaxed)


def task_configuration(arm, q, p_task, R_task, psi_task):
    """The analytic IK of the task pose at the task's arm angle nearest q (q if none)."""
    from pydrake.math import RigidTransform, RotationMatrix

    try:
        q_ref = arm.ik_nearest(RigidTransform(RotationMatrix(R_task), p_task), psi_task, q)
    except (ValueError, ArithmeticError):
        return q
    return q_ref if np.all(np.isfinite(q_ref)) else q  # q itself when there is none


def damper_box(arm, p: QpParams, a_max, v_max, q, qdot_prev):
    """The qdot box of one tick (core.damper_qp.joint_box): (lower, upper)."""
    return joint_box(
        np.asarray(q, float),
        np.asarray(qdot_prev, float),
        arm.q_lower,
        arm.q_upper,
        v_max,
        a_max,
        p.period,
        p.joint_influence,
        p.joint_safety,
        p.joint_gain,
    )


class QpVelocityDamper(LeafSystem):
    """The QP peer as a system: a QP at `period`, integrated every plant step into the
    impedance controller's commands (module docstring).

    .. pydrake_system::

        name: QpVelocityDamper
        input_ports:
        - arm_state
        - task_pose
        - obstacle_points
        - obstacle_found
        output_ports:
        - desired_state
        - desired_acceleration
        - pose_command
        - status

    arm_state [q, v] (14); obstacle_points 3 k and obstacle_found k (the extractor's);
    desired_state [q_d, v_d], desired_acceleration a_d; pose_command the tip pose and arm
    angle of q_d (13); status the fields of QpStatus. With obstacle_velocity, each
    perceived point's velocity comes from the shared front end's ObstacleTracker (tracked:
    an obstacle_velocity input), or is differenced between camera frames (frame_period)
    and low-pass filtered.
    """

    def __init__(
        self,
        arm,
        q0,
        params: QpParams,
        *,
        radii,
        num_points: int,
        votg,
        time_step: float,
        frame_period: float,
        obstacle_velocity: bool = False,
        front_end=None,
        tracked: bool = False,
        boxes=(),
    ):
        super().__init__()
        params.validate()
        self._qp = DamperQp(arm, params, radii, num_points, votg, boxes)
        self._arm, self._p, self._h = arm, params, float(time_step)
        self._k, self._use_velocity = int(num_points), bool(obstacle_velocity)
        self._frame_period = float(frame_period)
        self._velocity_filter = front_end.velocity_filter if front_end is not None else 0.5
        self._tracked = bool(tracked)
        k, q0 = self._k, np.asarray(q0, float)
        self._groups = {
            "q_d": self.DeclareDiscreteState(BasicVector(q0.copy())),
            "v_d": self.DeclareDiscreteState(BasicVector(np.zeros(7))),
            "a_d": self.DeclareDiscreteState(BasicVector(np.zeros(7))),
            "qdot": self.DeclareDiscreteState(BasicVector(np.zeros(7))),
            "seen": self.DeclareDiscreteState(BasicVector(np.zeros(4 * k))),  # last p, found
            "v_o": self.DeclareDiscreteState(BasicVector(np.zeros(3 * k))),
            "status": self.DeclareDiscreteState(BasicVector([0.0, 0.0, 0.0, np.inf, 0.0])),
        }
        self._state = self.DeclareVectorInputPort("arm_state", 14)
        self._task = self.DeclareVectorInputPort("task_pose", POSE_SIZE)
        self._points = self.DeclareVectorInputPort("obstacle_points", 3 * k)
        self._found = self.DeclareVectorInputPort("obstacle_found", k)
        if self._tracked:  # the shared front end's ObstacleTracker: its velocities
            self._tracked_velocity = self.DeclareVectorInputPort("obstacle_velocity", 3 * k)
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._solve)
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._integrate)
        g = self._groups
        declare_joint_command_outputs(self, arm, g)
        self.DeclareStateOutputPort("status", g["status"])

    @property
    def qp(self) -> DamperQp:
        return self._qp

    @timed
    def _solve(self, context, state):
        g, k = self._groups, self._k
        x = np.asarray(self._state.Eval(context))
        q = x[:7]
        qdot_prev = context.get_discrete_state(g["qdot"]).value().copy()
        points = np.asarray(self._points.Eval(context)).reshape(k, 3)
        found = np.asarray(self._found.Eval(context)) > 0.5
        v_o = None
        if self._use_velocity and self._tracked:
            v_o = np.asarray(self._tracked_velocity.Eval(context)).reshape(self._k, 3)
        elif self._use_velocity:
            v_o = self._velocity(context, state, points, found)
        sol = None
        if not np.all(np.isfinite(x)):
            sol_qdot, ok = np.zeros(7), False
        else:
            sol = self._qp.solve(q, qdot_prev, self._task.Eval(context), points, found, v_o)
            sol_qdot, ok = sol.qdot, sol.ok
        status = QpStatus(*context.get_discrete_state(g["status"]).value())
        state.set_value(g["qdot"], sol_qdot)
        state.set_value(
            g["status"],
            [
                status.solves + 1,
                status.infeasible + (not ok),
                len(sol.ub) if sol is not None else 0,
                sol.min_distance if sol is not None else math.inf,
                status.relaxed + (sol is not None and sol.relaxed),
            ],
        )

    def _velocity(self, context, state, points, found):
        """Each perceived point's velocity, differenced between camera frames."""
        g, k = self._groups, self._k
        seen = context.get_discrete_state(g["seen"]).value().copy()
        v_o = context.get_discrete_state(g["v_o"]).value().reshape(k, 3).copy()
        last, was = seen[: 3 * k].reshape(k, 3), seen[3 * k :] > 0.5
        for i in range(k):
            moved = not np.array_equal(points[i], last[i])
            if found[i] and was[i] and moved:
                estimate = (points[i] - last[i]) / self._frame_period
                a = self._velocity_filter
                v_o[i] = (1.0 - a) * v_o[i] + a * estimate
            elif not found[i]:
                v_o[i] = 0.0
        changed = found & ~np.all(points == last, axis=1) | (found != was)
        last = np.where(changed[:, None], points, last)
        state.set_value(g["seen"], np.concatenate([last.ravel(), found.astype(float)]))
        state.set_value(g["v_o"], v_o.ravel())
        return v_o

    def _integrate(self, context, state):
        """The command velocity followed within a_max, integrated into q_d."""
        g, h = self._groups, self._h
        q_d = context.get_discrete_state(g["q_d"]).value()
        v_d = context.get_discrete_state(g["v_d"]).value()
        target = context.get_discrete_state(g["qdot"]).value()
        a_max = self._qp.a_max
        a = np.clip((target - v_d) / h, -a_max, a_max)
        v_next = v_d + a * h
        state.set_value(g["a_d"], a)
        state.set_value(g["v_d"], v_next)
        state.set_value(g["q_d"], q_d + v_next * h)


def clip_norm(v, limit: float):
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v
