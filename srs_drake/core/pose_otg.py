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

from dataclasses import dataclass

from srs_drake.core.checks import Parameters
from srs_drake.core.votg import (
    DEFAULT_TOLERANCE,
    LinearGroup,
    OrientationGroup,
    check_positive,
    check_speed,
    tick,
)

__all__ = ["PoseOtg", "PoseOtgLimits", "PoseOtgState", "VotgConfig"]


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
        """ValueError naming the first field out of range."""
        for name in ("position", "orientation", "arm_angle"):
            check_positive(f"{name}_a_max", getattr(self, f"{name}_a_max"))
            check_speed(f"{name}_v_max", getattr(self, f"{name}_v_max"))
        check_positive("period", self.period)


# The name the limits had before they carried the tick; the same class.
PoseOtgLimits = VotgConfig


@dataclass
class PoseOtgState:
    """Everything PoseOtg remembers between ticks, in named groups (per-tick units)."""

    command: list[float]  # the pose vector: p_WT (3), R_WT row-major (9), psi
    step: list[float]  # the last step: position (3), rotation vector (3), psi (1)
    target: list[float]  # the pose vector of the target
    moving: list[float]  # position, orientation, arm angle: 1.0 while moving
    scaled_ticks: int  # ticks on which the speed governor slowed the command


class PoseOtg:
    """The vOTG of the commanded pose: three groups (see the module docstring).

    dt and synchronized default to the config's period and synchronized.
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
        self.position = LinearGroup(p_WT, lim.position_a_max, dt, lim.position_v_max, tol)
        if self.position.n != 3:
            raise ValueError(f"p_WT must have 3 components, got {self.position.n}")
        self.orientation = OrientationGroup(
            R_WT, lim.orientation_a_max, dt, lim.orientation_v_max, tol
        )
        self.arm_angle = LinearGroup([psi], lim.arm_angle_a_max, dt, lim.arm_angle_v_max, tol)
        self.synchronized = bool(lim.synchronized if synchronized is None else synchronized)
        self.tol = tol
        self.scaled_ticks = 0  # ticks on which the speed governor slowed the command

    @property
    def moving(self) -> bool:
        return self.position.moving or self.orientation.moving or self.arm_angle.moving

    def set_target(self, p_WT, R_WT, psi) -> bool:
        """New target; resending the same one is a no-op. Returns True if anything changed."""
        changed = self.position.set_target(p_WT)
        changed |= self.orientation.set_target(R_WT)
        changed |= self.arm_angle.set_target([psi])
        return changed

    def step(self, speed_scale: float = 1.0):
        """One tick. Returns (p, R (9 floats), psi)."""
        s = float(speed_scale)
        if not 0.0 <= s <= 1.0:  # NaN or out of range: no scaling beyond [0, 1]
            s = 0.0 if s < 0.0 else 1.0
        if s < 1.0 and self.moving:
            self.scaled_ticks += 1
        if self.synchronized:
            self._step_synchronized(s)
        else:
            self.position.step(s)
            self.orientation.step(s)
            self.arm_angle.step(s)
        return self.position.P, self.orientation.R, self.arm_angle.P[0]

    def _step_synchronized(self, s: float) -> None:
        p, o, q = self.position, self.orientation, self.arm_angle
        if not self.moving:
            p.step(), o.step(), q.step()
            return
        scales = (p.a, o.a, q.a)
        e = (
            [(x - y) / p.a for x, y in zip(p.target, p.P)]
            + [x / o.a for x in o.remaining()]
            + [(q.target[0] - q.P[0]) / q.a]
        )
        V = [x / p.a for x in p.V] + [x / o.a for x in o.V] + [q.V[0] / q.a]
        v = min(p.v / p.a, o.v / o.a, q.v / q.a)
        if s < 1.0:
            V = [s * x for x in V]
            v *= s
        # The normalised problem has a = 1; its tolerance is the tightest group's.
        out = tick(e, V, 1.0, v, self.tol / max(scales))
        if out is None:
            for g in (p, q):
                g.P, g.V, g.moving = list(g.target), [0.0] * g.n, False
            o.apply_step(None)
            return
        Vn, arrived = out
        p.V = [x * p.a for x in Vn[0:3]]
        q.V = [Vn[6] * q.a]
        o.apply_step(([x * o.a for x in Vn[3:6]], arrived))
        for g in (p, q):
            g.P = list(g.target) if arrived else [x + y for x, y in zip(g.P, g.V)]
        p.moving = q.moving = o.moving = True

    def velocity(self):
        """(v_WT (3), w_WT (3), psi_dot) in SI units."""
        return self.position.velocity, self.orientation.angular_velocity, self.arm_angle.velocity[0]

    def get_state(self) -> PoseOtgState:
        """The generator's state, so that a Drake system can keep it in its context."""
        p, o, q = self.position, self.orientation, self.arm_angle
        return PoseOtgState(
            command=[*p.P, *o.R, q.P[0]],
            step=[*p.V, *o.V, q.V[0]],
            target=[*p.target, *o.target, q.target[0]],
            moving=[float(p.moving), float(o.moving), float(q.moving)],
            scaled_ticks=self.scaled_ticks,
        )

    def set_state(self, s: PoseOtgState) -> None:
        """Inverse of get_state (no validation: the state came from get_state)."""
        p, o, q = self.position, self.orientation, self.arm_angle
        c, v, t = list(s.command), list(s.step), list(s.target)
        p.P, o.R, q.P = c[0:3], tuple(c[3:12]), [c[12]]
        p.V, o.V, q.V = v[0:3], v[3:6], [v[6]]
        p.target, o.target, q.target = t[0:3], tuple(t[3:12]), [t[12]]
        p.moving, o.moving, q.moving = (m != 0.0 for m in s.moving)
        self.scaled_ticks = int(s.scaled_ticks)
