"""PathBarrier: srs-drake's controller at the physical limit (method path-barrier).

Two rates, one system:
- the plan, every `plan_period` (core.barrier_plans): the arm-angle plan walks the
  analytic IK's configurations of the task's tip pose over the arm angle psi and picks the
  one whose elbow keeps clearest of the obstacle's predicted paths, near the task's arm
  angle and the last plan (the escape plan, `plan: escape`, may move the tip too): the
  planned configuration q_ref. The elbow swings, the tip keeps its pose;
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

from srs_drake.core.barrier_plans import ArmAnglePlan, EscapePlan
from srs_drake.core.barrier_qp import (
    BarrierParams,
    DaqpBarrierQp,
    barrier_constants,
    barrier_tick,
)
from srs_drake.core.damper_qp import qp_budget
from srs_drake.core.ik_common import IkError
from srs_drake.core.known_world import world_array
from srs_drake.core.pose import POSE_SIZE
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
            params.early_slack_cost if params.late_share > 0.0 else None,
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
