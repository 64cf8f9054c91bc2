"""The vOTG of the commanded pose x = (p_WT, R_WT, psi): its settings, its state, one tick.

Three groups (tip position, tip orientation, arm angle), each a corrected vOTG instance of
srs_drake.core.votg. Independent mode (the paper's): each group moves on its own straight
line or geodesic with its own a_max and v_max. Synchronised mode: one vOTG on the stacked
displacement, each group normalised by its own a_max dt^2, so all groups arrive on the
same tick, each within its own limits.

The joint-speed governor: step(speed_scale) scales v_max and the current velocity of every
group by speed_scale in [0, 1] before the update; 0 (the IK is holding) stops the command
where it is.
"""

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from srs_drake.core.checks import Parameters, offsets
from srs_drake.core.pose import POSE_OK, pose_check
from srs_drake.core.so3 import require_rotation
from srs_drake.core.votg import (
    ARRIVED,
    DEFAULT_TOLERANCE,
    STOPPED,
    apply_rotation_step,
    check_positive,
    check_speed,
    check_tolerance,
    check_vector,
    linear_step,
    remaining_rotation,
    rotation_step,
    tick_n,
)

__all__ = ["PoseOtg", "VotgConfig"]


@dataclass
class VotgConfig(Parameters):
    """The pose vOTG's settings (SI units). Defaults: 2 m/s^2 and 0.5 m/s for the tip,
    4 rad/s^2 and 1.5 rad/s for the tool and the arm angle, a 1 ms tick."""

    position_a_max: float = 2.0  # tip acceleration bound (m/s^2)
    position_v_max: float = 0.5  # tip speed bound (m/s); inf for none
    orientation_a_max: float = 4.0  # tool angular acceleration bound (rad/s^2)
    orientation_v_max: float = 1.5  # tool angular speed bound (rad/s)
    arm_angle_a_max: float = 4.0  # arm-angle acceleration bound (rad/s^2)
    arm_angle_v_max: float = 1.5  # arm-angle speed bound (rad/s)
    period: float = 0.001  # the tick (s)
    synchronized: bool = False  # all groups arrive on the same tick

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""
        for name in ("position", "orientation", "arm_angle"):
            a, v = getattr(self, f"{name}_a_max"), getattr(self, f"{name}_v_max")
            self.require(
                _positive(a), f"{name}_a_max", f"must be a positive finite number, got {a}"
            )
            self.require(
                _number(v) and v >= 0.0,
                f"{name}_v_max",
                f"must be >= 0 (inf for no limit), got {v}",
            )
        self.require(
            _positive(self.period), "period", f"must be a positive finite number, got {self.period}"
        )


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _positive(x) -> bool:
    return _number(x) and 0.0 < x < math.inf


# ---------------------------------------------------------------- the compiled step
#
# The state of the pose vOTG is two float arrays (so that VectorOtg keeps them as two
# discrete groups and a tick is one compiled call on them in place): the command pose
# vector (13: p_WT, R_WT row-major, psi) and the rest, laid out as below.
REST_LAYOUT = (
    ("step_p", 3),  # the last step: position, rotation vector, psi
    ("step_w", 3),
    ("step_psi", 1),
    ("target", 13),  # the target pose vector
    ("moving", 3),  # position, orientation, arm angle: 1.0 while moving
    ("scaled_ticks", 1),  # ticks on which the speed governor slowed the command
    ("rejected", 1),  # targets refused (NaN, not a rotation): VectorOtg's count
    ("last_good", 13),  # the last command followed with a speed scale > 0: VectorOtg's
)
_REST, REST_SIZE = offsets(REST_LAYOUT)
STEP_P, STEP_W, STEP_PSI = _REST["step_p"], _REST["step_w"], _REST["step_psi"]
TARGET, MOVING, SCALED_TICKS = _REST["target"], _REST["moving"], _REST["scaled_ticks"]
REJECTED, LAST_GOOD = _REST["rejected"], _REST["last_good"]
# The settings array: a and v per tick for each group, the tolerance, synchronised or not.
A_P, V_P, A_O, V_O, A_Q, V_Q, TOL, SYNC = range(8)


@njit(cache=True)
def _set_group_target(rest, start, t, first, n) -> bool:
    for i in range(n):
        if t[first + i] != rest[TARGET + first + i]:
            break
    else:
        return False  # the same target resent
    for i in range(n):
        rest[TARGET + first + i] = t[first + i]
    rest[MOVING + start] = 1.0
    return True


@njit(cache=True)
def set_targets(rest, t) -> bool:
    """Stores the target pose vector t (13, already checked) group by group; a group whose
    target changed starts moving. Returns whether any changed."""
    changed = _set_group_target(rest, 0, t, 0, 3)
    changed |= _set_group_target(rest, 1, t, 3, 9)
    changed |= _set_group_target(rest, 2, t, 12, 1)
    return changed


