"""The trajectory search of one draw from one start state: Drake's
KinematicTrajectoryOptimization solved by SNOPT from several first guesses.

Kept apart from the verdict because it is the one part a test replaces (draw_verdict takes
a Planner class) and the one whose numbers decide what "avoidable" can mean: a clamped
cubic B-spline of fixed duration from the state at t0 to rest, the budget's velocity and
acceleration bounds on the derivatives' control points (so they hold everywhere), and one
clearance constraint per sample time and collision shape (a minimum over shapes is not
smooth), with a margin for the motion between samples. Only the (sample, shape) pairs near
the current solution are constrained; a solution that violates a pair left out is solved
again with it (an active set).
"""

from __future__ import annotations

import math

import numpy as np

from srs_drake.tools.campaign.oracle.draw import Draw
from srs_drake.tools.campaign.oracle.schema import OracleSettings

# Tried in this order; the wide arm-angle swings last (they matter where the others fail).
GUESSES = ("clear", "normal", "psi+", "psi-", "retreat", "psi+2", "psi-2")
# The arm-angle swing of each psi guess (rad).
PSI_SWINGS = {"psi+": 1.0, "psi-": -1.0, "psi+2": 2.0, "psi-2": -2.0}


class Planner:
    """The trajectory search of one draw from one start state."""

    def __init__(self, draw: Draw, settings: OracleSettings):
        self.d, self.s = draw, settings
        arm = draw.arm
        self.v_max = settings.budget * arm.velocity_limits
        self.a_max = settings.budget * arm.acceleration_limits
        self.lo = arm.q_lower + settings.limit_margin
        self.hi = arm.q_upper - settings.limit_margin
        g = draw.geometry
        self.moving = np.array([m >= 1 for m, _, _ in g.shapes])
        self.floor_shapes = sum(m >= 2 for m, _, _ in g.shapes)
        if draw.boxes:
            from srs_drake.plant.arm_geometry import LinkCapsules

            self._capsules = LinkCapsules(g)
        # The columns of values(): (sphere, shape) pairs, sphere by sphere; then the floor
        # shapes; then (box, shape) pairs.
        moving = np.flatnonzero(self.moving)
        self._pairs = [(j, int(k)) for j in range(len(draw.radii)) for k in moving]
        self._floors = [k for k, (m, _, _) in enumerate(g.shapes) if m >= 2]
        n = len(self._pairs)
        self.floor_columns = slice(n, n + len(self._floors))
        self.n_columns = n + len(self._floors) + len(draw.boxes) * len(moving)

    # --- what is constrained ---------------------------------------------------------
    def values(self, Q: np.ndarray, C: np.ndarray, margins: np.ndarray, need=None) -> np.ndarray:
        """(N, spheres x moving shapes + floor shapes + boxes x moving shapes): clearance
        minus the margin at each sample (configuration Q[n], the obstacle's covering
        spheres' centres C[n] (S, 3)); floor heights minus the floor margin; each shape's
        covering capsule's distance to each declared box minus the floor margin. With
        `need` (N, columns) only the entries it marks are measured (the rest are inf):
        each entry is the same arithmetic either way."""
        return self._evaluate(Q, C, margins, need, False)[0]

    def jacobian(self, Q, C, margins, need=None, h: float = 1e-6):
        """(values (N, m), d values / dq (N, m, 7)), only the entries `need` marks. The
        obstacle's and the floor's rows exactly (ArmGeometry.shape_clearance_jacobian,
        arm_contact.shape_height_jacobian: the closest or lowest point's motion under
        each joint), the boxes' by central differences (step h)."""
        return self._evaluate(Q, C, margins, need, True, h)

    def _evaluate(self, Q, C, margins, need, gradient: bool, h: float = 1e-6):
        from srs_drake.plant.arm_contact import shape_height, shape_height_jacobian

        g, radii = self.d.geometry, self.d.radii
        N = Q.shape[0]
        T = g.joint_transforms(Q)
        screws = g.joint_screws(T) if gradient else None
        C = C.reshape(N, len(radii), 3)
        f = np.full((N, self.n_columns), np.inf)
        J = np.zeros((N, self.n_columns, 7)) if gradient else None
        every = np.arange(N)

        def rows(col):
            return every if need is None else np.flatnonzero(need[:, col])

        for col, (j, k) in enumerate(self._pairs):
            r = rows(col)
            if not r.size:
                continue
            if gradient:
                sub = (screws[0][r], screws[1][r])
                d, J[r, col] = g.shape_clearance_jacobian(k, T[r], C[r, j], float(radii[j]), sub)
            else:
                d = g.shape_clearance(k, T[r], C[r, j], float(radii[j]))
            f[r, col] = d - margins[r]
        for i, k in enumerate(self._floors):
            col = self.floor_columns.start + i
            r = rows(col)
            if not r.size:
                continue
            if gradient:
                z, J[r, col] = shape_height_jacobian(
                    g.shapes[k], T[r], (screws[0][r], screws[1][r])
                )
            else:
                z = shape_height(g.shapes[k], T[r])
            f[r, col] = z - self.s.floor_margin
        boxes = self.floor_columns.stop
        if self.d.boxes and (need is None or need[:, boxes:].any()):
            f[:, boxes:] = np.hstack(self._box_values(T))
            if gradient:
                steps = np.vstack([h * np.eye(7), -h * np.eye(7)])  # (14, 7)
                Qs = (Q[None, :, :] + steps[:, None, :]).reshape(-1, 7)
                fb = np.hstack(self._box_values(g.joint_transforms(Qs))).reshape(14, N, -1)
                J[:, boxes:] = np.moveaxis((fb[:7] - fb[7:]) / (2 * h), 0, -1)
        return f, J

    def _box_values(self, T) -> list:
        """Per declared box, (N, moving shapes): each shape's covering capsule's distance
        to the box (core.known_world's exact segment-box distance) minus the floor
        margin; conservative, as the capsule covers the shape."""
        if not self.d.boxes:
            return []
        from srs_drake.core.known_world import segments_box

        caps = self._capsules
        X = T[:, caps.moved_by]  # (N, shapes, 4, 4)
        a = np.einsum("nkij,kj->nki", X[:, :, :3, :3], caps.a0) + X[:, :, :3, 3]
        b = np.einsum("nkij,kj->nki", X[:, :, :3, :3], caps.b0) + X[:, :, :3, 3]
        out = []
        for box in self.d.boxes:
            R, c = box.rotation(), np.asarray(box.position, float)
            h = 0.5 * np.asarray(box.size, float)
            d = segments_box(a.reshape(-1, 3), b.reshape(-1, 3), R, c, h).reshape(a.shape[:2])
            out.append((d - caps.r - self.s.floor_margin)[:, self.moving])
        return out

    def samples(self, t0: float):
        """Sample times, their centres and margins over the spline, the held end's
        obstacle positions, and the spline's end time."""
        s, d = self.s, self.d
        t_end = min(d.duration, max(d.t_arrive + s.after_arrival, t0 + s.min_horizon))
        # Samples every sample_period, or as far apart as the obstacle moves 1.5 cm in, up
        # to twice that (slow obstacles: fewer samples, the margin grows with the gap).
        dt = min(2 * s.sample_period, max(s.sample_period, 0.015 / d.speed))
        n = max(2, int(math.ceil((t_end - t0) / dt)))
        times = t0 + (t_end - t0) * np.arange(1, n + 1) / n
        C = d.centers(times)  # (K, S, 3)
        speed = np.linalg.norm(d.centers(times + 1e-3) - C, axis=2).max(axis=1) / 1e-3
        margins = s.margin + 0.5 * (t_end - t0) / n * (speed + s.arm_point_speed)
        # After the spline: every position the obstacle passes, 1 cm apart (its fastest
        # sphere's).
        path = d.centers(np.linspace(t_end, d.duration, 200))
        moved = np.linalg.norm(np.diff(path, axis=0), axis=2).max(axis=1)
        step = np.r_[0.0, np.cumsum(moved)]
        keep = np.unique(np.searchsorted(step, np.arange(0.0, step[-1] + 1e-9, 0.01)))
        hold = path[np.minimum(keep, len(path) - 1)]
        return times, C.reshape(len(times), -1), margins, hold.reshape(len(hold), -1), t_end

    # --- first guesses ---------------------------------------------------------------
    def goal(self, guess: str, q0: np.ndarray, t0: float):
        """The configuration a guess moves to (None if it does not exist)."""
        from srs_drake.tools.campaign.sampling import skeleton_point

        d, arm = self.d, self.d.arm
        fraction = d.fraction
        u = d.target - d.start
        u /= np.linalg.norm(u)
        if guess == "clear":
            return self.nearest_clear(q0, t0)
        if guess in PSI_SWINGS:
            fk = arm.fk_batch(q0[None, :])
            R, p = arm.tip_pose_matrix(q0)
            psi = float(fk["psi"][0]) + PSI_SWINGS[guess]
            try:
                q = arm.ik_on_branch(R, p, psi, arm.branch(q0), q0)
            except ValueError:
                return None
            return None if q is None else np.clip(np.asarray(q, float), self.lo, self.hi)
        point = skeleton_point(arm.points(q0), fraction)
        if guess == "normal":
            w = point - d.target
            w -= (w @ u) * u
            if np.linalg.norm(w) < 1e-6:
                w = np.cross(u, [0.0, 0.0, 1.0])
            direction = w / np.linalg.norm(w)
        else:  # retreat: ahead of the obstacle, along its motion
            direction = u
        return self.move_point(q0, fraction, point + 0.3 * direction)

    def move_point(self, q0, fraction, goal):
        """Damped least squares moving the skeleton point at `fraction` to `goal`."""
        from srs_drake.tools.campaign.sampling import skeleton_point

        arm = self.d.arm
        q = q0.copy()
        for _ in range(8):
            p = skeleton_point(arm.points(q), fraction)
            J = np.empty((3, 7))
            for i in range(7):
                dq = np.zeros(7)
                dq[i] = 1e-6
                J[:, i] = (skeleton_point(arm.points(q + dq), fraction) - p) / 1e-6
            e = goal - p
            q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + 1e-3 * np.eye(3), e), self.lo, self.hi)
        return q

    def nearest_clear(self, q0, t0):
        """The configuration nearest q0 that keeps goal_clearance from every position
        the obstacle still passes, above the floor (a small SNOPT problem)."""
        from pydrake.solvers import MathematicalProgram, SnoptSolver

        d = self.d
        path = d.centers(np.linspace(t0, d.duration, 80)).reshape(80, -1)
        margins = np.full(len(path), self.s.goal_clearance)
        prog = MathematicalProgram()
        q = prog.NewContinuousVariables(7, "q")
        prog.AddBoundingBoxConstraint(self.lo, self.hi, q)
        prog.AddQuadraticErrorCost(np.eye(7), q0, q)

        # One configuration for every path point: its floor heights are measured once.
        floor = self.floor_columns
        need = np.ones((len(path), self.n_columns), bool)
        need[1:, floor] = False

        def constraint(x):
            from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

            ad = x.dtype == object
            xv = ExtractValue(x).reshape(-1) if ad else np.asarray(x, float)
            Q = np.tile(xv, (len(path), 1))
            if not ad:
                f = self.values(Q, path, margins, need)
                f[1:, floor] = f[0, floor]
                return f.reshape(-1)
            f, J = self.jacobian(Q, path, margins, need)
            f[1:, floor], J[1:, floor] = f[0, floor], J[0, floor]
            return InitializeAutoDiff(f.reshape(-1), J.reshape(-1, 7) @ ExtractGradient(x)).reshape(
                -1
            )

        m = self.values(np.tile(q0, (len(path), 1)), path, margins).size
        prog.AddConstraint(constraint, np.zeros(m), np.full(m, np.inf), q)
        best = None
        for start in (q0, q0 + 0.3 * np.sign(np.arange(7) % 2 - 0.5)):
            result = SnoptSolver().Solve(prog, np.clip(start, self.lo, self.hi))
            if result.is_success():
                x = result.GetSolution(q)
                if best is None or np.linalg.norm(x - q0) < np.linalg.norm(best - q0):
                    best = x
        return best

    def first_guess(self, q0, q_goal, T, basis_at):
        """Control points of a smoothstep from q0 to q_goal within the budget."""
        dq = np.abs(q_goal - q0)
        tau = max(
            0.1,
            float(np.max(1.5 * dq / (0.8 * self.v_max))),
            float(np.max(np.sqrt(6.0 * dq / (0.8 * self.a_max)))),
        )
        tau = min(tau, T)
        s = np.linspace(0.0, 1.0, 4 * basis_at.shape[1])
        r = np.clip(s * T / tau, 0.0, 1.0)
        Q = q0 + (3 * r**2 - 2 * r**3)[:, None] * (q_goal - q0)
        B = np.array([self.basis_row(sk) for sk in s])
        return np.linalg.lstsq(B, Q, rcond=None)[0]  # (n, 7)

    # --- the trajectory optimisation --------------------------------------------------
    def solve(self, t0: float, q0, v0, q_goal):
        """A trajectory (BsplineTrajectory on absolute time) from (q0, v0) at t0, or None
        (the certificate's speed and acceleration are measured in its re-simulation)."""
        from pydrake.planning import KinematicTrajectoryOptimization
        from pydrake.solvers import SnoptSolver, SolverOptions

        s = self.s
        times, C, margins, hold, t_end = self.samples(t0)
        T = t_end - t0
        n_cp = max(6, int(math.ceil(T / max(s.knot_spacing, T / s.max_knots))) + 3)
        kto = KinematicTrajectoryOptimization(7, n_cp, 4)
        self._basis = kto.basis()
        prog = kto.get_mutable_prog()
        kto.AddDurationConstraint(T, T)
        kto.AddPositionBounds(self.lo, self.hi)
        kto.AddVelocityBounds(-self.v_max, self.v_max)
        kto.AddAccelerationBounds(-self.a_max, self.a_max)
        kto.AddPathPositionConstraint(q0, q0, 0.0)
        v0 = np.clip(v0, -self.v_max, self.v_max)
        kto.AddPathVelocityConstraint(v0 * T, v0 * T, 0.0)
        kto.AddPathVelocityConstraint(np.zeros(7), np.zeros(7), 1.0)
        kto.AddPathAccelerationConstraint(np.zeros(7), np.zeros(7), 1.0)
        kto.AddPathEnergyCost(1e-3)
        B = np.array([self.basis_row((t - t0) / T) for t in times])  # (K, n)
        P0 = self.first_guess(q0, q_goal, T, B)
        cp = kto.control_points()  # (7, n)
        variables = cp.T.reshape(-1)  # P[0, :], P[1, :], ...
        # The held end against every later obstacle position: the last control point.
        B_all = np.vstack([B, np.zeros((len(hold), n_cp))])
        B_all[len(times) :, -1] = 1.0
        C_all = np.vstack([C, hold])
        m_all = np.r_[margins, np.full(len(hold), s.margin)]
        P, options = P0, SolverOptions()
        options.SetOption(SnoptSolver().solver_id(), "Major iterations limit", s.major_iterations)
        for _ in range(4):  # the active set: pairs near the current solution
            f = self.values(B_all @ P, C_all, m_all)
            active = f < s.active_distance
            if not active.any():
                active[np.unravel_index(np.argmin(f), f.shape)] = True
            rows = np.argwhere(active)
            binding = prog.AddConstraint(
                _SampleConstraint(self, B_all, C_all, m_all, rows),
                np.zeros(len(rows)),
                np.full(len(rows), np.inf),
                variables,
            )
            prog.SetInitialGuess(cp, P.T)
            result = SnoptSolver().Solve(prog, None, options)
            if not result.is_success():
                return None
            P = result.GetSolution(cp).T
            f = self.values(B_all @ P, C_all, m_all)
            if (f[~active] >= -1e-6).all():
                traj = kto.ReconstructTrajectory(result)
                return self._absolute(traj, t0)
            prog.RemoveConstraint(binding)
        return None

    def basis_row(self, s: float) -> np.ndarray:
        b = self._basis
        return np.array(
            [
                b.EvaluateBasisFunctionI(i, float(min(max(s, 0.0), 1.0)))
                for i in range(b.num_basis_functions())
            ]
        )

    def _absolute(self, traj, t0):
        """The spline on the draw's time (knots shifted by t0)."""
        from pydrake.math import BsplineBasis
        from pydrake.trajectories import BsplineTrajectory

        basis = traj.basis()
        knots = np.asarray(basis.knots()) + t0
        return BsplineTrajectory(BsplineBasis(basis.order(), list(knots)), traj.control_points())


