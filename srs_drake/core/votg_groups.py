"""The vOTG's groups as Python objects, and the paper's Algorithm 1 as printed.

LinearGroup (R^n: tip position, arm angle, joints) and OrientationGroup (SO(3)) hold one
group's command, last step and target and run core.votg's compiled group steps; the pose
vOTG (core.pose_otg) runs the same steps on its arrays. paper_algorithm1 keeps the
printed algorithm runnable, to show why it was corrected (core.votg's docstring).
"""

from __future__ import annotations

import math

import numpy as np

from srs_drake.core import votg
from srs_drake.core.so3 import require_rotation
from srs_drake.core.votg import DEFAULT_TOLERANCE

__all__ = ["LinearGroup", "OrientationGroup", "paper_algorithm1"]


class _Group:
    """What the two groups share: their limits, and the tick around their compiled step
    (_kernel: votg.linear_step on R^n, votg.rotation_step on SO(3)) on the command array
    _x, the last step _V and the target, which stops once arrived. `command` is the
    group's own name for the command (P, R)."""

    def set_limits(self, a_max, v_max=math.inf) -> None:
        """New limits from the next tick on; a faster motion brakes at a_max to v_max."""
        self.a_max = votg.check_positive("a_max", a_max)
        self.v_max = votg.check_speed("v_max", v_max)
        self.a = self.a_max * self.dt * self.dt
        self.v = self.v_max * self.dt

    def step(self, speed_scale: float = 1.0):
        """One tick: (command, V, moving), V per tick (on SO(3): omega dt, rad per tick,
        world frame). speed_scale (0, 1] scales V and v_max."""
        if not self.moving:
            self._V[:] = 0.0
        else:
            self.moving = self._kernel(
                self._x, self._V, self._target, self.a, self.v, self.tol, speed_scale
            )
        return self.command, self.V, self.moving


class LinearGroup(_Group):
    """One vOTG instance on R^n (tip position, arm angle, or joints).

    State: the command P, the last step V (per tick), the target and `moving`; P, V and
    target read and write as lists (stored as arrays for the compiled step).
    """

    _kernel = staticmethod(votg.linear_step)

    def __init__(self, position, a_max, dt=1e-3, v_max=math.inf, tol=DEFAULT_TOLERANCE):
        self.dt = votg.check_positive("dt", dt)
        self._x = np.array(votg.check_vector("position", position))
        self.n = len(self._x)
        self._target = self._x.copy()
        self._V = np.zeros(self.n)
        self.moving = False
        self.set_limits(a_max, v_max)
        self.tol = votg.check_tolerance(tol, self.a)

    P = property(lambda self: self._x.tolist(), lambda self, x: _store(self._x, x))
    command = P
    V = property(lambda self: self._V.tolist(), lambda self, x: _store(self._V, x))
    target = property(lambda self: self._target.tolist())

    def set_target(self, target) -> bool:
        """Stores a target; returns True (and sets moving) only if it changed."""
        t = votg.check_vector("target", target, self.n)
        if t == self.target:  # the same target resent
            return False
        self._target[:] = t
        self.moving = True
        return True

    @property
    def velocity(self) -> list[float]:
        """Command velocity in unit/s."""
        return [x / self.dt for x in self.V]


class OrientationGroup(_Group):
    """One vOTG instance on SO(3): e = Log(R_target R^T) (world frame), R <- Exp(V) R.

    From rest the path is the geodesic (the remaining rotation keeps its axis); the stop
    lands exactly on R_target. Rotations are 9 floats, row-major.
    """

    _kernel = staticmethod(votg.rotation_step)

    def __init__(self, R, a_max, dt=1e-3, v_max=math.inf, tol=DEFAULT_TOLERANCE):
        self.dt = votg.check_positive("dt", dt)
        self._x = np.array(require_rotation("R", R))
        self._target = self._x.copy()
        self._V = np.zeros(3)
        self.moving = False
        self.set_limits(a_max, v_max)
        self.tol = votg.check_tolerance(tol, self.a)

    R = property(lambda self: tuple(self._x.tolist()), lambda self, x: _store(self._x, x))
    command = R
    V = property(lambda self: self._V.tolist(), lambda self, x: _store(self._V, x))
    target = property(lambda self: tuple(self._target.tolist()))

    def set_target(self, R_target) -> bool:
        t = require_rotation("R_target", R_target)
        if t == self.target:  # the same one resent
            return False
        self._target[:] = t
        self.moving = True
        return True

    def remaining(self) -> tuple[float, float, float]:
        """Rotation vector of R_target R^T (what is left to turn, world frame)."""
        return votg.remaining_rotation(self._target, self._x)

    @property
    def angular_velocity(self) -> list[float]:
        return [x / self.dt for x in self.V]


def _store(array, values) -> None:
    array[:] = np.asarray(values, float).reshape(array.shape)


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