@njit(cache=True)
def pose_step(command, rest, k, s) -> None:
    """One tick of the pose vOTG in place (k: the settings array; s: the speed scale)."""
    if not 0.0 <= s <= 1.0:  # NaN or out of range: no scaling beyond [0, 1]
        s = 0.0 if s < 0.0 else 1.0
    moving = rest[MOVING] != 0.0 or rest[MOVING + 1] != 0.0 or rest[MOVING + 2] != 0.0
    if s < 1.0 and moving:
        rest[SCALED_TICKS] += 1.0
    if k[SYNC] != 0.0 and moving:
        _step_synchronized(command, rest, k, s)
        return
    # Each group: (first command index, size, first step index, a, v); the orientation
    # group (1) steps on SO(3).
    for g in range(3):
        c0, n, v0 = (0, 3, STEP_P) if g == 0 else (3, 9, STEP_W) if g == 1 else (12, 1, STEP_PSI)
        V = rest[v0 : v0 + (1 if g == 2 else 3)]
        if rest[MOVING + g] == 0.0:
            V[:] = 0.0
            continue
        P, T = command[c0 : c0 + n], rest[TARGET + c0 : TARGET + c0 + n]
        a, v, tol = k[2 * g], k[2 * g + 1], k[TOL]
        still = (
            rotation_step(P, V, T, a, v, tol, s) if g == 1 else linear_step(P, V, T, a, v, tol, s)
        )
        rest[MOVING + g] = 1.0 if still else 0.0


@njit(cache=True)
def _step_synchronized(command, rest, k, s) -> None:
    """One vOTG on the stacked displacement, each group normalised by its own a."""
    ap, ao, aq = k[A_P], k[A_O], k[A_Q]
    target = rest[TARGET : TARGET + 13]
    w0, w1, w2 = remaining_rotation(target[3:12], command[3:12])
    e = np.empty(7)
    V = np.empty(7)
    for i in range(3):
        e[i] = (target[i] - command[i]) / ap
        V[i] = rest[STEP_P + i] / ap
        V[3 + i] = rest[STEP_W + i] / ao
    e[3], e[4], e[5] = w0 / ao, w1 / ao, w2 / ao
    e[6] = (target[12] - command[12]) / aq
    V[6] = rest[STEP_PSI] / aq
    v = min(k[V_P] / ap, k[V_O] / ao, k[V_Q] / aq)
    if s < 1.0:
        for i in range(7):
            V[i] = s * V[i]
        v *= s
    # The normalised problem has a = 1; its tolerance is the tightest group's.
    out = np.empty(7)
    status = tick_n(e, V, 1.0, v, k[TOL] / max(ap, ao, aq), out)
    W = rest[STEP_W : STEP_W + 3]
    if status == STOPPED:
        for i in range(3):
            command[i] = target[i]
            rest[STEP_P + i] = 0.0
        command[12] = target[12]
        rest[STEP_PSI] = 0.0
        apply_rotation_step(command[3:12], W, target[3:12], STOPPED, 0.0, 0.0, 0.0)
        rest[MOVING : MOVING + 3] = 0.0
        return
    for i in range(3):
        rest[STEP_P + i] = out[i] * ap
    rest[STEP_PSI] = out[6] * aq
    apply_rotation_step(
        command[3:12], W, target[3:12], status, out[3] * ao, out[4] * ao, out[5] * ao
    )
    for i in (0, 1, 2, 12):
        j = STEP_PSI if i == 12 else STEP_P + i
        command[i] = target[i] if status == ARRIVED else command[i] + rest[j]
    rest[MOVING : MOVING + 3] = 1.0


@njit(cache=True)
def vector_otg_tick(command, rest, k, target, has_target, scale, tol) -> None:
    """VectorOtg's tick in place: a new target (checked with pose_check to tol; a bad one
    is counted and ignored), the hold restart (scale 0: restart at rest from the last
    command the IK followed), then pose_step."""
    if has_target:
        for i in range(13):
            if target[i] != rest[TARGET + i]:  # a new target (the same one resent: no-op)
                if pose_check(target, tol) == POSE_OK:
                    set_targets(rest, target)
                else:
                    rest[REJECTED] += 1.0
                break
    good = rest[LAST_GOOD : LAST_GOOD + 13]
    if scale > 0.0:
        good[:] = command
    else:
        for i in range(13):
            if good[i] != command[i]:
                # The IK holds: it cannot follow this command. Restart at rest from the
                # last command it followed, so that the command cannot stop for good on a
                # pose the IK cannot solve (the hold would never end); the target is kept.
                command[:] = good
                rest[STEP_P : STEP_PSI + 1] = 0.0
                rest[MOVING : MOVING + 3] = 1.0
                break
    pose_step(command, rest, k, scale)


