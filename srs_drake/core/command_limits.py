"""The last word on a joint command before it leaves for a robot: one step of a per-joint
limiter that keeps the position within the joint limits and every step within the
velocity and acceleration budget, whatever the target does (jumps, NaN, beyond a limit).

A target that already obeys the budget from the previous command is passed unchanged,
so a well-behaved command stream (the analytic IK's, which obeys the same budget) goes
through bit for bit. Otherwise each joint takes the step of a time-optimal approach:
the velocity toward the target is at most sqrt(2 a |e|) (it can stop at the target), at
most the speed limit, within a dt of the previous velocity, and never so fast toward a
joint limit that it could not stop before it. A non-finite target is treated as "stay
here": the joint decelerates to rest within the budget.

Velocities are finite differences of consecutive commands (what a driver that
differentiates its position command sees), so a step of the result satisfies
|q1 - q0| <= v_max dt and |(q1 - q0) - (q0 - q_prev)| <= a_max dt^2.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# A target passes unchanged if it exceeds the budget by at most this fraction (rounding).
PASS_TOLERANCE = 1e-9


class LimitedStep(NamedTuple):
    q: np.ndarray  # the command (rad)
    v: np.ndarray  # its finite-difference velocity (rad/s)
    limited: bool  # whether any joint differs from the target


def limit_step(
    q_prev, v_prev, q_target, dt: float, q_lower, q_upper, v_max, a_max, scale: float = 1.0
) -> LimitedStep:
    """The next command from the previous one (q_prev, its velocity v_prev) toward
    q_target, one step dt later, within [q_lower, q_upper], |v| <= scale v_max and
    |dv| <= scale a_max dt (scale in (0, 1]: a slow approach)."""
    q_prev = np.asarray(q_prev, float)
    v_prev = np.asarray(v_prev, float)
    target = np.asarray(q_target, float)
    lo, hi = np.asarray(q_lower, float), np.asarray(q_upper, float)
    vmax = scale * np.asarray(v_max, float)
    amax = scale * np.asarray(a_max, float)
    finite = np.isfinite(target)

    def stop_speed(room):  # the fastest speed that can still stop within room
        return np.sqrt((amax * dt) ** 2 + 2.0 * amax * np.maximum(room, 0.0)) - amax * dt

    # Never faster toward a joint limit than it can stop before it.
    v_hi, v_lo = stop_speed(hi - q_prev), -stop_speed(q_prev - lo)
    tol = 1.0 + PASS_TOLERANCE
    if np.all(finite) and np.all((target >= lo) & (target <= hi)):
        v = (target - q_prev) / dt
        if (
            np.all(np.abs(v) <= vmax * tol)
            and np.all(np.abs(v - v_prev) <= amax * dt * tol)
            and np.all((v <= v_hi * tol + 1e-12) & (v >= v_lo * tol - 1e-12))
        ):
            return LimitedStep(target.copy(), v, False)
    goal = np.clip(np.where(finite, target, q_prev), lo, hi)
    e = goal - q_prev
    # Toward the goal as fast as it could still stop there (the deceleration over the
    # next step counted: v^2 / (2 a) + v dt <= |e|).
    v = np.sign(e) * np.minimum(np.abs(e) / dt, stop_speed(np.abs(e)))
    v = np.clip(v, -vmax, vmax)
    v = np.clip(v, v_lo, v_hi)
    v = np.clip(v, v_prev - amax * dt, v_prev + amax * dt)
    q = np.clip(q_prev + v * dt, lo, hi)
    v = (q - q_prev) / dt
    return LimitedStep(q, v, True)
