"""ReactionVectorGenerator: the RVG as a periodic (120 ms) Drake system."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.feasibility import WorldCheck, feasible_by_component, feasible_target
from srs_drake.core.obstacle_memory import FrontEndParams, Track, recall
from srs_drake.core.pose import POSE_SIZE, pack_pose, pose_problem, unpack_pose
from srs_drake.core.reaction import (
    Closeness,
    Reaction,
    RvgParams,
    RvgPlusParams,
    RvgState,
    arm_threat_distance,
    combine_reactions,
    reaction,
    scale_reaction,
    update_target,
)
from srs_drake.core.so3 import exp_matrix, log_matrix
from srs_drake.systems.callback_timing import timed
from srs_drake.systems.obstacle_extractor import EXTRACTION_OFFSET

_POINT_NAMES = ("P", "E", "A", "W")


# The layout of the reaction port: RV_T (3), omega, the rotation axis (3), delta psi.
REACTION_FIELDS = {"dp_WT": slice(0, 3), "omega": 3, "axis": slice(4, 7), "dpsi": 7}


class RvgStatus(NamedTuple):
    """The fields of the RVG's status port, in port order (counts since the start)."""

    updates: float
    updates_with_obstacle: float
    rejected_points: float  # found points with NaN, treated as no obstacle
    feasibility_adjustments: float  # targets the feasibility step changed
    event_updates: float  # updates triggered by a camera frame
    remembered_updates: float  # rvg-plus: updates that reacted to a remembered point


