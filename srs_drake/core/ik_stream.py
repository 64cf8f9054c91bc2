"""One tick of the joint-command stream of AnalyticIk, as one compiled kernel.

Given the pose command x = (p_WT, R_WT, psi) of this tick and the step emitted on the last
tick, `ik_tick` writes the step to emit now:

- the command is refused (bad input) if any of its 13 numbers is NaN or inf (or their sum
  overflows) or its rotation is off orthonormal by more than 1e-6;
- q is the IK of the command on the branch of the initial configuration, nearest to the
  last solution (srs_ik.solve_pose with the hint); no solution, a joint beyond its limits
  or a joint step from the last solution beyond max_joint_step hold: every joint brakes
  to rest within its acceleration budget (q moves on by what it takes to stop, then
  stays), speed scale 0, the failure counted with its reason; the tick after a hold
  catches up with the IK again through the budget below;
- otherwise v and a are the exact first and second differences of q, r = max_i |dq_i| /
  (v_limit_i dt) and g the growth of r on the last unscaled step; the speed scale is
  (margin - g) / r when r + g > 1 (clamped into [0, 1]), else 1;
- the joint acceleration budget: when following the IK solution x exactly would take a
  joint's acceleration beyond its limit, every joint instead takes the corrected vOTG's
  tick (core.votg.tick1) toward x in the frame that moves with x (its last step u = x -
  x_last as the feed-forward): |a_i| stays within a_limit_i, the joint speed within its
  limit, and the joint catches up with x without overshoot once x slows down. No joint
  runs toward a position limit faster than it could stop before it within the budget
  (a step that would counts as beyond the budget and is cut to that speed). q_d then
  lags the command (the tip deviates: the budget is physical), and the tick is counted.
  While nothing binds, q = x exactly.

The step is one float vector (layout below), so that AnalyticIk keeps it in a zero-order
hold and every tick costs one compiled call. A step whose STARTED entry is 0 (the hold's
all-zero default) stands for the initial configuration at rest.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from srs_drake.core import srs_ik
from srs_drake.core.checks import offsets
from srs_drake.core.so3 import compiled_rotation_error
from srs_drake.core.votg import ARRIVED, tick1

# Status codes of a tick.
OK, HOLD_BAD_INPUT, HOLD_NO_SOLUTION, HOLD_LIMITS, HOLD_JUMP = 0, 1, 2, 3, 4


# The layout of a step: what AnalyticIk holds and outputs, in the order of its ports
# (desired_state = q, v; desired_acceleration = a; speed_scale; status = failures ..
# governed; growth and started stay inside).
STEP_LAYOUT = (
    ("q", 7),
    ("v", 7),
    ("a", 7),
    ("scale", 1),
    ("failures", 1),
    ("code", 1),
    ("ratio", 1),
    ("governed", 1),
    ("limited", 1),
    ("growth", 1),
    ("started", 1),
    ("x", 7),
)
_STEP, STEP_SIZE = offsets(STEP_LAYOUT)
Q, V, A, SCALE = _STEP["q"], _STEP["v"], _STEP["a"], _STEP["scale"]
FAILURES, CODE, RATIO = _STEP["failures"], _STEP["code"], _STEP["ratio"]
GOVERNED, GROWTH, STARTED = _STEP["governed"], _STEP["growth"], _STEP["started"]
LIMITED, X = _STEP["limited"], _STEP["x"]
# The step's output ports: (name, the layout entries it carries).
STEP_PORTS = (
    ("desired_state", ("q", "v")),
    ("desired_acceleration", ("a",)),
    ("speed_scale", ("scale",)),
    ("status", ("failures", "code", "ratio", "governed", "limited")),
    ("internal", ("growth", "started", "x")),
)
# The layout of the settings array.
SETTINGS_LAYOUT = (
    ("q0", 7),
    ("lower", 7),
    ("upper", 7),
    ("vlim_dt", 7),
    ("alim_dt2", 7),
    ("max_step", 1),
    ("margin", 1),
    ("inv_period", 1),
    ("branch", 1),
)
_SETTINGS, SETTINGS_SIZE = offsets(SETTINGS_LAYOUT)
S_Q0, S_LOWER, S_UPPER = _SETTINGS["q0"], _SETTINGS["lower"], _SETTINGS["upper"]
S_VLIM_DT, S_MAX_STEP, S_MARGIN = _SETTINGS["vlim_dt"], _SETTINGS["max_step"], _SETTINGS["margin"]
S_ALIM_DT2 = _SETTINGS["alim_dt2"]
S_INV_PERIOD, S_BRANCH = _SETTINGS["inv_period"], _SETTINGS["branch"]


def step_port_sizes() -> list[int]:
    """The sizes of STEP_PORTS, in order (they tile the step)."""
    size = dict(STEP_LAYOUT)
    return [sum(size[n] for n in names) for _, names in STEP_PORTS]


# The stream's position limits lie this far inside the arm's (rad), as a robot's software
# limits lie inside its hardware stops: a command that brakes to rest at a limit then never
# reaches the plant's own joint-limit constraint, whose force would kick every joint
# through the mass matrix (seen at 1e-4 rad from the limit: 40 % over the acceleration
# budget on other joints for a step).
LIMIT_MARGIN = 0.01


def settings(arm, q0, period: float, max_joint_step: float, margin: float, branch: int):
    """The settings array of ik_tick (branch: an index into ik_common.BRANCHES). The
    position limits are the arm's, LIMIT_MARGIN inside, but never so far in as to exclude
    q0."""
    s = np.empty(SETTINGS_SIZE)
    q0 = np.asarray(q0, float)
    s[S_Q0 : S_Q0 + 7] = q0
    s[S_LOWER : S_LOWER + 7] = np.minimum(np.asarray(arm.q_lower) + LIMIT_MARGIN, q0)
    s[S_UPPER : S_UPPER + 7] = np.maximum(np.asarray(arm.q_upper) - LIMIT_MARGIN, q0)
    s[S_VLIM_DT : S_VLIM_DT + 7] = arm.velocity_limits * period
    s[S_ALIM_DT2 : S_ALIM_DT2 + 7] = arm.acceleration_limits * period * period
    s[S_MAX_STEP], s[S_MARGIN], s[S_INV_PERIOD] = max_joint_step, margin, 1.0 / period
    s[S_BRANCH] = branch
    return s


@njit(cache=True)
def ik_tick(c, s, command, last, out, work):
    """Writes the step of this tick into out (STEP_SIZE) from the pose command (13), the
    last step, the arm's kernel constants c and the settings s; work is an (8, 8) scratch
    array for the IK. Returns the tick's status code. In compiled parts, each of its
    own: the last step (_previous), the command's verdict (_verdict: the IK into work),
    then the held tick (_hold) or the followed one (_follow)."""
    prev = _previous(s, last)
    code = _verdict(c, s, command, prev, work)
    if code != OK:
        _hold(s, prev, out)
    else:
        _follow(s, prev, out, work)
    out[CODE] = float(code)
    out[STARTED] = 1.0
    return code


@njit(cache=True)
def _previous(s, last):
    """The last step, or the stream's start (the initial configuration at rest, unscaled)
    when the last step is the hold's all-zero default."""
    if last[STARTED] != 0.0:
        return last
    prev = np.zeros(STEP_SIZE)
    prev[Q : Q + 7] = s[S_Q0 : S_Q0 + 7]
    prev[X : X + 7] = s[S_Q0 : S_Q0 + 7]
    prev[SCALE] = 1.0
    return prev


