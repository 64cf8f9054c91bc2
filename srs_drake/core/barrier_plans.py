"""The path barrier's two planners (systems.path_barrier runs one every plan period).

- ArmAnglePlan: the analytic IK gives, for the task's tip pose, one configuration per arm
  angle psi; candidates are walked outward from the current arm angle in both directions
  (a direction ends where the elbow's clearance of the obstacle's predicted paths would
  fall below what it is now, or below the safety distance, so the plan never asks the
  elbow to swing through the obstacle), each scored by that clearance (capped at
  clear_enough) less psi_cost per radian from the task's arm angle and psi_change_cost
  per radian from the last plan; the best is the planned configuration q_ref (the last
  plan kept unless another scores psi_hysteresis better). The elbow swings, the tip keeps
  its pose. The paths it scores reach plan_horizon ahead (the rows' horizon unless set):
  a plan that looks further than the rows swings the elbow before they take the tip.
- EscapePlan (core.escape_plan's kernels): candidates that move the tip pose as well,
  each rolled out over a short horizon against the obstacle's predicted motion.

Plain Python over the compiled kernels; no Drake system here.
"""

from __future__ import annotations

import math

import numpy as np

from srs_drake.core.barrier_qp import BarrierParams, elbow_clearance, obstacle_paths
from srs_drake.core.damper_qp import ArmAxes
from srs_drake.core.escape_plan import (
    best_escape,
    escape_candidates,
    escape_directions,
    retreat_goals,
    rollout_clearance,
)
from srs_drake.core.ik_common import BRANCHES, IkError
from srs_drake.core.known_world import FIXED_PAIRS, world_contacts
from srs_drake.core.pose import pack_pose, unpack_pose
from srs_drake.core.srs_fk import branch_flags

__all__ = ["ArmAnglePlan", "EscapePlan"]


def _gap(a, b) -> float:
    """The squared joint-space distance of two configurations (rad^2)."""
    return float(np.sum((a - b) ** 2))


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

    def _solve(self, R, p, psi, branch, q):
        """The IK of the pose at arm angle psi on `branch` (hint q); None if out of reach
        or beyond the joint limits (less joint_margin)."""
        try:
            q_c = np.asarray(self.arm.ik_on_branch(R, p, psi, branch, q))
        except (IkError, ArithmeticError):
            return None
        if not (np.all(np.isfinite(q_c)) and np.all(q_c >= self._lo) and np.all(q_c <= self._hi)):
            return None
        return q_c

    def _candidate(self, R, p, psi, branch, q, paths, found):
        """(clearance, q) of the task pose at arm angle psi; None if out of reach, beyond
        the joint limits or with the elbow on the floor. The clearance is the elbow's of
        the predicted paths, and the arm's of the declared boxes."""
        q_c = self._solve(R, p, psi, branch, q)
        if self.p.nearest_branch:  # the other shoulder sign too; the nearer of the two
            other = self._solve(R, p, psi, (-branch[0], branch[1], branch[2]), q)
            if q_c is None or (other is not None and _gap(other, q) < _gap(q_c, q)):
                q_c = other
        if q_c is None:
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
        ahead = P.plan_horizon if P.plan_horizon > 0.0 else P.horizon
        paths = obstacle_paths(points, found, v_o, P.obstacle_speed_max, P.latency + ahead)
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
