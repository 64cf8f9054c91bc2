"""AnalyticIk: the pose command (p_WT, R_WT, psi) to joint commands, at 1 kHz."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from srs_drake.core.callback_timing import timed
from srs_drake.core.kinematics import IkError
from srs_drake.core.pose import POSE_SIZE
from srs_drake.core.so3 import rotation_error

# Status codes of the last tick.
OK, HOLD_BAD_INPUT, HOLD_NO_SOLUTION, HOLD_LIMITS, HOLD_JUMP = 0, 1, 2, 3, 4


class AnalyticIk(LeafSystem):
    """Joint commands from the vOTG's pose command by the analytic S-R-S IK (1 kHz).

    Its outputs are the IK of the current pose command on the branch of the initial
    configuration, nearest to the previous joint command, with v_d and a_d the exact
    first and second differences of the emitted q_d (consistent with the command stream);
    the periodic update (every `period`) stores the emitted command, so the next solve
    starts from it. Where no in-limits solution exists (out of reach, singular
    reference, beyond a joint limit, a joint jump of more than `max_joint_step` rad in
    one tick), or the command is NaN or not a rotation, it holds the last safe q_d with
    v_d = a_d = 0, outputs speed_scale 0 so that VectorOtg stops, and counts the event.
    Otherwise speed_scale is the joint-speed governor's (votg.md section 4a): with
    r = max_i |dq_i| / (v_limit_i dt) of the step being emitted and g the growth of r on
    the last unscaled step (what the vOTG's next acceleration step will add), it is
    (0.98 - g) / r when r + g > 1 (0.98 / r for a steady r, the formula of votg.md), else
    1; VectorOtg applies it on its next tick. It never emits NaN.

    The outputs depend on the pose_command input (direct feedthrough; VectorOtg's output
    is its state, so the loop through speed_scale has no algebraic cycle).

    .. pydrake_system::

        name: AnalyticIk
        input_ports:
        - pose_command
        output_ports:
        - desired_state
        - desired_acceleration
        - speed_scale
        - status

    desired_state is [q_d, v_d] (14), desired_acceleration a_d (7); status is
    [failures, code (0 ok, 1 bad input, 2 no solution, 3 limits, 4 jump), joint-speed
    ratio r of the step, governed ticks] for the step being emitted (the counts include
    it).
    """

    def __init__(
        self,
        arm,
        q0,
        period: float = 1e-3,
        max_joint_step: float = 0.25,
        governor_margin: float = 0.98,
    ):
        super().__init__()
        q0 = np.asarray(q0, float)
        if q0.shape != (7,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be 7 finite joint angles, got {q0!r}")
        if not arm.within_limits(q0):
            raise ValueError("q0 is outside the arm's joint limits")
        self._period = float(period)
        if not self._period > 0.0:
            raise ValueError(f"period must be > 0, got {period}")
        self._arm = arm
        self._branch = arm.branch(q0)
        self._max_step = float(max_joint_step)
        self._margin = float(governor_margin)
        self._lo, self._hi = arm.q_lower.copy(), arm.q_upper.copy()
        self._v_lim_dt = (arm.velocity_limits * self._period).tolist()
        self._lo_list, self._hi_list = self._lo.tolist(), self._hi.tolist()
        # State (the last emitted step): q_d, v_d, a_d, speed_scale, failures, code,
        # ratio, governed ticks, and the ratio growth of the last unscaled step.
        x0 = np.concatenate([q0, np.zeros(14), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
        self._state = self.DeclareDiscreteState(BasicVector(x0))
        self._command = self.DeclareVectorInputPort("pose_command", POSE_SIZE)
        self._step = self.DeclareCacheEntry(
            description="ik_step",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros(27)), calc=self._calc_step
            ),
            prerequisites_of_calc={self._command.ticket(), self.xd_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        deps = {self._step.ticket()}
        self.DeclareVectorOutputPort("desired_state", 14, self._slice(0, 14), deps)
        self.DeclareVectorOutputPort("desired_acceleration", 7, self._slice(14, 21), deps)
        self.DeclareVectorOutputPort("speed_scale", 1, self._slice(21, 22), deps)
        self.DeclareVectorOutputPort("status", 4, self._slice(22, 26), deps)

    @property
    def branch(self):
        return self._branch

    @property
    def period(self) -> float:
        return self._period

    def _slice(self, a, b):
        def calc(context, output):
            output.SetFromVector(self._step.Eval(context)[a:b])

        return calc

    def _solve(self, command, q_prev):
        """(q, code): the new joint command (a list), or None with the reason."""
        c = command.tolist()
        total = sum(c)
        if total - total != 0.0 or not rotation_error(c[3:12]) <= 1e-6:
            return None, HOLD_BAD_INPUT
        try:
            q = self._arm.ik_on_branch(
                np.asarray(c[3:12]).reshape(3, 3),
                np.asarray(c[0:3]),
                c[12],
                self._branch,
                q_prev,
            )
        except IkError:
            return None, HOLD_NO_SOLUTION
        lo, hi, jump = self._lo_list, self._hi_list, self._max_step
        for x, a, b, h in zip(q, lo, hi, q_prev):
            if not a <= x <= b:
                return None, HOLD_LIMITS
            if not -jump <= x - h <= jump:
                return None, HOLD_JUMP
        return q, OK

    @timed
    def _calc_step(self, context, abstract_value):
        x = context.get_discrete_state(self._state).value().tolist()
        q_prev, v_prev = x[0:7], x[7:14]
        failures, governed = x[22], x[25]
        try:
            q, code = self._solve(self._command.Eval(context), q_prev)
        except RuntimeError:  # pose_command unconnected
            q, code = None, HOLD_BAD_INPUT
        if q is None:
            x[7:21] = [0.0] * 14  # hold q_d with v_d = a_d = 0
            x[21] = 0.0  # and stop the vOTG
            x[22:26] = [failures + 1, code, 0.0, governed]
        else:
            inv = 1.0 / self._period
            v = [(a - b) * inv for a, b in zip(q, q_prev)]
            ratio = max(abs(a - b) / lim for a, b, lim in zip(q, q_prev, self._v_lim_dt))
            # The vOTG adds up to one acceleration step on top of the scaled velocity: its
            # size in joint-speed ratio is the growth measured on the last unscaled step
            # (a scaled step hides it). Scale so that r + growth lands on the margin
            # (0.98 / r, as in votg.md, when r is steady).
            growth = max(0.0, ratio - x[24]) if x[21] == 1.0 else x[26]
            x[26] = growth
            scale = 1.0
            if ratio + growth > 1.0:
                scale = min(1.0, max(0.0, (self._margin - growth) / ratio))
                governed += 1
            x[0:7], x[7:14] = q, v
            x[14:21] = [(a - b) * inv for a, b in zip(v, v_prev)]
            x[21] = scale
            x[22:26] = [failures, OK, ratio, governed]
        abstract_value.set_value(np.array(x))

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(self._step.Eval(context))
