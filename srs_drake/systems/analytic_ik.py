"""AnalyticIk: the pose command (p_WT, R_WT, psi) to joint commands, at 1 kHz."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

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
    Otherwise speed_scale is the joint-speed governor's (core.pose_otg): with
    r = max_i |dq_i| / (v_limit_i dt) of the step being emitted and g the growth of r on
    the last unscaled step (what the vOTG's next acceleration step will add), it is
    (0.98 - g) / r when r + g > 1 (0.98 / r for a steady r: the next step stays 2 % under
    every joint's limit), else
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

    desired_state is [q_d, v_d] (14), desired_acceleration a_d (7); status has the
    fields of AnalyticIkStatus.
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
        # State: the last emitted step, in named groups.
        zeros = np.zeros(7)
        self._groups = {
            "q_d": self.DeclareDiscreteState(BasicVector(q0)),
            "v_d": self.DeclareDiscreteState(BasicVector(zeros)),
            "a_d": self.DeclareDiscreteState(BasicVector(zeros)),
            # speed_scale, joint-speed ratio, and the ratio growth of the last unscaled step
            "governor": self.DeclareDiscreteState(BasicVector(np.array([1.0, 0.0, 0.0]))),
            # failures, code, governed ticks
            "counters": self.DeclareDiscreteState(BasicVector(np.zeros(3))),
        }
        self._command = self.DeclareVectorInputPort("pose_command", POSE_SIZE)
        self._step = self.DeclareCacheEntry(
            description="ik_step",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(IkStep.initial(q0)), calc=self._calc_step
            ),
            prerequisites_of_calc={self._command.ticket(), self.xd_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        deps = {self._step.ticket()}
        for name, size, calc in (
            ("desired_state", 14, lambda s: s.q + s.v),
            ("desired_acceleration", 7, lambda s: s.a),
            ("speed_scale", 1, lambda s: [s.speed_scale]),
            ("status", len(AnalyticIkStatus._fields), lambda s: list(s.status())),
        ):
            self.DeclareVectorOutputPort(name, size, self._output(calc), deps)

    @property
    def period(self) -> float:
        return self._period

    def _output(self, field_of_step):
        def calc(context, output):
            output.SetFromVector(field_of_step(self._step.Eval(context)))

        return calc

    def _solve(self, command, q_prev):
        """(q, code): the new joint command (a list), or None with the reason."""
        c = command.tolist()
        total = sum(c)
        if total - total != 0.0 or not rotation_error(c[3:12]) <= 1e-6:
            return None, HOLD_BAD_INPUT
        try:
            q = self._arm.ik_on_branch(
                command[3:12].reshape(3, 3),
                command[0:3],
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

    def _last_step(self, context) -> IkStep:
        def group(name):
            return context.get_discrete_state(self._groups[name]).value().tolist()

        scale, ratio, growth = group("governor")
        failures, code, governed = group("counters")
        return IkStep(
            group("q_d"), group("v_d"), group("a_d"), scale, failures, code, ratio, governed, growth
        )

    @timed
    def _calc_step(self, context, abstract_value):
        last = self._last_step(context)
        q_prev, v_prev = last.q, last.v
        if self._command.HasValue(context):
            q, code = self._solve(self._command.Eval(context), q_prev)
        else:
            q, code = None, HOLD_BAD_INPUT
        if q is None:  # hold q_d with v_d = a_d = 0, and stop the vOTG
            step = IkStep(
                q_prev,
                [0.0] * 7,
                [0.0] * 7,
                0.0,
                last.failures + 1,
                code,
                0.0,
                last.governed,
                last.growth,
            )
        else:
            inv = 1.0 / self._period
            v = [(a - b) * inv for a, b in zip(q, q_prev)]
            ratio = max(abs(a - b) / lim for a, b, lim in zip(q, q_prev, self._v_lim_dt))
            # The vOTG adds up to one acceleration step on top of the scaled velocity: its
            # size in joint-speed ratio is the growth measured on the last unscaled step
            # (a scaled step hides it). Scale so that r + growth lands on the margin
            # (0.98 / r when r is steady).
            growth = max(0.0, ratio - last.ratio) if last.speed_scale == 1.0 else last.growth
            scale, governed = 1.0, last.governed
            if ratio + growth > 1.0:
                scale = min(1.0, max(0.0, (self._margin - growth) / ratio))
                governed += 1
            a = [(x - y) * inv for x, y in zip(v, v_prev)]
            step = IkStep(list(q), v, a, scale, last.failures, OK, ratio, governed, growth)
        abstract_value.set_value(step)

    def _update(self, context, discrete_state):
        s = self._step.Eval(context)
        g = self._groups
        discrete_state.set_value(g["q_d"], s.q)
        discrete_state.set_value(g["v_d"], s.v)
        discrete_state.set_value(g["a_d"], s.a)
        discrete_state.set_value(g["governor"], [s.speed_scale, s.ratio, s.growth])
        discrete_state.set_value(g["counters"], [s.failures, s.code, s.governed])


@dataclass
class IkStep:
    """The step AnalyticIk emits: joint commands, the governor's speed scale and counters."""

    q: list  # q_d (7)
    v: list  # v_d (7): the first difference of q_d
    a: list  # a_d (7): the second difference
    speed_scale: float
    failures: float  # ticks held so far (this one included)
    code: float  # OK or the HOLD_* reason of this tick
    ratio: float  # joint-speed ratio r of this step
    governed: float  # ticks the governor has slowed so far
    growth: float  # the ratio growth of the last unscaled step

    @staticmethod
    def initial(q0) -> IkStep:
        return IkStep(list(q0), [0.0] * 7, [0.0] * 7, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def status(self) -> AnalyticIkStatus:
        return AnalyticIkStatus(self.failures, self.code, self.ratio, self.governed)


class AnalyticIkStatus(NamedTuple):
    """The fields of AnalyticIk's status port, in port order (for the step being emitted;
    the counts include it)."""

    failures: float
    code: float  # 0 ok, 1 bad input, 2 no solution, 3 limits, 4 jump
    joint_speed_ratio: float
    governed_ticks: float