class _SampleConstraint:
    """The clearance rows (sample, shape) of the active set as a function of every
    control point, with their gradient through the basis (called by SNOPT with
    AutoDiffXd, by checks with floats)."""

    def __init__(self, planner, B, C, margins, rows):
        self.p, self.B, self.C, self.m = planner, B, C, margins
        self.rows = rows
        self.k = np.unique(rows[:, 0])
        self.where = np.searchsorted(self.k, rows[:, 0])
        # The (sample, column) entries these rows read: only they are measured.
        self.need = np.zeros((len(self.k), planner.n_columns), bool)
        self.need[self.where, rows[:, 1]] = True

    def __call__(self, x):
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

        ad = x.dtype == object
        xv = ExtractValue(x).reshape(-1) if ad else np.asarray(x, float)
        P = xv.reshape(-1, 7)
        Bk = self.B[self.k]
        Q = Bk @ P
        if not ad:
            f = self.p.values(Q, self.C[self.k], self.m[self.k], self.need)
            return f[self.where, self.rows[:, 1]]
        f, J = self.p.jacobian(Q, self.C[self.k], self.m[self.k], self.need)
        fr = f[self.where, self.rows[:, 1]]
        Jq = J[self.where, self.rows[:, 1]]  # (R, 7)
        Jx = (Bk[self.where][:, :, None] * Jq[:, None, :]).reshape(len(fr), -1)
        return InitializeAutoDiff(fr, Jx @ ExtractGradient(x)).reshape(-1)
