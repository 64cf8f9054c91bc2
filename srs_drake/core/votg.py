"""The corrected vector online trajectory generator (vOTG) of the paper's Algorithm 1.

The paper's Algorithm 1 (core.votg_groups.paper_algorithm1, for the record) as printed gives
NaN on its first tick and, with that typo fixed, never converges. The corrected per-tick
rule, for a displacement e = target (-) command and the last step V (both per tick):

    d = |e|, s = |V|;  stop (P = target, V = 0) when d <= tol and s <= tol
    m   = largest integer >= 0 with a m (m + 1) / 2 <= d
    v_b = d / (m + 1) + a m / 2                 exact discrete braking speed
    V*  = min(d, v_b, v) e / d                  dead-beat, braking, velocity limit
    V'  = V* if |V* - V| <= a else V + a (V* - V) / |V* - V|     vector rate limiter
    P'  = P (+) V'                              so V is the exact first difference

with a = a_max dt^2 and v = v_max dt. Every group (tip position in R^3, tip orientation on
SO(3) through the rotation vector of R_target R^T, arm angle in R) has its own instance and
limits (the paper's independent groups), or all three move in a synchronised mode
(core.pose_otg), which also applies the joint-speed governor's speed scale.

The tick, the group steps and the norm are compiled with numba (one source: the Python
classes of core.votg_groups call the compiled functions), so that the 1 kHz pose step is
one compiled call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from srs_drake.core.so3 import (
    compiled_matmul9,
    compiled_rotation_exp,
    compiled_rotation_log,
)

__all__ = [
    "DEFAULT_TOLERANCE",
    "check_positive",
    "check_speed",
    "tick",
    "votg_step",
]

DEFAULT_TOLERANCE = 1e-12


# ---------------------------------------------------------------- validation


def check_positive(name: str, value) -> float:
    x = float(value)
    if not x > 0.0 or x == math.inf:  # also refuses NaN
        raise ValueError(f"{name} must be a positive finite number, got {value}")
    return x


def check_speed(name: str, value) -> float:
    x = float(value)
    if not x >= 0.0:  # refuses NaN and negatives; inf means "no limit"
        raise ValueError(f"{name} must be >= 0 (inf for no limit), got {value}")
    return x


def check_vector(name: str, values, n: int | None = None) -> list[float]:
    if hasattr(values, "tolist"):  # numpy
        v = values.tolist()
        if not isinstance(v, list):
            v = [v]
        v = [float(x) for x in v]
    else:
        try:
            v = [float(x) for x in values]
        except TypeError:
            v = [float(values)]
    if n is not None and len(v) != n:
        raise ValueError(f"{name} must have {n} components, got {len(v)}")
    total = math.fsum(v) if len(v) > 3 else sum(v)
    if total - total != 0.0:  # NaN or inf somewhere (or an overflowing sum)
        for x in v:
            if not math.isfinite(x):
                raise ValueError(f"{name} contains {x}; it must be finite")
        raise ValueError(f"{name} is too large to be a command")
    return v


def check_tolerance(tol: float, a: float) -> float:
    tol = float(tol)
    if not tol >= 0.0:
        raise ValueError(f"tol must be >= 0, got {tol}")
    if not a > 1e3 * tol:
        raise ValueError(
            f"a_max * dt^2 = {a:.3g} per tick is not above 1000 tol = {1e3 * tol:.3g}: "
            "raise a_max or dt, or lower tol"
        )
    return tol


# ---------------------------------------------------------------- the per-tick rule
#
# Compiled (numba): the 1 kHz systems call these in one compiled pose step (core.pose_otg);
# the groups below and votg_step call the same functions from Python.

STOPPED, MOVING, ARRIVED = 0, 1, 2  # what a tick did: stop, move, dead-beat arrival


@njit(cache=True)
def _braking_speed(d: float, a: float) -> float:
    """Largest next-tick speed from which the point still stops exactly within d."""
    m = math.floor((math.sqrt(1.0 + 8.0 * d / a) - 1.0) * 0.5)
    if m < 0:
        m = 0
    # Correct round-off against the defining inequality a m (m + 1) / 2 <= d.
    while m > 0 and a * m * (m + 1) * 0.5 > d:
        m -= 1
    while a * (m + 1) * (m + 2) * 0.5 <= d:
        m += 1
    return d / (m + 1) + a * m * 0.5


@njit(cache=True)
def _desired_speed(d: float, a: float, v: float) -> float:
    """min(d, v_b, v): the dead-beat step, the braking speed, the velocity limit."""
    v_des = _braking_speed(d, a)
    if d < v_des:
        v_des = d
    if v < v_des:
        v_des = v
    return v_des


@njit(cache=True)
def _split(x: float):
    """x = hi + lo exactly, each with at most 26 significant bits (Veltkamp)."""
    c = 134217729.0 * x  # 2^27 + 1
    hi = c - (c - x)
    return hi, x - hi


@njit(cache=True)
def _square(x: float):
    """x^2 = p + q exactly (Dekker's product)."""
    p = x * x
    hi, lo = _split(x)
    return p, ((hi * hi - p) + 2.0 * hi * lo) + lo * lo


@njit(cache=True)
def vector_norm(x) -> float:
    """The Euclidean norm of a float array, correctly rounded in practice.

    The squares are summed exactly enough (each square split into two floats, the sum
    compensated), then one Newton correction of the square root. CPython's math.hypot is
    correctly rounded too, so the two agree bit for bit: 0 differences on 10^6 random
    vectors of 2, 3 and 7 components over 15 decades (and the tests check 30,000). The
    synchronised vOTG uses it so that its compiled step equals the Python one it replaced.
    """
    n = len(x)
    big = 0.0
    nan = False
    for i in range(n):
        a = abs(x[i])
        if a != a:
            nan = True
        elif a > big:
            big = a
    if big == math.inf:
        return big
    if nan:
        return math.nan
    if big == 0.0 or n == 1:
        return big
    _, e = math.frexp(big)
    # Scale by 2^-e (exact) so that every component is below 1; in two factors, so that
    # neither overflows for subnormal inputs.
    s1 = math.ldexp(1.0, -(e // 2))
    s2 = math.ldexp(1.0, -e + e // 2)
    hi, lo = 0.0, 0.0
    for i in range(n):
        p, q = _square(x[i] * s1 * s2)
        t = hi + p  # two-sum: hi + p = t + (the error) exactly
        z = t - hi
        lo += ((hi - (t - z)) + (p - z)) + q
        hi = t
    h = math.sqrt(hi + lo)
    p, q = _square(h)
    h += (((hi - p) - q) + lo) / (2.0 * h)
    return math.ldexp(h, e)


@njit(cache=True)
def tick_n(e, V, a: float, v: float, tol: float, out) -> int:
    """One corrected vOTG tick on R^n in per-tick units: writes V_next into out and returns
    STOPPED (d, s <= tol: out is not written), MOVING, or ARRIVED (the dead-beat step: P +
    V_next lands on the target)."""
    n = len(e)
    d = vector_norm(e)
    if d <= tol and vector_norm(V) <= tol:
        return STOPPED
    v_des = 0.0
    if d > tol:
        v_des = _desired_speed(d, a, v)
        k = v_des / d
        for i in range(n):
            out[i] = k * e[i]
    else:
        out[:] = 0.0
    dV = np.empty(n)
    for i in range(n):
        dV[i] = out[i] - V[i]
    m = vector_norm(dV)
    # Relative slack so that round-off cannot spoil the exact dead-beat arrival: with
    # positions near 1 m, one ulp is ~1e-10 of a = 2e-6 m per tick. It equals the 1e-9
    # to which the acceleration bound P1 is stated.
    if m <= a * (1.0 + 1e-9):
        return ARRIVED if v_des == d else MOVING
    k = a / m
    for i in range(n):
        out[i] = V[i] + k * dV[i]
    return MOVING


@njit(cache=True)
def tick3(e0, e1, e2, V0, V1, V2, a, v, tol):
    """tick_n unrolled for 3-vectors (the position and orientation groups):
    (status, V_next)."""
    d = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if d <= tol and math.sqrt(V0 * V0 + V1 * V1 + V2 * V2) <= tol:
        return STOPPED, 0.0, 0.0, 0.0
    if d > tol:
        v_des = _desired_speed(d, a, v)
        k = v_des / d
        S0, S1, S2 = k * e0, k * e1, k * e2
    else:
        v_des = 0.0
        S0 = S1 = S2 = 0.0
    D0, D1, D2 = S0 - V0, S1 - V1, S2 - V2
    n = math.sqrt(D0 * D0 + D1 * D1 + D2 * D2)
    if n <= a * (1.0 + 1e-9):  # see tick_n
        return (ARRIVED if v_des == d else MOVING), S0, S1, S2
    k = a / n
    return MOVING, V0 + k * D0, V1 + k * D1, V2 + k * D2


@njit(cache=True)
def tick1(e0, V0, a, v, tol):
    """tick_n for one number (the arm angle): (status, V_next)."""
    d = e0 if e0 >= 0.0 else -e0
    if d <= tol and (V0 if V0 >= 0.0 else -V0) <= tol:
        return STOPPED, 0.0
    if d > tol:
        v_des = _desired_speed(d, a, v)
        S0 = v_des if e0 > 0.0 else -v_des
    else:
        v_des = S0 = 0.0
    D0 = S0 - V0
    if (D0 if D0 >= 0.0 else -D0) <= a * (1.0 + 1e-9):
        return (ARRIVED if v_des == d else MOVING), S0
    return MOVING, V0 + (a if D0 > 0.0 else -a)


def tick(e: list[float], V: list[float], a: float, v: float, tol: float):
    """One corrected vOTG tick in per-tick units (tick_n from Python).

    Returns (V_next, arrived) with arrived = True when the step is the dead-beat one
    (P + V_next lands on the target), or None when the group stops (d, s <= tol).
    """
    out = np.empty(len(e))
    status = tick_n(np.asarray(e, float), np.asarray(V, float), a, v, tol, out)
    if status == STOPPED:
        return None
    return out.tolist(), status == ARRIVED


@njit(cache=True)
def linear_step(P, V, target, a, v, tol, scale) -> bool:
    """One tick of a moving group on R^n, in place on its command P and last step V (per
    tick); scale in [0, 1] scales V and v first. Returns whether it still moves."""
    n = len(P)
    if scale < 1.0:
        for i in range(n):
            V[i] = scale * V[i]
        v *= scale
    if n == 3:
        status, V[0], V[1], V[2] = tick3(
            target[0] - P[0], target[1] - P[1], target[2] - P[2], V[0], V[1], V[2], a, v, tol
        )
    elif n == 1:
        status, V[0] = tick1(target[0] - P[0], V[0], a, v, tol)
    else:
        out = np.empty(n)
        status = tick_n(target - P, V, a, v, tol, out)
        if status != STOPPED:
            V[:] = out
    if status == STOPPED:
        P[:] = target
        V[:] = 0.0
        return False
    if status == ARRIVED:
        P[:] = target
    else:
        for i in range(n):
            P[i] = P[i] + V[i]
    return True


@njit(cache=True)
def remaining_rotation(target, R):
    """Rotation vector of R_target R^T (what is left to turn, world frame)."""
    Rt = (R[0], R[3], R[6], R[1], R[4], R[7], R[2], R[5], R[8])
    return compiled_rotation_log(compiled_matmul9(target, Rt))


@njit(cache=True)
def apply_rotation_step(R, V, target, status, W0, W1, W2) -> bool:
    """R <- Exp(W) R after a tick that returned status and step W (in place on R and V);
    the target itself on arrival or stop. Returns whether the group still moves."""
    if status == STOPPED:
        R[:] = target
        V[:] = 0.0
        return False
    V[0], V[1], V[2] = W0, W1, W2
    if status == ARRIVED:
        R[:] = target
    else:
        M = compiled_matmul9(compiled_rotation_exp((W0, W1, W2)), R)
        for i in range(9):
            R[i] = M[i]
    return True


@njit(cache=True)
def rotation_step(R, V, target, a, v, tol, scale) -> bool:
    """linear_step on SO(3): e = Log(R_target R^T), R <- Exp(V) R (R, target: 9 floats
    row-major; V the rotation vector per tick, world frame)."""
    if scale < 1.0:
        for i in range(3):
            V[i] = scale * V[i]
        v *= scale
    e0, e1, e2 = remaining_rotation(target, R)
    status, W0, W1, W2 = tick3(e0, e1, e2, V[0], V[1], V[2], a, v, tol)
    return apply_rotation_step(R, V, target, status, W0, W1, W2)


def votg_step(target, position, velocity, a_max, dt, v_max=math.inf, tol=DEFAULT_TOLERANCE):
    """One tick of the corrected vOTG on R^n, in SI units.

    Args:
        target, position: the target and the current command (n numbers, or one).
        velocity: the current command velocity (unit/s): the last step divided by dt.
        a_max: bound on the norm of the command acceleration (unit/s^2), > 0.
        dt: the tick (s), > 0.
        v_max: bound on the norm of the velocity (unit/s), >= 0; inf for none.
    Returns:
        (position, velocity, moving): the next command and velocity (lists), and whether
        the group is still moving (False once it rests exactly on the target).
    Raises:
        ValueError naming the argument that is NaN, of the wrong size or out of range.
    """
    a_max, dt, v_max = float(a_max), float(dt), float(v_max)
    if not 0.0 < a_max < math.inf:
        check_positive("a_max", a_max)
    if not 0.0 < dt < math.inf:
        check_positive("dt", dt)
    if not v_max >= 0.0:
        check_speed("v_max", v_max)
    P, P_t, Vsi = _floats(position), _floats(target), _floats(velocity)
    n = len(P)
    if len(P_t) != n or len(Vsi) != n:
        bad = "target" if len(P_t) != n else "velocity"
        raise ValueError(f"{bad} must have {n} components like position")
    total = sum(P) + sum(P_t) + sum(Vsi)
    if total - total != 0.0:  # NaN or inf in one of them
        check_vector("position", P), check_vector("target", P_t)
        check_vector("velocity", Vsi)
    a = a_max * dt * dt
    if tol != DEFAULT_TOLERANCE or a <= 1e3 * DEFAULT_TOLERANCE:
        tol = check_tolerance(tol, a)
    x = np.array(P + Vsi + P_t)
    moving = _step_si(x, a, v_max * dt, tol, dt)
    x = x.tolist()
    return x[:n], x[n : 2 * n], moving


@njit(cache=True)
def _step_si(x, a, v, tol, dt) -> bool:
    """votg_step's tick on x = [P, V (unit/s), target], in place (V back in unit/s)."""
    n = len(x) // 3
    P, V, target = x[:n], x[n : 2 * n], x[2 * n :]
    for i in range(n):
        V[i] = V[i] * dt
    moving = linear_step(P, V, target, a, v, tol, 1.0)
    inv = 1.0 / dt
    for i in range(n):
        V[i] = V[i] * inv
    return moving


def _floats(values) -> list[float]:
    try:
        return list(map(float, values))
    except TypeError:  # one number (also a 0-d array)
        return [float(values)]