class ReactionVectorGenerator(LeafSystem):
    """Turns the closest obstacle point(s) into a new pose target, every 120 ms (and, with
    trigger="event", also on each new camera frame while the threat rises).

    On each update it computes the arm's representative points S, P, E, A, W, T from the
    measured joint positions, the reaction (RV_T, R_theta, delta psi; core.reaction) to
    each obstacle point reported as found, combines them with the weights K, applies eq. (9)
    with the attraction lambda toward the task pose, and makes the result IK-feasible on
    the task configuration's branch along the vOTG's path from its current command. The
    initial target is the task pose. A found point with NaN is dropped and counted. When
    the task pose moves (a task_pose input that changes), the previous target first moves
    with it (the same translation, rotation and arm-angle change), so that eq. (9) acts on
    the offset from the task; a constant task leaves eq. (9) exactly as printed.

    trigger="event" [ext] adds an update after each camera frame (twice the extractor's
    offset after it, so the extractor has processed the frame) whenever the nearest found
    obstacle point is closer to the arm's skeleton S-E-W-T than at the previous update and
    within the reaction's cut-off; each update then applies the elapsed share of a period
    of the reaction (and of lambda), so the reaction per second is the periodic one's and
    only its latency changes.

    .. pydrake_system::

        name: ReactionVectorGenerator
        input_ports:
        - obstacle_points
        - obstacle_found
        - arm_state
        - task_pose
        - pose_command
        output_ports:
        - pose_target
        - reaction
        - nearest_point
        - active_modes
        - status

    Ports: obstacle_points (3 K, world frame) and obstacle_found (K; > 0.5 means found);
    arm_state (14: q, v; only q is used); task_pose and pose_command are 13-vectors
    (srs_drake.core.pose), both optional (the task pose given at construction; the previous
    target). Outputs: pose_target (13); reaction (REACTION_FIELDS: RV_T, omega, axis, delta psi);
    nearest_point [p_WX (3), index of X in (P, E, A, W) or -1]; active_modes [tip, wrist,
    arm] (1 where the last update moved that part); status has the fields of RvgStatus.
    The period, the number of points K and the trigger are fields of RvgParams;
    frame_period is the camera's.

    With `plus` (RvgPlusParams, methods rvg-plus and rvg+<fix>) [ext], the switched-on
    fixes: obstacle memory (core.obstacle_memory: a lost point is held and moved with its
    estimated velocity, the psi-sign latch kept and the attraction suspended meanwhile),
    never freeze (core.feasibility.feasible_by_component), and early (core.reaction.
    Closeness, with the arm's capsule `radii` and the measured joint velocities).
    """

    def __init__(
        self,
        arm,
        q_task,
        params: RvgParams | None = None,
        frame_period: float = 1.0 / 30.0,
        plus: RvgPlusParams | None = None,
        radii=None,
        front_end: FrontEndParams | None = None,
        tracked: bool = False,
        boxes=(),
    ):
        super().__init__()
        self._front_end = front_end or FrontEndParams()
        self._tracked = bool(tracked)
        self._arm = arm
        self._params = params or RvgParams()
        self._params.validate()
        self._plus = plus
        if plus is not None:
            plus.validate()
            if plus.early and (radii is None or len(radii) != 4):
                raise ValueError("the early fix needs the arm's 4 capsule radii")
        self._radii = None if radii is None else tuple(float(r) for r in radii)
        # rvg-plus and the known world: each target's path clear of the declared boxes,
        # and of the floor and the base column with known_world (core.feasibility).
        self._world = None
        if plus is not None and (plus.known_world or boxes):
            if radii is None or len(radii) != 4:
                raise ValueError("the known world needs the arm's 4 capsule radii")
            self._world = WorldCheck.of(arm, radii, boxes, plus.known_world, plus.world_margin)
        self._period = float(self._params.period)
        self._K = int(self._params.num_points)
        self._weights = self._params.weights_for(self._K)
        self._trigger = self._params.trigger
        self._d_cut = self._params.cutoff_distance()
        q_task = np.asarray(q_task, float)
        self._branch = arm.branch(q_task)
        R, p = arm.tip_pose_matrix(q_task)
        self._task = pack_pose(p, R, arm.arm_angle(q_task))
        self._groups = {
            name: self.DeclareDiscreteState(BasicVector(np.asarray(x0, float)))
            for name, x0 in self._initial_state().items()
        }
        K = self._K
        self._points = self.DeclareVectorInputPort("obstacle_points", 3 * K)
        self._found = self.DeclareVectorInputPort("obstacle_found", K)
        if self._tracked:  # the shared front end's ObstacleTracker feeds the points
            self._remembered = self.DeclareVectorInputPort("obstacle_remembered", K)
            self._velocity = self.DeclareVectorInputPort("obstacle_velocity", 3 * K)
        self._arm_state = self.DeclareVectorInputPort("arm_state", 14)
        self._task_in = self.DeclareVectorInputPort("task_pose", POSE_SIZE)
        self._command = self.DeclareVectorInputPort("pose_command", POSE_SIZE)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        if self._trigger == "event":
            if not frame_period > 0.0:
                raise ValueError(f"frame_period must be > 0, got {frame_period}")
            # Just after the extractor has processed the frame.
            offset = 2.0 * EXTRACTION_OFFSET
            self.DeclarePeriodicDiscreteUpdateEvent(float(frame_period), offset, self._on_frame)
        for port, group in (
            ("pose_target", "target"),
            ("reaction", "reaction"),
            ("nearest_point", "nearest"),
            ("active_modes", "modes"),
            ("status", "status"),
        ):
            self.DeclareStateOutputPort(port, self._groups[group])

    def _initial_state(self) -> dict:
        """The named discrete state groups and their initial values."""
        K = self._K
        return {
            "target": self._task,  # the last target handed on: feasible
            "reaction": np.zeros(8),  # RV_T (3), omega, axis (3), delta psi
            "nearest": [0.0, 0.0, 0.0, -1.0],  # p_WX, index of X in (P, E, A, W)
            "modes": np.zeros(3),  # tip, wrist, arm moved by the last update
            "psi_sign": np.zeros(K),  # the RvgState per obstacle point
            "latched": np.zeros(K),
            "tip_dir": np.full(3 * K, np.nan),  # NaN: no previous tip direction
            "status": np.zeros(len(RvgStatus._fields)),
            "task_last": self._task,  # the task pose at the last update
            "t_last": [-self._period],  # the first update applies a full period
            "threat": [np.inf],  # threat distance at the last update
        } | (
            {}
            if self._plus is None
            else {  # the obstacle memory's Track
                "track_last": np.zeros(3 * K),
                "track_v": np.zeros(3 * K),
                "track_seen": np.full(K, -np.inf),
            }
        )

    @property
    def period(self) -> float:
        return self._period

    def _read(self, context) -> dict:
        """Copies of every state group, by name."""
        return {
            name: np.array(context.get_discrete_state(index).value())
            for name, index in self._groups.items()
        }

    def _write(self, discrete_state, x: dict) -> None:
        for name, index in self._groups.items():
            discrete_state.set_value(index, x[name])

    def _rvg_state(self, x: dict) -> RvgState:
        st = RvgState()
        st.psi_sign = [int(v) for v in x["psi_sign"]]
        st.latched = [bool(v) for v in x["latched"]]
        dirs = x["tip_dir"].reshape(self._K, 3)
        st.tip_direction = [None if np.isnan(d).any() else d.copy() for d in dirs]
        st.ensure(self._K)
        return st

    def _found_points(self, context) -> tuple[list[int], int]:
        """Indices of the obstacle points reported as found and finite, and how many found
        points had NaN (a NaN from the sensor is "no obstacle", counted)."""
        points = np.asarray(self._points.Eval(context)).reshape(self._K, 3)
        found = np.asarray(self._found.Eval(context))
        usable = [k for k in range(self._K) if found[k] > 0.5]
        finite = [k for k in usable if np.all(np.isfinite(points[k]))]
        return finite, len(usable) - len(finite)

    def _threat(self, context, pts) -> float:
        """Distance of the nearest found obstacle point to the arm's skeleton (its points
        `pts`; inf: none)."""
        points = np.asarray(self._points.Eval(context)).reshape(self._K, 3)
        found = np.asarray(self._found.Eval(context))
        d = [
            arm_threat_distance(pts, points[k])
            for k in range(self._K)
            if found[k] > 0.5 and np.all(np.isfinite(points[k]))
        ]
        return min(d, default=np.inf)

    def _on_frame(self, context, discrete_state):
        """Event trigger: an update when the threat is nearer than at the last update."""
        threat_before = context.get_discrete_state(self._groups["threat"]).value()[0]
        q = np.asarray(self._arm_state.Eval(context))[:7]
        if not np.all(np.isfinite(q)):
            return
        d = self._threat(context, self._arm.points(q))
        if d < self._d_cut and d < threat_before:
            self._update(context, discrete_state, True)

    def _valid_pose_input(self, port, context, default):
        """A pose input as (p, R, psi) if it is connected and a usable pose, else default."""
        if port.HasValue(context):
            x = port.Eval(context)
            if pose_problem(x) is None:
                return np.array(x)
        return default

    def _combined_reaction(self, context, x, pts, R_meas, st, status) -> tuple[Reaction, bool]:
        """The reactions to the found (and, with memory, remembered) obstacle points,
        combined with the weights K; and whether a remembered point is among them."""
        finite, rejected = self._found_points(context)
        status[RvgStatus._fields.index("rejected_points")] += rejected
        points = np.asarray(self._points.Eval(context)).reshape(self._K, 3)
        closeness, remembered = None, False
        if self._plus is not None and self._tracked:
            remembered = bool(np.any(np.asarray(self._remembered.Eval(context))[finite] > 0.5))
            v_O = np.asarray(self._velocity.Eval(context)).reshape(self._K, 3)
            status[RvgStatus._fields.index("remembered_updates")] += remembered
            if self._plus.early:
                closeness = self._closeness(context, v_O)
        elif self._plus is not None:
            points, finite, remembered, v_O = self._recall(context, x, points, finite)
            status[RvgStatus._fields.index("remembered_updates")] += remembered
            if self._plus.early:
                closeness = self._closeness(context, v_O)
        if not finite:
            for k in range(self._K):  # no obstacle: release the psi sign latches
                st.latched[k] = False
            return Reaction.none(), False
        status[RvgStatus._fields.index("updates_with_obstacle")] += 1
        reactions = [
            reaction(pts, R_meas, points[k], self._params, st, k, closeness and closeness(k))
            for k in finite
        ]
        weights = [self._weights[k] for k in finite]
        return combine_reactions(reactions, weights, self._params), remembered

    def _recall(self, context, x, points, finite):
        """The obstacle memory's update: (points, indices to react to, any remembered,
        velocities (K, 3))."""
        p, f = self._plus, self._front_end
        found = np.zeros(self._K, bool)
        found[finite] = True
        track = Track(
            x["track_last"].reshape(self._K, 3),
            x["track_v"].reshape(self._K, 3),
            x["track_seen"],
        )
        memory_time = f.memory_time if p.memory else -1.0
        r = recall(
            track,
            context.get_time(),
            np.where(found[:, None], points, 0.0),
            found,
            memory_time,
            f.extrapolation_time,
            f.velocity_filter,
        )
        x["track_last"], x["track_v"] = r.track.last.ravel(), r.track.velocity.ravel()
        x["track_seen"] = r.track.t_seen
        used = [k for k in range(self._K) if r.used[k]]
        return r.points, used, bool(r.remembered.any()), r.track.velocity

    def _closeness(self, context, v_O):
        """Closeness(k) for obstacle point k: the arm points' velocities from the
        measured joint velocities (a 1 ms finite difference)."""
        x = np.asarray(self._arm_state.Eval(context))
        q, v = x[:7], x[7:]
        if not np.all(np.isfinite(v)):
            v = np.zeros(7)
        h = 1e-3
        now, ahead = self._arm.points(q), self._arm.points(q + h * v)
        v_points = {n: (ahead[n] - now[n]) / h for n in now}
        p = self._plus

        def make(k):
            return Closeness(self._radii, p.contact_horizon, p.r_perp_min, v_O[k], v_points)

        return make

    @timed
    def _update(self, context, discrete_state, event: bool = False):
        x = self._read(context)
        status = x["status"]
        status[RvgStatus._fields.index("updates")] += 1
        status[RvgStatus._fields.index("event_updates")] += float(event)
        q = np.asarray(self._arm_state.Eval(context))[:7]
        now = context.get_time()
        fraction = min(1.0, (now - x["t_last"][0]) / self._period)
        task = self._valid_pose_input(self._task_in, context, self._task)
        task_pose = unpack_pose(task)
        last = unpack_pose(x["target"])  # the last target: feasible
        previous = last
        if not np.array_equal(task, x["task_last"]):
            previous = _follow_task(last, unpack_pose(x["task_last"]), task_pose)
        command = unpack_pose(self._valid_pose_input(self._command, context, x["target"]))
        if not np.all(np.isfinite(q)):  # no measurement: keep the target (and the task it is on)
            self._write(discrete_state, x)
            return
        x["task_last"] = task
        x["t_last"][0] = now
        pts = self._arm.points(q)
        x["threat"][0] = self._threat(context, pts)
        R_meas, _ = self._arm.tip_pose_matrix(q)
        st = self._rvg_state(x)
        combined, remembered = self._combined_reaction(context, x, pts, R_meas, st, status)
        lam = 0.0 if remembered else self._params.attraction
        if fraction < 1.0:
            lam = 1.0 - (1.0 - lam) ** fraction
        step = scale_reaction(combined, fraction)
        unmoved = not np.any(step.dp_WT) and step.omega == 0.0 and step.dpsi == 0.0
        if self._plus is not None and self._plus.never_freeze and not (unmoved and lam == 0.0):
            base = update_target(previous, Reaction.none(), task_pose, lam)
            new, cut = feasible_by_component(
                self._arm,
                self._branch,
                q,
                command,
                last,
                base,
                step,
                self._params,
                pts["S"],
                self._world,
            )
            status[RvgStatus._fields.index("feasibility_adjustments")] += cut > 0
        else:
            candidate = update_target(previous, step, task_pose, lam)
            new = self._feasible(q, command, last, candidate, status)
        x["target"] = pack_pose(*new)
        self._store_reaction(x, combined, st)
        self._write(discrete_state, x)

    def _feasible(self, q, command, last, candidate, status):
        """The candidate made feasible from the last target, which is feasible (the
        task-shifted one need not be: the task may carry an offset target out of reach)."""
        moved = not (
            np.array_equal(candidate[0], last[0])
            and np.array_equal(candidate[1], last[1])
            and candidate[2] == last[2]
        )
        if not moved:
            return last
        new, factor = feasible_target(
            self._arm, self._branch, q, command, last, candidate, self._params, self._world
        )
        if factor != 1.0 or new[2] != candidate[2]:
            status[RvgStatus._fields.index("feasibility_adjustments")] += 1
        return new

    def _store_reaction(self, x: dict, combined: Reaction, st: RvgState) -> None:
        x["reaction"] = [*combined.dp_WT, combined.omega, *combined.axis, combined.dpsi]
        idx = _POINT_NAMES.index(combined.nearest) if combined.nearest else -1
        x["nearest"] = [*combined.p_WX, float(idx)]
        x["modes"] = [
            float(np.any(combined.dp_WT != 0.0)) if "tip" in self._params.modes else 0.0,
            float(combined.omega > 0.0),
            float(combined.dpsi != 0.0),
        ]
        x["psi_sign"] = st.psi_sign[: self._K]
        x["latched"] = [float(v) for v in st.latched[: self._K]]
        x["tip_dir"] = np.concatenate(
            [d if d is not None else np.full(3, np.nan) for d in st.tip_direction[: self._K]]
        )


def _follow_task(target, task_before, task_now):
    """The target moved with the task: the task's translation, its rotation (applied about
    the tip) and its arm-angle change."""
    p, R, psi = target
    p0, R0, psi0 = task_before
    p1, R1, psi1 = task_now
    dR = exp_matrix(log_matrix(R1 @ R0.T))
    return p + (p1 - p0), dR @ R, psi + (psi1 - psi0)
