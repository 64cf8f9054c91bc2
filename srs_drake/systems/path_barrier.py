"""PathBarrier: srs-drake's controller at the physical limit (method path-barrier).

Two rates, one system:
- the arm-angle plan, every `plan_period`: the analytic IK gives, for the task's tip pose,
  one configuration per arm angle psi; candidates are walked outward from the current
  arm angle in both directions (a direction ends where the elbow's clearance of the
  obstacle's predicted paths would fall below what it is now, or below the safety
  distance, so the plan never asks the elbow to swing through the obstacle), each scored
  by that clearance (capped at clear_enough) less psi_cost per radian from the task's arm
  angle and psi_change_cost per radian from the last plan; the best is the planned
  configuration q_ref (the last plan kept unless another scores psi_hysteresis better).
  The elbow swings, the tip keeps its pose;
- the barrier filter, every `period`: joint accelerations within the arm's acceleration,
  speed and joint-limit budget from the QP of core.barrier_qp (the tip's pose task, a pull
  toward q_ref, and braking-distance barrier rows against each obstacle point's predicted
  path, the floor and the base column), integrated every plant step into the impedance
  controller's desired state and acceleration. If the solver fails, the command brakes
  within the budget (counted).

The obstacle comes from the shared front end's tracker: its points, their use flags and
velocities. Nothing but the tip's task, the arm's limits and the known world (the floor
at floor_height, the arm's own base) is assumed.
"""

from __future__ import annotations

import dataclasses as dc
import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.barrier_qp import (
    BarrierParams,
    DaqpBarrierQp,
    barrier_constants,
    barrier_tick,
    elbow_clearance,
    obstacle_paths,
)
from srs_drake.core.damper_qp import ArmAxes, qp_budget
from srs_drake.core.escape_plan import (
    best_escape,
    escape_candidates,
    escape_directions,
    retreat_goals,
    rollout_clearance,
)
from srs_drake.core.ik_common import BRANCHES, IkError
from srs_drake.core.known_world import FIXED_PAIRS, world_array, world_contacts
from srs_drake.core.pose import POSE_SIZE, pack_pose, unpack_pose
from srs_drake.core.srs_fk import branch_flags
from srs_drake.systems.callback_timing import timed
from srs_drake.systems.joint_command_ports import declare_joint_command_outputs


class BarrierStatus(NamedTuple):
    """The fields of PathBarrier's status port, in port order."""

    solves: float
    infeasible: float  # solves that failed: the command braked
    rows: float  # active barrier rows in the last solve
    min_distance: float  # least distance to a predicted obstacle path (m; inf: none)
    min_world: float  # least distance to the floor or the base column (m)
    relaxed: float  # solves in which a barrier row had to yield (its slack > 0)
    psi_plan: float  # the planned arm angle (rad)


