"""QpVelocityDamper: the reactive QP peer (NEO, Haviland and Corke, RA-L 2021, on the
velocity damper of Faverjon and Tournassoud) with exactly the RVG's inputs.

At each tick of `period` it solves, with Drake's MathematicalProgram and OSQP, a QP over
the joint velocities qdot and a task slack delta (6):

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
bound disagree, the acceleration bound holds. If OSQP still fails, the command brakes
toward rest within a_max (counted as infeasible).

Every plant step the command is integrated into the impedance controller's desired
position, velocity and acceleration (the velocity follows qdot within a_max). The
parameters are NEO's published example (d_i 0.3 m, d_s 0.05 m, xi 1) and the joint
damper of its reference implementation (rho_i 0.9 rad, rho_s 0.05 rad, eta 1).
"""

import math
from typing import NamedTuple

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.geometry import closest_point_on_segment
from srs_drake.core.peer_settings import QpParams
from srs_drake.core.pose import POSE_SIZE, pack_pose, unpack_pose
from srs_drake.core.so3 import log_matrix
from srs_drake.systems.callback_timing import timed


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


class DamperQp:
    """The QP of one tick, kept as one MathematicalProgram whose coefficients change."""

    SEGMENTS = (("S", "E", 2, 1), ("E", "W", 4, 2), ("W", "T", 6, 3))  # (a, b, joint, part)

    def __init__(self, plant, arm, tip_frame, params: QpParams, radii, num_points, votg):
        from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

        self.plant, self.arm, self.p = plant, arm, params
        self.ctx = plant.CreateDefaultContext()
        self.tip = tip_frame
        chain = [plant.get_joint(j) for j in plant.GetJointIndices()]
        by_start = {j.position_start(): j for j in chain if j.num_positions() == 1}
        self.bodies = [by_start[i].child_body() for i in arm.position_indices]
        self.radii = radii
        self.k = int(num_points)
        self.v_max = np.asarray(arm.velocity_limits, float)
        self.a_max = (
            np.full(7, float(params.acceleration))
            if params.acceleration > 0.0
            else np.asarray(arm.acceleration_limits, float)
        )
        self.v_tip = (votg.position_v_max, votg.orientation_v_max)
        m = 3 * self.k
        self.n = 13 + m  # qdot (7), the task slack delta (6), the damper slacks sigma (m)
        prog = MathematicalProgram()
        self.x = prog.NewContinuousVariables(self.n, "x")
        self.cost = prog.AddQuadraticCost(np.eye(self.n), np.zeros(self.n), self.x, is_convex=True)
        self.task = prog.AddLinearEqualityConstraint(np.zeros((6, self.n)), np.zeros(6), self.x)
        self.dampers = prog.AddLinearConstraint(
            np.zeros((m, self.n)), np.full(m, -np.inf), np.full(m, np.inf), self.x
        )
        self.box = prog.AddBoundingBoxConstraint(np.full(7, -1.0), np.full(7, 1.0), self.x[:7])
        prog.AddBoundingBoxConstraint(np.zeros(m), np.full(m, np.inf), self.x[13:])
        self.prog = prog
        self.min_distance, self.active, self.relaxed = math.inf, 0, False
        self.solver = OsqpSolver()
        self.options = SolverOptions()
        for name, value in (("eps_abs", 1e-6), ("eps_rel", 1e-6), ("max_iter", 50000)):
            self.options.SetOption(OsqpSolver.id(), name, value)
        self.options.SetOption(OsqpSolver.id(), "polishing", 1)

    def solve(self, q, qdot_prev, task_pose, points, found, v_obstacle=None) -> QpSolution:
        """qdot for the arm at q (previous command qdot_prev) toward task_pose (13), with
        perceived points (k, 3), their flags (k,) and velocities (k, 3) or None."""
        p = self.p
        self.plant.SetPositions(self.ctx, q)
        world = self.plant.world_frame()
        J_tip = self.plant.CalcJacobianSpatialVelocity(
            self.ctx, JacobianWrtVariable.kV, self.tip, np.zeros(3), world, world
        )
        X_tip = self.tip.CalcPoseInWorld(self.ctx)
        p_task, R_task, psi_task = unpack_pose(task_pose)
        w = _clip_norm(
            p.task_gain * log_matrix(R_task @ X_tip.rotation().matrix().T), self.v_tip[1]
        )
        v = _clip_norm(p.task_gain * (p_task - X_tip.translation()), self.v_tip[0])
        Aeq = np.hstack([J_tip, np.eye(6), np.zeros((6, self.n - 13))])
        self.task.evaluator().UpdateCoefficients(Aeq, np.concatenate([w, v]))
        q_ref = self._q_ref(q, p_task, R_task, psi_task)
        qdot_ref = np.clip(p.null_gain * (q_ref - q), -self.v_max, self.v_max)
        m = 3 * self.k
        H = np.diag(
            np.r_[
                np.full(7, p.velocity_cost + p.null_cost),
                np.full(6, p.slack_cost),
                np.full(m, p.damper_slack_cost),
            ]
        )
        g = np.r_[-p.null_cost * qdot_ref, np.zeros(6 + m)]
        self.cost.evaluator().UpdateCoefficients(H, g)
        A, ub, d_min = self._damper_rows(q, points, found, v_obstacle)
        A, ub = np.asarray(A, float).reshape(-1, 7), np.asarray(ub, float)
        A_full, ub_full = np.zeros((m, self.n)), np.full(m, np.inf)
        A_full[: len(ub), :7], ub_full[: len(ub)] = A, ub
        A_full[:, 13:] = -np.eye(m)
        self.dampers.evaluator().UpdateCoefficients(A_full, np.full(m, -np.inf), ub_full)
        lower, upper = self._box(q, qdot_prev)
        self.box.evaluator().set_bounds(lower, upper)
        result = self.solver.Solve(self.prog, None, self.options)
        ok = result.is_success()
        self.relaxed = False
        if ok:
            solution = result.GetSolution(self.x)
            qdot, self.relaxed = solution[:7], bool(m and solution[13:].max() > 1e-6)
        else:  # brake: toward rest within the acceleration bound
            step = self.a_max * p.period
            qdot = qdot_prev - np.clip(qdot_prev, -step, step)
        self.min_distance, self.active = d_min, len(ub)
        return QpSolution(qdot, ok, A, ub, lower, upper)

    def _q_ref(self, q, p_task, R_task, psi_task):
        from pydrake.math import RigidTransform, RotationMatrix

        try:
            X = RigidTransform(RotationMatrix(R_task), p_task)
            q_ref = self.arm.ik_nearest(X, psi_task, q)
        except (ValueError, ArithmeticError):
            return q
        return q_ref if np.all(np.isfinite(q_ref)) else q

    def _damper_rows(self, q, points, found, v_obstacle):
        """(rows (m, 7), bounds (m,), least surface distance) of the active dampers."""
        p = self.p
        pts = self.arm.points(q)
        world = self.plant.world_frame()
        rows, bounds, d_min = [], [], math.inf
        for i in range(self.k):
            if not found[i]:
                continue
            o = np.asarray(points[i], float)
            for a, b, joint, part in self.SEGMENTS:
                c = closest_point_on_segment(pts[a], pts[b], o)
                gap = o - c
                dist = float(np.linalg.norm(gap))
                d = dist - self.radii[part]
                d_min = min(d_min, d)
                if d >= p.influence_distance or dist < 1e-9:
                    continue
                n = gap / dist
                frame = self.bodies[joint].body_frame()
                X_WB = frame.CalcPoseInWorld(self.ctx)
                J_c = self.plant.CalcJacobianTranslationalVelocity(
                    self.ctx, JacobianWrtVariable.kV, frame, X_WB.inverse() @ c, world, world
                )
                bound = (
                    p.damper_gain
                    * (d - p.safety_distance)
                    / (p.influence_distance - p.safety_distance)
                )
                if v_obstacle is not None:
                    bound += float(n @ v_obstacle[i])
                rows.append(n @ J_c[:, list(self.arm.velocity_indices)])
                bounds.append(bound)
        return rows, bounds, d_min

    def _box(self, q, qdot_prev):
        """Velocity limits, joint-position dampers and the acceleration bound on qdot
        (the bound wins where a joint damper asks for more)."""
        p = self.p
        step = self.a_max * p.period
        reach_lo, reach_hi = qdot_prev - step, qdot_prev + step
        lower = np.maximum(-self.v_max, reach_lo)
        upper = np.minimum(self.v_max, reach_hi)
        span = p.joint_influence - p.joint_safety
        to_upper = self.arm.q_upper - q
        to_lower = q - self.arm.q_lower
        near_u = to_upper < p.joint_influence
        near_l = to_lower < p.joint_influence
        upper = np.where(
            near_u, np.minimum(upper, p.joint_gain * (to_upper - p.joint_safety) / span), upper
        )
        lower = np.where(
            near_l, np.maximum(lower, -p.joint_gain * (to_lower - p.joint_safety) / span), lower
        )
        # A damper beyond what the acceleration bound reaches this tick: as close as it can.
        upper = np.clip(upper, reach_lo, reach_hi)
        lower = np.clip(lower, reach_lo, reach_hi)
        lower = np.minimum(lower, upper)
        return lower, upper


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
        plant,
        arm,
        tip_frame,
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
    ):
        super().__init__()
        params.validate()
        self._qp = DamperQp(plant, arm, tip_frame, params, radii, num_points, votg)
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
        self.DeclareVectorOutputPort(
            "desired_state",
            14,
            self._calc_desired,
            {self.discrete_state_ticket(g["q_d"]), self.discrete_state_ticket(g["v_d"])},
        )
        self.DeclareStateOutputPort("desired_acceleration", g["a_d"])
        self.DeclareVectorOutputPort(
            "pose_command", POSE_SIZE, self._calc_pose, {self.discrete_state_ticket(g["q_d"])}
        )
        self.DeclareStateOutputPort("status", g["status"])

    @property
    def qp(self) -> DamperQp:
        return self._qp

    def _calc_desired(self, context, output):
        g = self._groups
        q = context.get_discrete_state(g["q_d"]).value()
        v = context.get_discrete_state(g["v_d"]).value()
        output.SetFromVector(np.concatenate([q, v]))

    def _calc_pose(self, context, output):
        q = context.get_discrete_state(self._groups["q_d"]).value()
        R, p = self._arm.tip_pose_matrix(q)
        try:
            psi = self._arm.arm_angle(q)
        except ArithmeticError:
            psi = 0.0
        output.SetFromVector(pack_pose(p, R, psi))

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
        if not np.all(np.isfinite(x)):
            sol_qdot, ok = np.zeros(7), False
        else:
            sol = self._qp.solve(q, qdot_prev, self._task.Eval(context), points, found, v_o)
            sol_qdot, ok = sol.qdot, sol.ok
        status = QpStatus(*context.get_discrete_state(g["status"]).value())
        state.set_value(g["qdot"], sol_qdot)
        n_dampers = self._qp.active
        state.set_value(
            g["status"],
            [
                status.solves + 1,
                status.infeasible + (not ok),
                n_dampers,
                self._qp.min_distance,
                status.relaxed + self._qp.relaxed,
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


def _clip_norm(v, limit: float):
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v
