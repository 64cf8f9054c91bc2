"""ReactionVectorGenerator: the RVG as a periodic (120 ms) Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.callback_timing import timed
from srs_drake.core.feasibility import feasible_target
from srs_drake.core.pose import POSE_SIZE, pack_pose, pose_problem, unpack_pose
from srs_drake.core.reaction import (
    Reaction,
    RvgParams,
    RvgState,
    arm_threat_distance,
    combine_reactions,
    reaction,
    scale_reaction,
    update_target,
)
from srs_drake.core.so3 import exp_matrix, log_matrix

_POINT_NAMES = ("P", "E", "A", "W")


class ReactionVectorGenerator(LeafSystem):
    """Turns the closest obstacle point(s) into a new pose target, every 120 ms (and, with
    trigger="event", also on each new camera frame while the threat rises).

    On each update it computes the arm's representative points S, P, E, A, W, T from the
    measured joint positions, the reaction (RV_T, R_theta, delta psi; reaction.md) to each
    obstacle point reported as found, combines them with the weights K, applies eq. (9)
    with the attraction lambda toward the task pose, and makes the result IK-feasible on
    the task configuration's branch along the vOTG's path from its current command. The
    initial target is the task pose. A found point with NaN is dropped and counted. When
    the task pose moves (a task_pose input that changes), the previous target first moves
    with it (the same translation, rotation and arm-angle change), so that eq. (9) acts on
    the offset from the task; a constant task leaves eq. (9) exactly as printed.

    trigger="event" [ext] adds an update frame_offset after each camera frame (the
    extractor's output) whenever the nearest found obstacle point is closer to the arm's
    skeleton S-E-W-T than at the previous update and within the reaction's cut-off; each
    update then applies the elapsed share of a period of the reaction (and of lambda), so
    the reaction per second is the periodic one's and only its latency changes.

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
    target). Outputs: pose_target (13); reaction [RV_T (3), omega, axis (3), delta psi];
    nearest_point [p_WX (3), index of X in (P, E, A, W) or -1]; active_modes [tip, wrist,
    arm] (1 where the last update moved that part); status [updates, updates with an
    obstacle, rejected points, feasibility adjustments, event-triggered updates].
    """

    def __init__(
        self,
        arm,
        q_task,
        params: RvgParams | None = None,
        period: float = 0.12,
        num_points: int = 1,
        trigger: str = "periodic",
        frame_period: float = 1.0 / 30.0,
        frame_offset: float = 2e-3,
    ):
        super().__init__()
        self._arm = arm
        self._params = params or RvgParams()
        self._period = float(period)
        if not self._period > 0.0:
            raise ValueError(f"period must be > 0, got {period}")
        self._K = int(num_points)
        if self._K < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        self._weights = self._params.weights_for(self._K)
        if trigger not in ("periodic", "event"):
            raise ValueError(f"trigger must be 'periodic' or 'event', got {trigger!r}")
        self._trigger = trigger
        self._d_cut = self._params.cutoff_distance()
        q_task = np.asarray(q_task, float)
        self._branch = arm.branch(q_task)
        R, p = arm.tip_pose_matrix(q_task)
        self._task = pack_pose(p, R, arm.arm_angle(q_task))
        K = self._K
        # State layout.
        self._sl = {}
        sizes = [
            ("target", POSE_SIZE),
            ("reaction", 8),
            ("nearest", 4),
            ("modes", 3),
            ("psi_sign", K),
            ("latched", K),
            ("tip_dir", 3 * K),
            ("status", 5),
            ("task_last", POSE_SIZE),
            ("t_last", 1),
            ("threat", 1),
        ]
        start = 0
        for name, n in sizes:
            self._sl[name] = slice(start, start + n)
            start += n
        x0 = np.zeros(start)
        x0[self._sl["target"]] = self._task
        x0[self._sl["nearest"]] = [0.0, 0.0, 0.0, -1.0]
        x0[self._sl["tip_dir"]] = np.nan  # no previous tip direction
        x0[self._sl["task_last"]] = self._task
        x0[self._sl["t_last"]] = -self._period  # the first update applies a full period
        x0[self._sl["threat"]] = np.inf
        self._state = self.DeclareDiscreteState(BasicVector(x0))
        self._points = self.DeclareVectorInputPort("obstacle_points", 3 * K)
        self._found = self.DeclareVectorInputPort("obstacle_found", K)
        self._arm_state = self.DeclareVectorInputPort("arm_state", 14)
        self._task_in = self.DeclareVectorInputPort("task_pose", POSE_SIZE)
        self._command = self.DeclareVectorInputPort("pose_command", POSE_SIZE)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        if trigger == "event":
            if not (frame_period > 0.0 and 0.0 <= frame_offset < frame_period):
                raise ValueError("needs frame_period > 0 and 0 <= frame_offset < frame_period")
            self.DeclarePeriodicDiscreteUpdateEvent(
                float(frame_period), float(frame_offset), self._on_frame
            )
        xd = {self.xd_ticket()}
        for name, n in (
            ("pose_target", POSE_SIZE),
            ("reaction", 8),
            ("nearest_point", 4),
            ("active_modes", 3),
            ("status", 5),
        ):
            key = {
                "pose_target": "target",
                "nearest_point": "nearest",
                "active_modes": "modes",
            }.get(name, name)
            self.DeclareVectorOutputPort(name, n, self._slice_output(key), xd)

    @property
    def period(self) -> float:
        return self._period

    @property
    def params(self) -> RvgParams:
        return self._params

    @property
    def branch(self):
        return self._branch

    @property
    def trigger(self) -> str:
        return self._trigger

    def _slice_output(self, key):
        sl = self._sl[key]

        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(self._state).value()[sl])

        return calc

    def _rvg_state(self, x) -> RvgState:
        K = self._K
        st = RvgState()
        st.psi_sign = [int(v) for v in x[self._sl["psi_sign"]]]
        st.latched = [bool(v) for v in x[self._sl["latched"]]]
        dirs = np.asarray(x[self._sl["tip_dir"]]).reshape(K, 3)
        st.tip_direction = [None if np.isnan(d).any() else d.copy() for d in dirs]
        return st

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
        x = context.get_discrete_state(self._state).value()
        q = np.asarray(self._arm_state.Eval(context))[:7]
        if not np.all(np.isfinite(q)):
            return
        d = self._threat(context, self._arm.points(q))
        if d < self._d_cut and d < x[self._sl["threat"]][0]:
            self._update(context, discrete_state, True)

    @timed
    def _update(self, context, discrete_state, event: bool = False):
        x = np.array(context.get_discrete_state(self._state).value())
        sl = self._sl
        status = x[sl["status"]]
        status[0] += 1
        status[4] += float(event)
        q = np.asarray(self._arm_state.Eval(context))[:7]
        now = context.get_time()
        fraction = min(1.0, (now - x[sl["t_last"]][0]) / self._period)
        task = self._task
        if self._task_in.HasValue(context):
            t = self._task_in.Eval(context)
            if pose_problem(t) is None:
                task = np.array(t)
        task_pose = unpack_pose(task)
        last = unpack_pose(x[sl["target"]])  # the last target: feasible
        previous = last
        task_before = x[sl["task_last"]].copy()
        if not np.array_equal(task, task_before):
            previous = _follow_task(last, unpack_pose(task_before), task_pose)
        x[sl["task_last"]] = task
        command = last
        if self._command.HasValue(context):
            c = self._command.Eval(context)
            if pose_problem(c) is None:
                command = unpack_pose(c)
        if not np.all(np.isfinite(q)):  # no measurement: keep the target (and the task it is on)
            x[sl["task_last"]] = task_before
            discrete_state.get_mutable_vector(self._state).SetFromVector(x)
            return
        x[sl["t_last"]] = now
        pts = self._arm.points(q)
        x[sl["threat"]] = self._threat(context, pts)
        R_meas, _ = self._arm.tip_pose_matrix(q)
        st = self._rvg_state(x)
        st.ensure(self._K)
        points = np.asarray(self._points.Eval(context)).reshape(self._K, 3)
        found = np.asarray(self._found.Eval(context))
        reactions, weights = [], []
        for k in range(self._K):
            if not found[k] > 0.5:
                continue
            if not np.all(np.isfinite(points[k])):
                status[2] += 1  # a NaN from the sensor is "no obstacle", counted
                continue
            reactions.append(reaction(pts, R_meas, points[k], self._params, st, index=k))
            weights.append(self._weights[k])
        if reactions:
            status[1] += 1
            combined = combine_reactions(reactions, weights, self._params)
        else:
            combined = Reaction.none()
            for k in range(self._K):  # no obstacle: release the psi sign latches
                st.latched[k] = False
        lam = self._params.attraction
        if fraction < 1.0:
            lam = 1.0 - (1.0 - lam) ** fraction
        candidate = update_target(previous, scale_reaction(combined, fraction), task_pose, lam)
        moved = not (
            np.array_equal(candidate[0], last[0])
            and np.array_equal(candidate[1], last[1])
            and candidate[2] == last[2]
        )
        new = last
        if moved:
            # From the last target, which is feasible (the task-shifted one need not be:
            # the task may carry an offset target out of reach).
            new, factor = feasible_target(
                self._arm, self._branch, q, command, last, candidate, self._params
            )
            if factor != 1.0 or new[2] != candidate[2]:
                status[3] += 1
        x[sl["target"]] = pack_pose(*new)
        x[sl["reaction"]] = [*combined.dp_WT, combined.omega, *combined.axis, combined.dpsi]
        idx = _POINT_NAMES.index(combined.nearest) if combined.nearest else -1
        x[sl["nearest"]] = [*combined.p_WX, float(idx)]
        x[sl["modes"]] = [
            float(np.any(combined.dp_WT != 0.0)) if "tip" in self._params.modes else 0.0,
            float(combined.omega > 0.0),
            float(combined.dpsi != 0.0),
        ]
        x[sl["psi_sign"]] = st.psi_sign[: self._K]
        x[sl["latched"]] = [float(v) for v in st.latched[: self._K]]
        x[sl["tip_dir"]] = np.concatenate(
            [d if d is not None else np.full(3, np.nan) for d in st.tip_direction[: self._K]]
        )
        x[sl["status"]] = status
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)


def _follow_task(target, task_before, task_now):
    """The target moved with the task: the task's translation, its rotation (applied about
    the tip) and its arm-angle change."""
    p, R, psi = target
    p0, R0, psi0 = task_before
    p1, R1, psi1 = task_now
    dR = exp_matrix(log_matrix(R1 @ R0.T))
    return p + (p1 - p0), dR @ R, psi + (psi1 - psi0)
