"""The oracle: what is avoidable at all in a campaign's draw, within the arm's budget.

For one draw (a campaign run, the same for every method) the oracle knows the obstacle's
whole path. It first watches the draw through the project's own perception: the arm
follows the task as with no method (the "none" rows), the camera renders, and the shared
front end (the near self-filter, as every method but the paper's rvg) extracts; first
sight is the capture time of the first frame in which the extractor reports the
obstacle. No camera-based method can react before that frame has arrived, so the oracle
starts one camera period later, at t0, from the arm's state in that same run (the plant
state at the next 1 ms step).

From t0 it searches a joint trajectory that keeps a positive clearance between the
obstacle's surface and the arm's collision geometry, and between the floor (z = 0) and
the arm, until the draw ends, within the arm's joint position, velocity and acceleration
limits; the task is ignored (the oracle bounds what is avoidable at all, not what is
avoidable while holding the tip pose). The search is Drake's
KinematicTrajectoryOptimization: a clamped cubic B-spline of fixed duration (t0 until
just after the obstacle reaches its target, then held), knots every `knot_spacing`
seconds, the state at t0 as the spline's start, rest at its end, velocity bounds on the
derivative's control points (so they hold everywhere), acceleration bounds, position
limits, and one clearance constraint per sample time (every `sample_period`) and
collision shape (a minimum over shapes is not smooth), with a margin for the motion
between samples; the held end configuration is constrained against every obstacle
position after the spline ends. Gradients of the clearances are central differences in q
of the exact per-shape distances, chained through the B-spline's basis; only the
(sample, shape) pairs near the current solution are constrained, and a solution that
violates a pair left out is solved again with it (an active set). SNOPT solves it from
several first guesses, each a smooth move within the budget to a configuration: the
nearest one that stays `goal_clearance` from the obstacle's remaining path ("clear"),
the threatened point moved along the obstacle's normal ("normal"), the arm angle swung
by 1 rad either way at the same tip pose ("psi+", "psi-"), the threatened point moved
along the obstacle's motion ("retreat"), and the arm angle swung by 2 rad ("psi+2",
"psi-2").

A trajectory found is a certificate only after re-simulation: the plant started from the
state at t0, the impedance controller tracking the spline (desired state and
acceleration), the same obstacle path, and the clearance to the obstacle, the floor and
the arm's own links (the metrics' SelfContact, the pairs that touch by design excepted)
positive at every step until the draw ends, with the baseline's clearance positive before
t0. A draw without one is "not shown avoidable" (never "unavoidable": the search is
local). A draw whose baseline never touches anything is avoidable by doing nothing.

The slack of an avoidable draw is the largest extra reaction delay (beyond t0) for which
a certificate is still found: the arm follows the task for that long first, bisected
between 0 and the baseline's contact (`bisection_steps` halvings), with the guesses of
the last success first.

A row (ORACLE_COLUMNS) also reports the certificate's peak joint speed and acceleration
over the limits as measured in its re-simulation (the plan keeps `budget` of them), the
guess that succeeded, and how many solves it took.

`oracle_row(config, i)` computes one draw's row (recomputable exactly, but for the
timing columns); `run_oracle(config, folder)` writes oracle.csv beside the campaign's
results.csv on Dask, resuming from the rows there.
"""

from __future__ import annotations

import dataclasses as dc
import math
import time
import traceback
from pathlib import Path

import numpy as np

from srs_drake.tools.campaign.config import CampaignConfig

ORACLE_COLUMNS = (
    "run",
    "speed_mps",
    "avoidable",
    "certified_min_clearance_m",
    "slack_s",
    "first_sight_s",
    "oracle_start_s",
    "reaction_range_entry_s",
    "baseline_contact_s",
    "first_sight_to_contact_s",
    "baseline_collided_with",
    "guess",
    "max_joint_speed_ratio",
    "max_acceleration_ratio",
    "solves",
    "error",
    "solve_s",
    "wall_s",
)
ORACLE_TEXT = frozenset(("baseline_collided_with", "guess", "error"))
ORACLE_TIMING = ("solve_s", "wall_s")
# Tried in this order; the wide arm-angle swings last (they matter where the others fail).
GUESSES = ("clear", "normal", "psi+", "psi-", "retreat", "psi+2", "psi-2")
# The arm-angle swing of each psi guess (rad).
PSI_SWINGS = {"psi+": 1.0, "psi-": -1.0, "psi+2": 2.0, "psi-2": -2.0}