@njit(cache=True)
def _verdict(c, s, command, prev, work):
    """OK, with the IK of the command in work[0] (on the branch of s, nearest the last
    solution), or the reason to hold: a non-finite number or a rotation off orthonormal,
    no solution, a joint beyond its limits, a joint step beyond max_joint_step."""
    total = 0.0
    for i in range(13):
        total += command[i]
    if (
        total - total != 0.0
        or not compiled_rotation_error(command[3:12]) <= srs_ik.ROTATION_TOLERANCE
    ):
        return HOLD_BAD_INPUT
    n = srs_ik.solve_pose(
        c,
        command[3:12].reshape(3, 3),
        command[0:3],
        command[12],
        int(s[S_BRANCH]),
        prev[X : X + 7],  # the last solution (q, unless the budget held q back)
        srs_ik.HAS_HINT,
        work,
    )
    if n < 0:
        return HOLD_NO_SOLUTION
    jump = s[S_MAX_STEP]
    for i in range(7):
        x, h = work[0, i], prev[X + i]
        if not s[S_LOWER + i] <= x <= s[S_UPPER + i]:
            return HOLD_LIMITS
        if not -jump <= x - h <= jump:
            return HOLD_JUMP
    return OK


@njit(cache=True)
def _hold(s, prev, out) -> None:
    """A held tick: q_d brakes to rest within the budget, the vOTG stops (speed scale 0),
    the failure is counted; the governor's memory stays."""
    _brake(s, prev, out)
    out[SCALE] = 0.0
    out[LIMITED] = prev[LIMITED]
    out[FAILURES] = prev[FAILURES] + 1.0
    out[RATIO] = 0.0
    out[GOVERNED] = prev[GOVERNED]
    out[GROWTH] = prev[GROWTH]


@njit(cache=True)
def _follow(s, prev, out, work) -> None:
    """A followed tick: q = the IK solution work[0] with its exact differences, or the
    acceleration budget's step toward it; then the speed scale from the command's rate."""
    inv = s[S_INV_PERIOD]
    ratio = 0.0
    for i in range(7):
        x, h = work[0, i], prev[Q + i]
        # The command's own rate (x against the last solution, which is the last q
        # unless the acceleration budget held q back).
        r = abs(x - prev[X + i]) / s[S_VLIM_DT + i]
        if i == 0 or r > ratio:
            ratio = r
        v = (x - h) * inv
        out[A + i] = (v - prev[V + i]) * inv
        out[Q + i] = x
        out[V + i] = v
        out[X + i] = x
    out[LIMITED] = prev[LIMITED]
    if _lagging(prev) or _beyond_budget(s, prev, out):
        _limit_acceleration(s, prev, out)
    # The vOTG adds up to one acceleration step on top of the scaled velocity: its size
    # in joint-speed ratio is the growth measured on the last unscaled step (a scaled
    # step hides it). Scale so that r + growth lands on the margin.
    growth = max(0.0, ratio - prev[RATIO]) if prev[SCALE] == 1.0 else prev[GROWTH]
    scale, governed = 1.0, prev[GOVERNED]
    if ratio + growth > 1.0 and ratio > 0.0:
        scale = min(1.0, max(0.0, (s[S_MARGIN] - growth) / ratio))
        governed += 1.0
    out[SCALE] = scale
    out[FAILURES] = prev[FAILURES]
    out[RATIO] = ratio
    out[GOVERNED] = governed
    out[GROWTH] = growth