def _wrap(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


class ArmAnglePlan:
    """The arm-angle plan (module docstring): plan(q, task_pose, points, found, v_o,
    psi_last) -> (psi, q_ref)."""

    def __init__(self, arm, radii, params: BarrierParams, world=None):
        self.arm, self.p = arm, params
        self.radii = np.asarray(radii, float)
        self.axes = ArmAxes(arm)
        self._floor = params.floor_height + params.floor_margin
        # the declared boxes (core.known_world): a candidate's clearance counts them too
        self._world = world if world is not None and world[1] > 0 else None
        self._base = np.asarray(arm.p_WB, float)
        lo, hi = np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float)
        self._lo, self._hi = lo + params.joint_margin, hi - params.joint_margin

    def _candidate(self, R, p, psi, branch, q, paths, found):
        """(clearance, q) of the task pose at arm angle psi; None if out of reach, beyond
        the joint limits or with the elbow on the floor. The clearance is the elbow's of
        the predicted paths, and the arm's of the declared boxes."""
        try:
            q_c = np.asarray(self.arm.ik_on_branch(R, p, psi, branch, q))
        except (IkError, ArithmeticError):
            return None
        if not (np.all(np.isfinite(q_c)) and np.all(q_c >= self._lo) and np.all(q_c <= self._hi)):
            return None
        _, _, P, _ = self.axes.at(q_c)
        clearance, height = elbow_clearance(P, self.radii, paths, found, self._floor)
        if height < 0.0:
            return None
        if self._world is not None:  # a box in the way is as near as an obstacle's path
            d = world_contacts(P, self.radii, self._base, self._world)[2]
            clearance = min(clearance, float(d[FIXED_PAIRS:].min()) - self.p.floor_margin)
        return clearance, q_c

    def plan(self, q, task_pose, points, found, v_o, psi_last):
        p_task, R_task, psi_task = unpack_pose(task_pose)
        q = np.asarray(q, float)
        branch = branch_flags(self.arm, q)
        found = np.asarray(found, bool)
        if not found.any():
            hit = self._candidate(R_task, p_task, psi_task, branch, q, np.zeros((0, 2, 3)), found)
            return (psi_task, hit[1]) if hit else (psi_task, q)
        P = self.p
        paths = obstacle_paths(points, found, v_o, P.obstacle_speed_max, P.latency + P.horizon)
        try:
            psi_now = self.arm.arm_angle(q)
        except (IkError, ArithmeticError):  # the arm angle undefined here
            psi_now = psi_task

        def returning(psi):  # between the last plan and the task's arm angle
            a, b = _wrap(psi - psi_task), _wrap(psi_last - psi_task)
            return P.free_return and a * b >= 0.0 and abs(a) <= abs(b)

        def score(psi, clearance):
            change = 0.0 if returning(psi) else P.psi_change_cost * abs(_wrap(psi - psi_last))
            return min(clearance, P.clear_enough) - P.psi_cost * abs(_wrap(psi - psi_task)) - change

        here = self._candidate(R_task, p_task, psi_now, branch, q, paths, found)
        if here is None:  # the task pose is not held at the current arm angle: the task's
            hit = self._candidate(R_task, p_task, psi_task, branch, q, paths, found)
            return (psi_task, hit[1]) if hit else (psi_task, q)
        floor = min(here[0], P.safety_distance)
        best = (score(psi_now, here[0]), psi_now, here[1])
        kept = None
        step = 2.0 * math.pi / P.psi_candidates
        to_task = _wrap(psi_task - psi_now)
        for direction in (1.0, -1.0):
            offsets = [j * step for j in range(1, P.psi_candidates // 2 + 1)]
            if P.free_return and direction * to_task > 0.0:  # the task's own arm angle too
                offsets = sorted([*offsets, abs(to_task)])
            for offset in offsets:
                psi = _wrap(psi_now + direction * offset)
                hit = self._candidate(R_task, p_task, psi, branch, q, paths, found)
                if hit is None or hit[0] < floor:
                    break
                value = score(psi, hit[0])
                if value > best[0]:
                    best = (value, psi, hit[1])
                if abs(_wrap(psi - psi_last)) < 0.5 * step:
                    kept = (value, psi, hit[1])
        if kept is not None and kept[0] > best[0] - P.psi_hysteresis and not returning(best[1]):
            best = kept
        return best[1], best[2]


class EscapePlan:
    """The escape plan (core.escape_plan): plan(q, v, task_pose, points, found, v_o) ->
    (psi, q_ref, the tip pose to hold (13), escaping); it remembers its last choice."""

    def __init__(self, arm, constants, params: BarrierParams):
        self.arm, self.p, self.c = arm, params, constants
        self._floor = params.floor_height + params.floor_margin
        self._pr = np.array(
            [
                params.escape_gain,
                params.escape_damping,
                params.escape_step,
                params.escape_horizon,
                params.latency,
                params.obstacle_speed_max,
                params.escape_speed_scale,
                params.escape_discount,
            ]
        )
        self._lo = np.asarray(arm.q_lower, float) + params.joint_margin
        self._hi = np.asarray(arm.q_upper, float) - params.joint_margin
        self._grid = (
            2.0
            * math.pi
            * np.arange(params.escape_psi_candidates)
            / max(1, params.escape_psi_candidates)
        )
        self.reset()

    def reset(self):
        self.psi_last, self.offset_last, self.goal_last, self.pose_last = None, 0.0, None, None
        self.age = 0.0  # s since an obstacle came into view
        self.held = 0.0  # s the last goal has been kept

    def plan(self, q, v, task_pose, points, found, v_o):
        p_task, R_task, psi_task = unpack_pose(task_pose)
        q = np.asarray(q, float)
        branch = BRANCHES.index(branch_flags(self.arm, q))
        found = np.asarray(found, bool)
        try:
            psi_now = self.arm.arm_angle(q)
        except (IkError, ArithmeticError):
            psi_now = psi_task
        psi_last = psi_task if self.psi_last is None else self.psi_last
        psis = np.r_[psi_task, psi_now, psi_last, _wrap_all(psi_task + self._grid[1:])]
        n_psi = len(psis)
        if not found.any():
            psis = psis[:1]
        directions = escape_directions(points, found, v_o, p_task)
        if not found.any():
            directions = directions[:1]
        lengths = np.r_[0.0, np.full(len(directions) - 1, self.p.escape_offset)]
        offsets = directions * lengths[:, None]
        Q, ok = escape_candidates(
            self.arm.ik_kernel_constants, branch, q, R_task, p_task, psis, offsets
        )
        ok &= np.all((Q >= self._lo) & (Q <= self._hi), axis=1)
        if len(psis) == 1 or not ok.any():
            self.reset()
            return psi_task, Q[0] if ok[0] else q, np.asarray(task_pose, float), False
        P = self.p
        n = len(Q)
        psi_c = np.r_[np.tile(psis, len(directions)), np.zeros(2), psi_last]
        offset_c = np.r_[np.repeat(lengths, n_psi), np.zeros(2), self.offset_last]
        retreats = retreat_goals(
            q,
            self.c,
            points,
            found,
            v_o,
            P.latency + P.escape_horizon,
            P.obstacle_speed_max,
            np.array([1.0, 2.0]) * P.escape_offset,
            self._lo,
            self._hi,
        )
        poses = []
        for r, q_r in enumerate(retreats):
            pose = None
            if np.all(np.isfinite(q_r)):
                try:
                    R_r, p_r = self.arm.tip_pose_matrix(q_r)
                    psi_r = self.arm.arm_angle(q_r)
                    pose = pack_pose(p_r, R_r, psi_r)
                    psi_c[n + r], offset_c[n + r] = psi_r, np.linalg.norm(p_r - p_task)
                except (IkError, ArithmeticError):
                    pose = None
            poses.append(pose)
        goal_last = Q[0] if self.goal_last is None else self.goal_last
        Q = np.vstack([Q, np.nan_to_num(retreats), goal_last])
        ok = np.r_[ok, [pose is not None for pose in poses], self.goal_last is not None]
        pr = self._pr.copy()
        if self.age >= P.escape_young:
            pr[6] = 1.0
        self.age += P.plan_period
        costs = np.array(
            [
                P.clear_enough,
                P.psi_cost,
                P.offset_cost,
                P.psi_change_cost,
                P.psi_hysteresis,
                psi_task,
                psi_last,
                self.offset_last,
                P.escape_weight,
            ]
        )
        best, _, _ = best_escape(
            q,
            np.asarray(v, float),
            Q,
            ok,
            psi_c,
            offset_c,
            self.c,
            points,
            found,
            v_o,
            pr,
            self._floor,
            P.escape_react,
            costs,
        )
        kept = len(Q) - 1
        if best != kept and ok[kept] and self.held < P.escape_dwell:
            # Within the dwell a new goal replaces the last only if the last one's rollout
            # collides and the new one's does not.
            args = (self.c, points, found, v_o, pr, self._floor, P.escape_react, 1.0)
            v_arr = np.asarray(v, float)
            last_least = rollout_clearance(q, v_arr, Q[kept], *args)[0]
            if last_least >= 0.0 or rollout_clearance(q, v_arr, Q[best], *args)[0] < 0.0:
                best = kept
        self.held = self.held + P.plan_period if best == kept else 0.0
        psi = float(psi_c[best])
        if best < n:
            direction = best // n_psi
            pose = pack_pose(p_task + offsets[direction], R_task, psi)
        elif best < n + len(poses):  # a retreat: the tip where the retreat puts it
            pose = poses[best - n]
        else:  # the last plan kept
            pose = self.pose_last
        self.psi_last, self.offset_last = psi, float(offset_c[best])
        self.goal_last, self.pose_last = Q[best].copy(), pose
        escaping = self.offset_last > 0.0 or abs(_wrap(psi - psi_task)) > 1e-9
        return psi, Q[best], pose, escaping


def _wrap_all(x):
    return (np.asarray(x) + math.pi) % (2.0 * math.pi) - math.pi


class PathBarrier(LeafSystem):
    """The path barrier as a system (module docstring).

    .. pydrake_system::

        name: PathBarrier
        input_ports:
        - arm_state
        - task_pose
        - obstacle_points
        - obstacle_found
        - obstacle_velocity
        output_ports:
        - desired_state
        - desired_acceleration
        - pose_command
        - status

    arm_state [q, v] (14); obstacle_points 3 k, obstacle_found k and obstacle_velocity
    3 k (the tracker's); desired_state [q_d, v_d], desired_acceleration a_d; pose_command
    the tip pose and arm angle of q_d (13); status the fields of BarrierStatus.
    """

    def __init__(
        self,
        arm,
        q0,
        params: BarrierParams,
        *,
        radii,
        num_points,
        votg,
        time_step,
        boxes=(),
        cameras=(),
    ):
        super().__init__()
        params.validate()
        self._arm, self._p, self._h = arm, params, float(time_step)
        # The declared boxes: a world row per segment and box (the floor and the base
        # column have their own rows).
        self._world = world_array(params.floor_height, boxes)
        self._k = k = int(num_points)
        self._radii = np.asarray(radii, float)
        self.v_max, self.a_max = qp_budget(arm, params)
        v_tip = (votg.position_v_max, votg.orientation_v_max)
        # The cameras' positions: a link behind a seen point along their rays counts as
        # up to hidden_depth closer (core.barrier_qp).
        self._constants = barrier_constants(
            arm, radii, self.v_max, self.a_max, params, v_tip, cameras
        )
        # While the escape plan moves the arm, the pull toward its goal is the rollout's
        # law (kp = null_gain x null_damping, kd = null_damping), and the tip's speed
        # toward the goal's pose is bounded by escape_tip_speed times the task's bound
        # (the budget is the q-dd box's either way).
        escape = dc.replace(
            params,
            null_gain=params.escape_gain / params.escape_damping,
            null_damping=params.escape_damping,
        )
        v_escape = tuple(params.escape_tip_speed * x for x in v_tip)
        self._escape_constants = barrier_constants(
            arm, radii, self.v_max, self.a_max, escape, v_escape, cameras
        )
        self._qp = DaqpBarrierQp(
            k,
            params.velocity_cost,
            params.null_cost,
            params.task_cost,
            params.slack_cost,
            params.world_slack_cost,
            len(boxes),
        )
        self._plan = ArmAnglePlan(arm, radii, params, self._world)
        self._escape = EscapePlan(arm, self._constants, params) if params.plan == "escape" else None
        q0 = np.asarray(q0, float)
        try:
            psi0 = arm.arm_angle(q0)
        except (IkError, ArithmeticError):
            psi0 = 0.0
        status0 = [0.0, 0.0, 0.0, math.inf, math.inf, 0.0]  # BarrierStatus but psi_plan
        self._groups = {
            "q_d": self.DeclareDiscreteState(BasicVector(q0.copy())),
            "v_d": self.DeclareDiscreteState(BasicVector(np.zeros(7))),
            "a_d": self.DeclareDiscreteState(BasicVector(np.zeros(7))),
            "qdd": self.DeclareDiscreteState(BasicVector(np.zeros(7))),
            "q_ref": self.DeclareDiscreteState(BasicVector(q0.copy())),
            "status": self.DeclareDiscreteState(BasicVector(status0)),
            # Its own group: the plan and the solve may both update at one time.
            "psi_plan": self.DeclareDiscreteState(BasicVector([psi0])),
            # The escape plan's tip pose to hold and whether it is escaping.
            "plan_pose": self.DeclareDiscreteState(BasicVector(np.zeros(POSE_SIZE))),
            "escaping": self.DeclareDiscreteState(BasicVector([0.0])),
        }
        self._state = self.DeclareVectorInputPort("arm_state", 14)
        self._task = self.DeclareVectorInputPort("task_pose", POSE_SIZE)
        self._points = self.DeclareVectorInputPort("obstacle_points", 3 * k)
        self._found = self.DeclareVectorInputPort("obstacle_found", k)
        self._velocity = self.DeclareVectorInputPort("obstacle_velocity", 3 * k)
        self.DeclarePeriodicDiscreteUpdateEvent(params.plan_period, 0.0, self._replan)
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._solve)
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._integrate)
        g = self._groups
        declare_joint_command_outputs(self, arm, g)
        self.DeclareVectorOutputPort(
            "status",
            len(BarrierStatus._fields),
            self._calc_status,
            {self.discrete_state_ticket(g["status"]), self.discrete_state_ticket(g["psi_plan"])},
        )

    def _calc_status(self, context, output):
        g = self._groups
        status = context.get_discrete_state(g["status"]).value()
        psi = context.get_discrete_state(g["psi_plan"]).value()
        output.SetFromVector(np.concatenate([status, psi]))

    def _inputs(self, context):
        k = self._k
        x = np.asarray(self._state.Eval(context))
        points = np.asarray(self._points.Eval(context)).reshape(k, 3)
        found = np.asarray(self._found.Eval(context)) > 0.5
        v_o = np.asarray(self._velocity.Eval(context)).reshape(k, 3)
        return x, points, found, v_o

    @timed
    def _replan(self, context, state):
        g = self._groups
        x, points, found, v_o = self._inputs(context)
        if not np.all(np.isfinite(x)):
            return
        task = np.asarray(self._task.Eval(context), float)
        if self._escape is not None:
            v = context.get_discrete_state(g["v_d"]).value()
            psi, q_ref, pose, escaping = self._escape.plan(x[:7], v, task, points, found, v_o)
            state.set_value(g["plan_pose"], pose)
            state.set_value(g["escaping"], [float(escaping)])
        else:
            psi_last = context.get_discrete_state(g["psi_plan"]).value()[0]
            psi, q_ref = self._plan.plan(x[:7], task, points, found, v_o, psi_last)
        state.set_value(g["q_ref"], q_ref)
        state.set_value(g["psi_plan"], [psi])

    @timed
    def _solve(self, context, state):
        g = self._groups
        x, points, found, v_o = self._inputs(context)
        v = context.get_discrete_state(g["v_d"]).value().copy()
        status = BarrierStatus(*context.get_discrete_state(g["status"]).value(), 0.0)
        ok, rows, d_obs, d_world, relaxed = False, 0, math.inf, math.inf, False
        if np.all(np.isfinite(x)):
            q_ref = context.get_discrete_state(g["q_ref"]).value()
            task = np.asarray(self._task.Eval(context), float)
            constants = self._constants
            if self._escape is not None and context.get_discrete_state(g["escaping"]).value()[0]:
                task = context.get_discrete_state(g["plan_pose"]).value().copy()
                constants = self._escape_constants
            rows, d_obs, d_world = barrier_tick(
                x[:7],
                v,
                task,
                np.asarray(q_ref, float),
                points,
                found,
                v_o,
                constants,
                *self._qp.problem,
                self._world,
            )
            qdd, sigma, ok = self._qp.solve()
            relaxed = bool(ok and rows and sigma.max() > 1e-6)
        if not ok:  # brake toward rest within the budget
            qdd = np.clip(-v / self._p.period, -self.a_max, self.a_max)
        state.set_value(g["qdd"], qdd)
        state.set_value(
            g["status"],
            [
                status.solves + 1,
                status.infeasible + (not ok),
                rows,
                d_obs,
                d_world,
                status.relaxed + relaxed,
            ],
        )

    def _integrate(self, context, state):
        """The held acceleration integrated into v_d and q_d (the speed kept within
        v_max)."""
        g, h = self._groups, self._h
        q_d = context.get_discrete_state(g["q_d"]).value()
        v_d = context.get_discrete_state(g["v_d"]).value()
        a = context.get_discrete_state(g["qdd"]).value()
        v_next = np.clip(v_d + a * h, -self.v_max, self.v_max)
        state.set_value(g["a_d"], (v_next - v_d) / h)
        state.set_value(g["v_d"], v_next)
        state.set_value(g["q_d"], q_d + v_next * h)