@dc.dataclass(frozen=True)
class OracleSettings:
    """The search's settings (fixed for a folder's rows)."""

    sample_period: float = 0.01  # s between clearance samples
    knot_spacing: float = 0.05  # s between the spline's knots, or wider:
    max_knots: int = 30  # at most this many intervals
    margin: float = 0.012  # m of clearance required at each sample, beyond the motion
    arm_point_speed: float = 1.0  # m/s: the arm's part of the motion between samples
    floor_margin: float = 0.01  # m above z = 0
    goal_clearance: float = 0.08  # m: the "clear" guess's distance from the path
    budget: float = 0.97  # velocity and acceleration bounds: this share of the limits
    limit_margin: float = 0.02  # rad inside the joint limits
    active_distance: float = 0.25  # m: pairs nearer than this at the guess are constrained
    after_arrival: float = 0.05  # s: the spline ends this long after the arrival
    min_horizon: float = 0.3  # s
    bisection_steps: int = 5
    bisection_guesses: int = 2  # the guesses tried at each bisection step (the last
    # success's first)
    major_iterations: int = 200


class Draw:
    """One draw as the oracle sees it: the scenario (its obstacle a campaign's path:
    waypoints start, start, target, target, start), where on the arm it aims (the arc
    length fraction of S-E-W-T) and its speed, then (observe) the no-reaction run watched
    by perception."""

    def __init__(self, scenario, target_fraction: float, speed: float):
        self.scenario = scenario
        self.fraction, self.speed = float(target_fraction), float(speed)
        self.spec = scenario.obstacle
        wp = np.asarray(self.spec.waypoints, float)
        self.t_arrive = float(wp[2, 0])
        self.start, self.target = wp[1, 1:], wp[2, 1:]
        self.duration = float(scenario.duration)

    @classmethod
    def of_campaign(cls, config: CampaignConfig, index: int) -> Draw:
        from srs_drake.tools.campaign.sampling import sample_run

        scenario, draws = sample_run(config, index)
        return cls(scenario, draws["target_fraction"], draws["speed_mps"])

    def observe(self):
        """The no-reaction run with perception: baseline state log, first sight, the
        reaction range's entry and the baseline's first contact."""
        from srs_drake.assembly.diagram import DiagramAssembly
        from srs_drake.assembly.metrics import reaction_onset
        from srs_drake.assembly.simulate import simulate

        # "stop-only" builds the shared front end (near filter, no memory); its speed
        # scale is left out, so the arm only follows the task.
        a = DiagramAssembly(self.scenario, "stop-only", 1e-3)
        a.add_plant()
        a.add_obstacles()
        a.add_joint_control()
        a.add_perception()
        a.builder.Connect(a.task.get_output_port(), a.stream.GetInputPort("pose_target"))
        a.add_loggers()
        a.log("capture_time", a.systems["depth_sensor"].GetOutputPort("capture_time"))
        built = a.build()
        logs, _ = simulate(built, progress=False)
        self.built, self.arm, self.geometry = built, built.arm, built.geometry
        self.t, self.x = logs["arm_state"]
        found_t, found = logs["obstacle_found"]
        seen = np.flatnonzero(found.max(axis=0) > 0.0)
        self.first_sight = math.nan
        if seen.size:
            capture_t, capture = logs["capture_time"]
            k = min(int(np.searchsorted(capture_t, found_t[seen[0]])), capture_t.size - 1)
            self.first_sight = float(capture[0, k])
        onset = reaction_onset(built, logs)
        self.entry = float(self.t[onset][0]) if onset.any() else math.nan
        self.contact_series = _contact_series(self, self.x[:7].T, self.t)
        bad = np.flatnonzero(self.contact_series.min(axis=0) < 0.0)
        self.contact = float(self.t[bad[0]]) if bad.size else math.nan
        self.contact_with = ""
        if bad.size:
            names = ("obstacle", "floor", "self")
            self.contact_with = ",".join(
                n for n, row in zip(names, self.contact_series) if row.min() < 0.0
            )
        return self

    def centers(self, times) -> np.ndarray:
        return np.array([self.spec.position(t) for t in np.atleast_1d(times)])

    def state_at(self, t: float):
        """The baseline's plant state at the first logged step at or after t."""
        k = min(int(np.searchsorted(self.t, t - 1e-9)), self.t.size - 1)
        return float(self.t[k]), self.x[:7, k].copy(), self.x[7:, k].copy()