@njit(cache=True)
def _beyond_budget(s, prev, out) -> bool:
    """Whether a joint's acceleration in out exceeds its budget, or its step runs toward a
    joint limit faster than it could still stop before it (to 1e-9, round-off)."""
    inv = s[S_INV_PERIOD]
    for i in range(7):
        limit = s[S_ALIM_DT2 + i] * inv * inv
        if abs(out[A + i]) > limit * (1.0 + 1e-9):
            return True
        lo, hi = _stop_steps(s, i, prev[Q + i])
        step = out[Q + i] - prev[Q + i]
        if step > hi * (1.0 + 1e-9) + 1e-15 or step < lo * (1.0 + 1e-9) - 1e-15:
            return True
    return False


@njit(cache=True)
def _stop_steps(s, i, q):
    """The least and greatest step of joint i from q after which it can still stop within
    its limits at its acceleration budget a: the step toward a limit at room r is at most
    sqrt(a^2 + 2 a r) - a (a in rad per step^2; the next step's deceleration counted)."""
    a = s[S_ALIM_DT2 + i]
    if not a < np.inf:  # no budget: any step within the limits can stop
        return s[S_LOWER + i] - q, s[S_UPPER + i] - q
    up = max(s[S_UPPER + i] - q, 0.0)
    down = max(q - s[S_LOWER + i], 0.0)
    return -(np.sqrt(a * a + 2.0 * a * down) - a), np.sqrt(a * a + 2.0 * a * up) - a


@njit(cache=True)
def _brake(s, prev, out) -> None:
    """A held tick: every joint slows toward rest by at most its acceleration budget (an
    instant stop where it has none), within the position limits; the last IK solution
    stays the hint, so the tick after the hold resumes through the budget."""
    inv = s[S_INV_PERIOD]
    for i in range(7):
        h = prev[Q + i]
        step_prev = prev[V + i] / inv
        a = s[S_ALIM_DT2 + i]
        step = step_prev - min(max(step_prev, -a), a)
        q = min(max(h + step, s[S_LOWER + i]), s[S_UPPER + i])
        v = (q - h) * inv
        out[A + i] = (v - prev[V + i]) * inv
        out[Q + i] = q
        out[V + i] = v
        out[X + i] = prev[X + i]


@njit(cache=True)
def _lagging(prev) -> bool:
    """Whether the last step left q behind the IK solution (the budget held it back)."""
    for i in range(7):
        if prev[Q + i] != prev[X + i]:
            return True
    return False


@njit(cache=True)
def _limit_acceleration(s, prev, out) -> None:
    """Replaces the exact step toward x = out[X] by the vOTG tick of each joint in the
    frame moving with x: within the acceleration budget, the joint speed limit and the
    position limits, never faster toward a limit than it can stop before it."""
    inv = s[S_INV_PERIOD]
    for i in range(7):
        h, x = prev[Q + i], out[X + i]
        a, vmax = s[S_ALIM_DT2 + i], s[S_VLIM_DT + i]
        u = x - prev[X + i]  # the target's step this tick: its velocity, unless it jumped
        if not -vmax <= u <= vmax:
            u = 0.0
        step_prev = prev[V + i] / inv
        # In the frame moving with u: the target was at x - u, the last step was
        # step_prev - u; the tick's step there, plus u.
        status, rel = tick1((x - u) - h, step_prev - u, a, np.inf, 1e-15)
        step = u + rel
        step = min(max(step, -vmax), vmax)
        lo, hi = _stop_steps(s, i, h)
        step = min(max(step, lo), hi)
        q = min(max(h + step, s[S_LOWER + i]), s[S_UPPER + i])
        if status == ARRIVED and q == h + u + rel:  # on x: tracking it exactly again
            q = x
        v = (q - h) * inv
        out[A + i] = (v - prev[V + i]) * inv
        out[Q + i] = q
        out[V + i] = v
    out[LIMITED] = prev[LIMITED] + 1.0


@njit(cache=True)
def stream_tick(arm_and_settings, command, last, out, work):
    """ik_tick with [kernel constants, settings] in one array: what AnalyticIk calls
    (numba's dispatch costs per argument)."""
    n = srs_ik.N_CONSTANTS
    return ik_tick(arm_and_settings[:n], arm_and_settings[n:], command, last, out, work)
