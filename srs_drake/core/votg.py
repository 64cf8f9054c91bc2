"""The corrected vector online trajectory generator (vOTG) of the paper's Algorithm 1.

The paper's Algorithm 1 (kept below as `paper_algorithm1` for the record) as printed gives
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

Everything is plain Python floats: a 3-vector in numpy is mostly call overhead.
"""

from __future__ import annotations

import math

from srs_drake.core.so3 import (
    matmul9,
    matmul9_transpose,
    require_rotation,
    rotation_exp,
    rotation_log,
)

__all__ = [
    "DEFAULT_TOLERANCE",
    "LinearGroup",
    "OrientationGroup",
    "check_positive",
    "check_speed",
    "paper_algorithm1",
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


def _check_vector(name: str, values, n: int | None = None) -> list[float]:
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


def _desired_speed(d: float, a: float, v: float) -> float:
    """min(d, v_b, v): the dead-beat step, the braking speed, the velocity limit."""
    v_des = _braking_speed(d, a)
    if d < v_des:
        v_des = d
    if v < v_des:
        v_des = v
    return v_des


def tick(e: list[float], V: list[float], a: float, v: float, tol: float):
    """One corrected vOTG tick in per-tick units.

    Returns (V_next, arrived) with arrived = True when the step is the dead-beat one
    (P + V_next lands on the target), or None when the group stops (d, s <= tol).
    """
    d = math.hypot(*e)
    s = math.hypot(*V)
    if d <= tol and s <= tol:
        return None
    if d > tol:
        v_des = _desired_speed(d, a, v)
        k = v_des / d
        Vs = [k * x for x in e]
    else:
        v_des = 0.0
        Vs = [0.0] * len(e)
    dV = [x - y for x, y in zip(Vs, V)]
    n = math.hypot(*dV)
    # Relative slack so that round-off cannot spoil the exact dead-beat arrival: with
    # positions near 1 m, one ulp is ~1e-10 of a = 2e-6 m per tick. It equals the 1e-9
    # to which the acceleration bound P1 is stated.
    if n <= a * (1.0 + 1e-9):
        return Vs, v_des == d
    k = a / n
    return [y + k * x for x, y in zip(dV, V)], False


def _tick3(e, V, a, v, tol):
    """_tick unrolled for 3-vectors (the position and orientation groups)."""
    e0, e1, e2 = e
    V0, V1, V2 = V
    d = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if d <= tol and math.sqrt(V0 * V0 + V1 * V1 + V2 * V2) <= tol:
        return None
    if d > tol:
        v_des = _desired_speed(d, a, v)
        k = v_des / d
        S0, S1, S2 = k * e0, k * e1, k * e2
    else:
        v_des = 0.0
        S0 = S1 = S2 = 0.0
    D0, D1, D2 = S0 - V0, S1 - V1, S2 - V2
    n = math.sqrt(D0 * D0 + D1 * D1 + D2 * D2)
    if n <= a * (1.0 + 1e-9):  # see _tick
        return [S0, S1, S2], v_des == d
    k = a / n
    return [V0 + k * D0, V1 + k * D1, V2 + k * D2], False


def _tick1(e, V, a, v, tol):
    """_tick for one number (the arm angle)."""
    e0, V0 = e[0], V[0]
    d = e0 if e0 >= 0.0 else -e0
    if d <= tol and (V0 if V0 >= 0.0 else -V0) <= tol:
        return None
    if d > tol:
        v_des = _desired_speed(d, a, v)
        S0 = v_des if e0 > 0.0 else -v_des
    else:
        v_des = S0 = 0.0
    D0 = S0 - V0
    if (D0 if D0 >= 0.0 else -D0) <= a * (1.0 + 1e-9):
        return [S0], v_des == d
    return [V0 + (a if D0 > 0.0 else -a)], False


_TICKS = {1: _tick1, 3: _tick3}


def _floats(values) -> list[float]:
    try:
        return list(map(float, values))
    except TypeError:  # one number (also a 0-d array)
        return [float(values)]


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
        _check_vector("position", P), _check_vector("target", P_t)
        _check_vector("velocity", Vsi)
    a = a_max * dt * dt
    if tol != DEFAULT_TOLERANCE or a <= 1e3 * DEFAULT_TOLERANCE:
        tol = check_tolerance(tol, a)
    if n == 3:
        out = _tick3(
            (P_t[0] - P[0], P_t[1] - P[1], P_t[2] - P[2]),
            (Vsi[0] * dt, Vsi[1] * dt, Vsi[2] * dt),
            a,
            v_max * dt,
            tol,
        )
    else:
        out = _TICKS.get(n, tick)(
            [x - y for x, y in zip(P_t, P)], [x * dt for x in Vsi], a, v_max * dt, tol
        )
    if out is None:
        return P_t, [0.0] * n, False
    V_next, arrived = out
    if arrived:
        P_next = P_t
    elif n == 3:
        P_next = [P[0] + V_next[0], P[1] + V_next[1], P[2] + V_next[2]]
    else:
        P_next = [x + y for x, y in zip(P, V_next)]
    inv = 1.0 / dt
    return P_next, [x * inv for x in V_next], True


# ---------------------------------------------------------------- groups


class LinearGroup:
    """One vOTG instance on R^n (tip position, arm angle, or joints): plain floats.

    State: the command P, the last step V (per tick), the target and `moving`.
    """

    def __init__(self, position, a_max, dt=1e-3, v_max=math.inf, tol=DEFAULT_TOLERANCE):
        self.dt = check_positive("dt", dt)
        self.P = _check_vector("position", position)
        self.n = len(self.P)
        self.target = list(self.P)
        self.V = [0.0] * self.n
        self.moving = False
        self._tick = _TICKS.get(self.n, tick)
        self.set_limits(a_max, v_max)
        self.tol = check_tolerance(tol, self.a)

    def set_limits(self, a_max, v_max=math.inf) -> None:
        """New limits from the next tick on; a faster motion brakes at a_max to v_max."""
        self.a_max = check_positive("a_max", a_max)
        self.v_max = check_speed("v_max", v_max)
        self.a = self.a_max * self.dt * self.dt
        self.v = self.v_max * self.dt

    def set_target(self, target) -> bool:
        """Stores a target; returns True (and sets moving) only if it changed."""
        if type(target) is list and target == self.target:  # the same target resent
            return False
        t = _check_vector("target", target, self.n)
        if t == self.target:
            return False
        self.target = t
        self.moving = True
        return True

    def step(self, speed_scale: float = 1.0):
        """One tick: (P, V, moving), V per tick. speed_scale (0, 1] scales V and v_max."""
        if not self.moving:
            self.V = [0.0] * self.n
            return self.P, self.V, False
        V = self.V
        v = self.v
        if speed_scale < 1.0:
            V = [speed_scale * x for x in V]
            v *= speed_scale
        out = self._tick([x - y for x, y in zip(self.target, self.P)], V, self.a, v, self.tol)
        if out is None:
            self.P = list(self.target)
            self.V = [0.0] * self.n
            self.moving = False
        else:
            self.V, arrived = out
            self.P = list(self.target) if arrived else [x + y for x, y in zip(self.P, self.V)]
        return self.P, self.V, self.moving

    @property
    def velocity(self) -> list[float]:
        """Command velocity in unit/s."""
        return [x / self.dt for x in self.V]


class OrientationGroup:
    """One vOTG instance on SO(3): e = Log(R_target R^T) (world frame), R <- Exp(V) R.

    From rest the path is the geodesic (the remaining rotation keeps its axis); the stop
    lands exactly on R_target. Rotations are 9 floats, row-major.
    """

    def __init__(self, R, a_max, dt=1e-3, v_max=math.inf, tol=DEFAULT_TOLERANCE):
        self.dt = check_positive("dt", dt)
        self.R = require_rotation("R", R)
        self.target = self.R
        self.V = [0.0, 0.0, 0.0]
        self.moving = False
        self.set_limits(a_max, v_max)
        self.tol = check_tolerance(tol, self.a)

    set_limits = LinearGroup.set_limits

    def set_target(self, R_target) -> bool:
        if type(R_target) is tuple and R_target == self.target:  # the same one resent
            return False
        t = require_rotation("R_target", R_target)
        if t == self.target:
            return False
        self.target = t
        self.moving = True
        return True

    def remaining(self) -> tuple[float, float, float]:
        """Rotation vector of R_target R^T (what is left to turn, world frame)."""
        return rotation_log(matmul9_transpose(self.target, self.R))

    def step(self, speed_scale: float = 1.0):
        """One tick: (R, V, moving), V = omega dt (rad per tick, world frame)."""
        if not self.moving:
            self.V = [0.0, 0.0, 0.0]
            return self.R, self.V, False
        V, v = self.V, self.v
        if speed_scale < 1.0:
            V = [speed_scale * x for x in V]
            v *= speed_scale
        out = _tick3(self.remaining(), V, self.a, v, self.tol)
        self.apply_step(out)
        return self.R, self.V, self.moving

    def apply_step(self, out) -> None:
        if out is None:
            self.R = self.target
            self.V = [0.0, 0.0, 0.0]
            self.moving = False
            return
        self.V, arrived = out
        self.R = self.target if arrived else matmul9(rotation_exp(self.V), self.R)

    @property
    def angular_velocity(self) -> list[float]:
        return [x / self.dt for x in self.V]


# ---------------------------------------------------------------- the paper, as printed


def paper_algorithm1(target, position, velocity, a_limit):
    """The paper's Algorithm 1 as printed, in per-tick units, with one change: line 25's
    direction V_i/|V_i| (NaN at rest) is replaced by dV/|dV| so it can run at all.

    Kept only to reproduce why the algorithm was corrected: it
    overshoots and never settles, and its line-26 update P += 3/2 V' - 1/2 V lets the
    command's second difference reach 2 a_limit. Returns (P', V', move_flag).
    """
    P = [float(x) for x in position]
    V = [float(x) for x in velocity]
    dP = [t - p for t, p in zip(target, P)]  # line 2
    nd = math.hypot(*dP)
    nv = math.hypot(*V)
    eps = 1e-15
    if nd < eps:  # lines 3-7
        direction = [0.0] * len(P) if nv < eps else [x / nv for x in V]
    else:  # line 9
        direction = [x / nd for x in dP]
    if nd < 0.5 * a_limit and nv < a_limit:  # lines 10-12
        return list(target), [0.0] * len(P), False
    v_max = math.sqrt(2.0 * nd * a_limit)  # line 14
    speed = nd  # line 15: |V_target| = |dP|
    a_target = nd - nv
    if nd > v_max and -a_limit < a_target < a_limit:  # lines 16-17
        speed = nv - a_limit
    elif nd < v_max and -a_limit < a_target < a_limit:  # lines 18-19
        speed = nv + a_limit
    Vt = [speed * x for x in direction]  # line 20
    V_next = list(Vt)  # line 21
    dV = [x - y for x, y in zip(Vt, V)]
    ndv = math.hypot(*dV)
    if ndv < eps:  # lines 22-23
        V_next = list(V)
    elif ndv > a_limit:  # lines 24-25 (direction fixed: dV, not V_i)
        V_next = [y + a_limit * x / ndv for x, y in zip(dV, V)]
    P_next = [p + 1.5 * vn - 0.5 * v for p, vn, v in zip(P, V_next, V)]  # line 26
    return P_next, V_next, True