_SELF: dict = {}


def _contact_series(draw: Draw, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(3, N): clearance to the obstacle, the floor and the arm itself at each sample
    (self: every 10th sample, held between)."""
    from srs_drake.plant.arm_contact import SelfContact, floor_clearance

    g = draw.geometry
    obstacle = g.clearance(q, draw.centers(t), draw.spec.radius)
    floor = floor_clearance(g, q)
    key = (draw.built.model.file, tuple(draw.scenario.arm.q_task))
    if key not in _SELF:
        _SELF[key] = SelfContact(draw.built.model, draw.scenario.arm.q_task)
    own = np.repeat(_SELF[key].min_distance(q[::10]), 10)[: q.shape[0]]
    return np.stack([obstacle, floor, own])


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

    # --- what is constrained ---------------------------------------------------------
    def values(self, Q: np.ndarray, C: np.ndarray, margins: np.ndarray) -> np.ndarray:
        """(N, moving shapes + floor shapes): clearance minus the margin at each sample
        (configuration Q[n], obstacle centre C[n]); floor heights minus the floor margin."""
        from srs_drake.plant.arm_contact import shape_heights

        g = self.d.geometry
        T = g.joint_transforms(Q)
        obstacle = g.shape_clearances(Q, C, self.d.spec.radius, T)[:, self.moving]
        floor = shape_heights(g, Q, T) - self.s.floor_margin
        return np.hstack([obstacle - margins[:, None], floor])

    def jacobian(self, Q, C, margins, h: float = 1e-6):
        """(values (N, m), d values / dq (N, m, 7)) by central differences, all 15
        configurations of each sample in one batch."""
        N = Q.shape[0]
        steps = np.vstack([np.zeros(7), h * np.eye(7), -h * np.eye(7)])  # (15, 7)
        Qs = (Q[None, :, :] + steps[:, None, :]).reshape(-1, 7)
        f = self.values(Qs, np.tile(C, (15, 1)), np.tile(margins, 15)).reshape(15, N, -1)
        J = (f[1:8] - f[8:]) / (2 * h)  # (7, N, m)
        return f[0], np.moveaxis(J, 0, -1)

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
        C = d.centers(times)
        speed = np.linalg.norm(d.centers(times + 1e-3) - C, axis=1) / 1e-3
        margins = s.margin + 0.5 * (t_end - t0) / n * (speed + s.arm_point_speed)
        # After the spline: every position the obstacle passes, 1 cm apart.
        path = d.centers(np.linspace(t_end, d.duration, 200))
        step = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
        keep = np.unique(np.searchsorted(step, np.arange(0.0, step[-1] + 1e-9, 0.01)))
        hold = path[np.minimum(keep, len(path) - 1)]
        return times, C, margins, hold, t_end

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
        path = d.centers(np.linspace(t0, d.duration, 80))
        margins = np.full(len(path), self.s.goal_clearance)
        prog = MathematicalProgram()
        q = prog.NewContinuousVariables(7, "q")
        prog.AddBoundingBoxConstraint(self.lo, self.hi, q)
        prog.AddQuadraticErrorCost(np.eye(7), q0, q)

        def constraint(x):
            from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

            ad = x.dtype == object
            xv = ExtractValue(x).reshape(-1) if ad else np.asarray(x, float)
            Q = np.tile(xv, (len(path), 1))
            if not ad:
                return self.values(Q, path, margins).reshape(-1)
            f, J = self.jacobian(Q, path, margins)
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

    def __call__(self, x):
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

        ad = x.dtype == object
        xv = ExtractValue(x).reshape(-1) if ad else np.asarray(x, float)
        P = xv.reshape(-1, 7)
        Bk = self.B[self.k]
        Q = Bk @ P
        if not ad:
            f = self.p.values(Q, self.C[self.k], self.m[self.k])
            return f[self.where, self.rows[:, 1]]
        f, J = self.p.jacobian(Q, self.C[self.k], self.m[self.k])
        fr = f[self.where, self.rows[:, 1]]
        Jq = J[self.where, self.rows[:, 1]]  # (R, 7)
        Jx = (Bk[self.where][:, :, None] * Jq[:, None, :]).reshape(len(fr), -1)
        return InitializeAutoDiff(fr, Jx @ ExtractGradient(x)).reshape(-1)


def certify(draw: Draw, t0: float, x0, trajectory) -> np.ndarray:
    """Re-simulates the trajectory through the plant (the impedance controller tracking
    it from the plant state x0 at t0, the same obstacle path) until the draw ends;
    returns ((3, N) clearances to the obstacle, the floor and the arm itself, the peak
    measured joint speed and acceleration over the limits)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import TrajectorySource

    from srs_drake.assembly.diagram import DiagramAssembly
    from srs_drake.plant.arm_plant import make_controller_plant
    from srs_drake.systems.impedance_controller import ImpedanceController

    s = draw.scenario
    a = DiagramAssembly(s, "none", 1e-3)
    a.add_plant()
    a.add_obstacles()
    b = a.builder
    controller = a.add(
        "impedance_controller",
        ImpedanceController(
            make_controller_plant(a.model),
            s.arm.stiffness,
            s.arm.damping_ratio,
            plant_time_step=s.arm.time_step,
        ),
    )
    state = b.AddSystem(TrajectorySource(trajectory, 1, True))
    accel = b.AddSystem(TrajectorySource(trajectory.MakeDerivative(2), 0, True))
    b.Connect(state.get_output_port(), controller.GetInputPort("desired_state"))
    b.Connect(accel.get_output_port(), controller.GetInputPort("desired_acceleration"))
    b.Connect(a.state, controller.GetInputPort("estimated_state"))
    b.Connect(controller.GetOutputPort("actuation"), a.plant.get_actuation_input_port(a.instance))
    a.log("arm_state", a.state)
    built = a.build()
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    ctx.SetTime(t0)
    a.plant.SetPositionsAndVelocities(
        a.plant.GetMyMutableContextFromRoot(ctx), a.instance, np.asarray(x0, float)
    )
    sim.Initialize()
    sim.AdvanceTo(draw.duration)
    log = built.loggers["arm_state"].FindLog(sim.get_context())
    t, x = log.sample_times(), log.data()
    arm = draw.arm
    measured = {
        "speed": float((np.abs(x[7:]) / arm.velocity_limits[:, None]).max()),
        "acceleration": float(
            (np.abs(np.diff(x[7:], axis=1) / np.diff(t)) / arm.acceleration_limits[:, None]).max()
        ),
    }
    return _contact_series(draw, x[:7].T, t), measured


def oracle_row(config: CampaignConfig, index: int, settings: OracleSettings | None = None):
    """The oracle's row of campaign draw `index` (ORACLE_COLUMNS)."""
    row = draw_verdict(lambda: Draw.of_campaign(config, index), settings)
    row["run"] = int(index)
    return row


def draw_verdict(make_draw, settings: OracleSettings | None = None, planner=None) -> dict:
    """The oracle's row of the draw make_draw() builds (any error in it recorded in the
    row). planner: the Planner class (a test's stand-in)."""
    settings = settings or OracleSettings()
    planner_class = planner or Planner
    t_start = time.perf_counter()
    row = {k: math.nan for k in ORACLE_COLUMNS}
    row.update(error="", guess="", baseline_collided_with="", solves=0)
    solve_s = 0.0
    try:
        d = make_draw().observe()
        period = float(d.scenario.camera.period)
        row.update(
            speed_mps=d.speed,
            first_sight_s=d.first_sight,
            reaction_range_entry_s=d.entry,
            baseline_contact_s=d.contact,
            baseline_collided_with=d.contact_with,
        )
        t0 = d.first_sight + period
        row["oracle_start_s"] = t0
        row["first_sight_to_contact_s"] = d.contact - d.first_sight
        if math.isnan(d.contact):  # doing nothing is a certificate
            row.update(
                avoidable=True,
                certified_min_clearance_m=float(d.contact_series.min()),
                slack_s=math.inf,
                guess="none",
                max_joint_speed_ratio=float((np.abs(d.x[7:]).T / d.arm.velocity_limits).max()),
                max_acceleration_ratio=float(
                    (
                        np.abs(np.diff(d.x[7:], axis=1) / np.diff(d.t)).T
                        / d.arm.acceleration_limits
                    ).max()
                ),
            )
            return row
        planner = planner_class(d, settings)
        order = list(GUESSES)

        def attempt(delay, tries=None):
            """(guess, clearance, speed ratio, acceleration ratio) of the first certified
            guess with the reaction `delay` s after t0, or None."""
            nonlocal solve_s
            t_s, q0, v0 = d.state_at(t0 + delay)
            before = d.contact_series[:, d.t < t_s]
            if before.size and before.min() <= 0.0:
                return None
            for guess in list(order)[: tries or len(order)]:
                t1 = time.perf_counter()
                goal = planner.goal(guess, q0, t_s)
                found = None if goal is None else planner.solve(t_s, q0, v0, goal)
                solve_s += time.perf_counter() - t1
                row["solves"] += 1
                if found is None:
                    continue
                traj = found
                series, measured = certify(d, t_s, np.r_[q0, v0], traj)
                c = float(series.min())
                if c > 0.0:
                    if before.size:
                        c = min(c, float(before.min()))
                    order.remove(guess)
                    order.insert(0, guess)
                    return guess, c, measured["speed"], measured["acceleration"]
            return None

        found = None if math.isnan(t0) else attempt(0.0)
        row["avoidable"] = found is not None
        if found is None:
            return row
        guess, c, vr, ar = found
        row.update(
            guess=guess,
            certified_min_clearance_m=c,
            max_joint_speed_ratio=vr,
            max_acceleration_ratio=ar,
        )
        lo, hi = 0.0, max(0.0, d.contact - t0)
        for _ in range(settings.bisection_steps):
            mid = 0.5 * (lo + hi)
            if attempt(mid, settings.bisection_guesses) is not None:
                lo = mid
            else:
                hi = mid
        row["slack_s"] = lo
    except Exception as e:  # noqa: BLE001 (recorded, the others go on)
        from srs_drake.assembly.scenario import one_line

        last = traceback.extract_tb(e.__traceback__)[-1]
        row["error"] = (
            f"{type(e).__name__}: {one_line(e)} (in {Path(last.filename).stem}.{last.name})"
        )
    finally:
        row["solve_s"] = solve_s
        row["wall_s"] = time.perf_counter() - t_start
    return row


def folder_campaign(folder, config_file=None) -> CampaignConfig:
    """The campaign whose rows a folder holds: config_file, or the shipped campaign named
    like the folder; refused (CampaignError) unless it is the campaign of the folder's
    campaign.json (the methods and their settings aside: the oracle does not run them).
    Its runs: those of results.csv."""
    import json

    from srs_drake.tools.campaign.config import (
        CampaignError,
        load_campaign,
        resolve_campaign_path,
    )
    from srs_drake.tools.campaign.runner import fingerprint, recorded_fingerprint
    from srs_drake.tools.campaign.table import read_rows
    from srs_drake.tools.outputs import dumps

    folder = Path(folder)
    meta = folder / "campaign.json"
    if not meta.is_file():
        raise CampaignError(f"{folder}: no campaign.json here (not a campaign folder)")
    path = resolve_campaign_path(config_file or folder.name)
    if not path.is_file():
        raise CampaignError(
            f"{folder}: no shipped campaign named {folder.name!r}; give its file with --config"
        )
    config = load_campaign(path)
    ignored = ("provenance", "methods", "method_settings")
    theirs = {k: v for k, v in recorded_fingerprint(meta).items() if k not in ignored}
    mine = {k: v for k, v in json.loads(dumps(fingerprint(config))).items() if k not in ignored}
    keys = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
    if keys:
        raise CampaignError(
            f"{folder}: its campaign.json is not {path.name}'s campaign (differs in "
            f"{', '.join(keys)}); give the right file with --config"
        )
    runs = [r["run"] for r in read_rows(folder / "results.csv")]
    config.runs = max(runs) + 1 if runs else config.runs
    return config


def _check_settings(folder: Path, settings: OracleSettings, config) -> None:
    """oracle.json holds the settings of the folder's oracle rows; resuming with others
    is refused."""
    import json

    from srs_drake.tools.campaign.config import CampaignError
    from srs_drake.tools.outputs import dumps, write_json

    path = folder / "oracle.json"
    mine = json.loads(dumps(dc.asdict(settings)))
    if not path.is_file():
        write_json(path, mine, config)
        return
    theirs = json.loads(path.read_text())
    theirs.pop("provenance", None)
    if theirs != mine:
        keys = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        raise CampaignError(
            f"{path}: rows of other oracle settings ({', '.join(keys)}); remove oracle.csv "
            "and oracle.json to recompute"
        )


def run_oracle(
    config: CampaignConfig,
    folder,
    workers: int = 2,
    scheduler: str | None = None,
    limit: int | None = None,
    progress=None,
    settings: OracleSettings | None = None,
) -> dict:
    """Every draw of the campaign not yet in folder/oracle.csv, on Dask (as the sweep),
    appended as it finishes. Returns {"computed", "skipped", "failed"}."""
    from srs_drake.tools.campaign.runner import run_tasks
    from srs_drake.tools.campaign.table import ResultsTable

    settings = settings or OracleSettings()
    folder = Path(folder)
    _check_settings(folder, settings, config)
    table = ResultsTable(folder / "oracle.csv", ORACLE_COLUMNS, ("run",), ORACLE_TEXT)
    todo = [i for i in range(config.runs) if i not in table.done]
    skipped = config.runs - len(todo)
    if limit is not None:
        todo = todo[: max(0, int(limit))]

    def failed(i, error):
        row = {k: math.nan for k in ORACLE_COLUMNS}
        row.update(run=i, error=error, guess="", baseline_collided_with="", solves=0)
        return row

    def describe(i, row):
        if row["error"]:
            return f"run {i}: error {row['error']}"
        verdict = "avoidable" if row["avoidable"] is True else "not shown avoidable"
        return f"run {i}: {verdict}, slack {row['slack_s']:.3f} s"

    counts = run_tasks(
        {i: (oracle_row, (config, i, settings), f"srs-drake-oracle-{i}") for i in todo},
        table,
        workers,
        scheduler,
        progress,
        failed,
        describe,
        label="oracle",
    )
    counts["skipped"] = skipped
    return counts


def read_oracle(folder) -> dict:
    """{run: row} of folder/oracle.csv ({} if there is none)."""
    from srs_drake.tools.campaign.table import read_rows

    rows = read_rows(Path(folder) / "oracle.csv", ORACLE_COLUMNS, ORACLE_TEXT)
    return {r["run"]: r for r in rows}