# ---------------------------------------------------------------- the Python face


class PoseOtg:
    """The vOTG of the commanded pose: three groups (see the module docstring).

    dt and synchronized default to the config's period and synchronized. Its state is the
    two arrays of the compiled step (`command`, `rest`); `position`, `orientation` and
    `arm_angle` are read-only views of the groups.
    """

    def __init__(
        self,
        p_WT,
        R_WT,
        psi,
        limits: VotgConfig | None = None,
        dt: float | None = None,
        synchronized: bool | None = None,
        tol: float = DEFAULT_TOLERANCE,
    ):
        lim = limits or VotgConfig()
        dt = lim.period if dt is None else dt
        self.limits = lim
        self.dt = check_positive("dt", dt)
        p = check_vector("position", p_WT)
        if len(p) != 3:
            raise ValueError(f"p_WT must have 3 components, got {len(p)}")
        R = require_rotation("R", R_WT)
        psi = check_vector("position", [psi], 1)
        self.command = np.array([*p, *R, *psi])
        self.rest = np.zeros(REST_SIZE)
        self._new_target = np.empty(13)
        self.rest[TARGET : TARGET + 13] = self.command
        self.rest[LAST_GOOD : LAST_GOOD + 13] = self.command
        k = []
        for name in ("position", "orientation", "arm_angle"):
            a = check_positive("a_max", getattr(lim, f"{name}_a_max")) * self.dt * self.dt
            k += [a, check_speed("v_max", getattr(lim, f"{name}_v_max")) * self.dt]
            check_tolerance(tol, a)
        self.synchronized = bool(lim.synchronized if synchronized is None else synchronized)
        self.settings = np.array([*k, tol, float(self.synchronized)])
        self.tol = tol
        self.position = _GroupView(self, 0, slice(0, 3), STEP_P, 3)
        self.orientation = _GroupView(self, 1, slice(3, 12), STEP_W, 3)
        self.arm_angle = _GroupView(self, 2, slice(12, 13), STEP_PSI, 1)

    @property
    def moving(self) -> bool:
        return bool(self.rest[MOVING : MOVING + 3].any())

    @property
    def scaled_ticks(self) -> int:
        """Ticks on which the speed governor slowed the command."""
        return int(self.rest[SCALED_TICKS])

    def set_target(self, p_WT, R_WT, psi) -> bool:
        """New target; resending the same one is a no-op. Returns True if anything changed."""
        t = self._new_target
        try:  # the fast path: a usable pose as given
            t[0], t[1], t[2] = p_WT
            t[3:12] = R_WT.ravel() if type(R_WT) is np.ndarray else np.reshape(R_WT, 9)
            t[12] = psi
            usable = pose_check(t, 1e-6) == POSE_OK
        except (TypeError, ValueError):
            usable = False
        if not usable:  # check each argument, naming the one that is wrong
            t[0:3] = check_vector("target", p_WT, 3)
            t[3:12] = require_rotation("R_target", R_WT)
            t[12] = check_vector("target", [psi], 1)[0]
        return set_targets(self.rest, t)

    def step(self, speed_scale: float = 1.0):
        """One tick. Returns (p, R (9 floats), psi)."""
        pose_step(self.command, self.rest, self.settings, float(speed_scale))
        c = self.command.tolist()
        return c[0:3], tuple(c[3:12]), c[12]

    def velocity(self):
        """(v_WT (3), w_WT (3), psi_dot) in SI units."""
        return self.position.velocity, self.orientation.angular_velocity, self.arm_angle.velocity[0]


class _GroupView:
    """One group of a PoseOtg, read-only: P (or R), V (per tick), target, moving, a, v."""

    def __init__(self, otg: PoseOtg, index: int, where: slice, step: int, n: int):
        self._otg, self._i, self._where, self._step, self.n = otg, index, where, step, n
        self.a, self.v = otg.settings[2 * index], otg.settings[2 * index + 1]
        self.dt = otg.dt

    @property
    def P(self) -> list[float]:
        return self._otg.command[self._where].tolist()

    @property
    def R(self) -> tuple[float, ...]:
        return tuple(self.P)

    @property
    def V(self) -> list[float]:
        return self._otg.rest[self._step : self._step + self.n].tolist()

    @property
    def target(self) -> list[float]:
        w = self._where
        return self._otg.rest[TARGET + w.start : TARGET + w.stop].tolist()

    @property
    def moving(self) -> bool:
        return bool(self._otg.rest[MOVING + self._i])

    @property
    def velocity(self) -> list[float]:
        return [x / self.dt for x in self.V]

    angular_velocity = velocity
