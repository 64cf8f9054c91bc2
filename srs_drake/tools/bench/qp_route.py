"""The QP peer's tick by today's general route (MathematicalProgram, OSQP, pydrake rows),
the reference the compiled route is measured and checked against."""

import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from srs_drake.core.damper_qp import qp_budget
from srs_drake.core.geometry import closest_point_on_segment
from srs_drake.core.peer_settings import QpParams
from srs_drake.core.pose import unpack_pose
from srs_drake.core.so3 import log_matrix
from srs_drake.systems.qp_controller import QpSolution, clip_norm, damper_box, task_configuration


class MathematicalProgramDamperQp:
    """The QP of one tick as the QP peer first solved it: one MathematicalProgram whose
    coefficients change, OSQP, and the rows from a pydrake pose and Jacobian call per
    damper row. Kept as the reference route: `srs-drake bench --section qp` times it
    beside systems.qp_controller.DamperQp on the same states, and the tests hold the two
    to the same qdot."""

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
        self.v_max, self.a_max = qp_budget(arm, params)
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
        w = clip_norm(p.task_gain * log_matrix(R_task @ X_tip.rotation().matrix().T), self.v_tip[1])
        v = clip_norm(p.task_gain * (p_task - X_tip.translation()), self.v_tip[0])
        Aeq = np.hstack([J_tip, np.eye(6), np.zeros((6, self.n - 13))])
        self.task.evaluator().UpdateCoefficients(Aeq, np.concatenate([w, v]))
        q_ref = task_configuration(self.arm, q, p_task, R_task, psi_task)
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
        lower, upper = damper_box(self.arm, p, self.a_max, self.v_max, q, qdot_prev)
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
        return QpSolution(qdot, ok, A, ub, lower, upper, d_min, self.relaxed)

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
