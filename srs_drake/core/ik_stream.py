"""One tick of the joint-command stream of AnalyticIk, as one compiled kernel.

Given the pose command x = (p_WT, R_WT, psi) of this tick and the step emitted on the last
tick, `ik_tick` writes the step to emit now:

- the command is refused (bad input) if any of its 13 numbers is NaN or inf (or their sum
  overflows) or its rotation is off orthonormal by more than 1e-6;
- q is the IK of the command on the branch of the initial configuration, nearest to the
  last q (srs_ik.solve_pose with the hint); no solution, a joint beyond its limits or a
  joint step beyond max_joint_step hold: q stays, v = a = 0, speed scale 0, the failure
  counted with its reason;
- otherwise v and a are the exact first and second differences of q, r = max_i |dq_i| /
  (v_limit_i dt) and g the growth of r on the last unscaled step; the speed scale is
  (margin - g) / r when r + g > 1 (clamped into [0, 1]), else 1.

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
    ("growth", 1),
    ("started", 1),
)
_STEP, STEP_SIZE = offsets(STEP_LAYOUT)
Q, V, A, SCALE = _STEP["q"], _STEP["v"], _STEP["a"], _STEP["scale"]
FAILURES, CODE, RATIO = _STEP["failures"], _STEP["code"], _STEP["ratio"]
GOVERNED, GROWTH, STARTED = _STEP["governed"], _STEP["growth"], _STEP["started"]
# The step's output ports: (name, the layout entries it carries).
STEP_PORTS = (
    ("desired_state", ("q", "v")),
    ("desired_acceleration", ("a",)),
    ("speed_scale", ("scale",)),
    ("status", ("failures", "code", "ratio", "governed")),
    ("internal", ("growth", "started")),
)
# The layout of the settings array.
SETTINGS_LAYOUT = (
    ("q0", 7),
    ("lower", 7),
    ("upper", 7),
    ("vlim_dt", 7),
    ("max_step", 1),
    ("margin", 1),
    ("inv_period", 1),
    ("branch", 1),
)
_SETTINGS, SETTINGS_SIZE = offsets(SETTINGS_LAYOUT)
S_Q0, S_LOWER, S_UPPER = _SETTINGS["q0"], _SETTINGS["lower"], _SETTINGS["upper"]
S_VLIM_DT, S_MAX_STEP, S_MARGIN = _SETTINGS["vlim_dt"], _SETTINGS["max_step"], _SETTINGS["margin"]
S_INV_PERIOD, S_BRANCH = _SETTINGS["inv_period"], _SETTINGS["branch"]


def step_port_sizes() -> list[int]:
    """The sizes of STEP_PORTS, in order (they tile the step)."""
    size = dict(STEP_LAYOUT)
    return [sum(size[n] for n in names) for _, names in STEP_PORTS]


def settings(arm, q0, period: float, max_joint_step: float, margin: float, branch: int):
    """The settings array of ik_tick (branch: an index into ik_common.BRANCHES)."""
    s = np.empty(SETTINGS_SIZE)
    s[S_Q0 : S_Q0 + 7] = q0
    s[S_LOWER : S_LOWER + 7] = arm.q_lower
    s[S_UPPER : S_UPPER + 7] = arm.q_upper
    s[S_VLIM_DT : S_VLIM_DT + 7] = arm.velocity_limits * period
    s[S_MAX_STEP], s[S_MARGIN], s[S_INV_PERIOD] = max_joint_step, margin, 1.0 / period
    s[S_BRANCH] = branch
    return s


@njit(cache=True)
def ik_tick(c, s, command, last, out, work):
    """Writes the step of this tick into out (STEP_SIZE) from the pose command (13), the
    last step, the arm's kernel constants c and the settings s; work is an (8, 8) scratch
    array for the IK. Returns the tick's status code."""
    if last[STARTED] == 0.0:
        prev = np.zeros(STEP_SIZE)
        prev[Q : Q + 7] = s[S_Q0 : S_Q0 + 7]
        prev[SCALE] = 1.0
    else:
        prev = last
    total = 0.0
    for i in range(13):
        total += command[i]
    code = OK
    if (
        total - total != 0.0
        or not compiled_rotation_error(command[3:12]) <= srs_ik.ROTATION_TOLERANCE
    ):
        code = HOLD_BAD_INPUT
    else:
        n = srs_ik.solve_pose(
            c,
            command[3:12].reshape(3, 3),
            command[0:3],
            command[12],
            int(s[S_BRANCH]),
            prev[Q : Q + 7],
            srs_ik.HAS_HINT,
            work,
        )
        if n < 0:
            code = HOLD_NO_SOLUTION
        else:
            jump = s[S_MAX_STEP]
            for i in range(7):
                x, h = work[0, i], prev[Q + i]
                if not s[S_LOWER + i] <= x <= s[S_UPPER + i]:
                    code = HOLD_LIMITS
                    break
                if not -jump <= x - h <= jump:
                    code = HOLD_JUMP
                    break
    if code != OK:  # hold q_d with v_d = a_d = 0, and stop the vOTG
        for i in range(7):
            out[Q + i] = prev[Q + i]
            out[V + i] = 0.0
            out[A + i] = 0.0
        out[SCALE] = 0.0
        out[FAILURES] = prev[FAILURES] + 1.0
        out[RATIO] = 0.0
        out[GOVERNED] = prev[GOVERNED]
        out[GROWTH] = prev[GROWTH]
    else:
        inv = s[S_INV_PERIOD]
        ratio = 0.0
        for i in range(7):
            x, h = work[0, i], prev[Q + i]
            r = abs(x - h) / s[S_VLIM_DT + i]
            if i == 0 or r > ratio:
                ratio = r
            v = (x - h) * inv
            out[A + i] = (v - prev[V + i]) * inv
            out[Q + i] = x
            out[V + i] = v
        # The vOTG adds up to one acceleration step on top of the scaled velocity: its
        # size in joint-speed ratio is the growth measured on the last unscaled step (a
        # scaled step hides it). Scale so that r + growth lands on the margin.
        growth = max(0.0, ratio - prev[RATIO]) if prev[SCALE] == 1.0 else prev[GROWTH]
        scale, governed = 1.0, prev[GOVERNED]
        if ratio + growth > 1.0:
            scale = min(1.0, max(0.0, (s[S_MARGIN] - growth) / ratio))
            governed += 1.0
        out[SCALE] = scale
        out[FAILURES] = prev[FAILURES]
        out[RATIO] = ratio
        out[GOVERNED] = governed
        out[GROWTH] = growth
    out[CODE] = float(code)
    out[STARTED] = 1.0
    return code


@njit(cache=True)
def stream_tick(arm_and_settings, command, last, out, work):
    """ik_tick with [kernel constants, settings] in one array: what AnalyticIk calls
    (numba's dispatch costs per argument)."""
    n = srs_ik.N_CONSTANTS
    return ik_tick(arm_and_settings[:n], arm_and_settings[n:], command, last, out, work)
