"""A person's arm reaching into the workspace, as an obstacle: three capsules (upper arm,
forearm, hand) whose poses follow a reach from a rest posture to a target and back.

The kinematics is that of a two-link arm hinged at the elbow: the shoulder S is fixed,
the fingertip F moves on a straight line from its rest point to the target along a
minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero speed and
acceleration at both ends, peak speed 1.875 D / T for a distance D covered in T), holds
there, and comes back the same way. The forearm and the hand are in line (a straight
wrist), so the elbow E solves the triangle S, E, F with sides upper and forearm + hand;
the elbow lies on the circle of such points around the axis S -> F, and the swivel angle
picks it: 0 puts the elbow as low as it can go (a relaxed arm), positive angles turn it
about the axis S -> F by the right-hand rule. As the hand reaches out, the elbow opens
and the forearm turns, as a person's does. A target beyond the arm's reach is reached as
far as the arm can (98 % of its length along the same line), one too close to the
shoulder at the least distance the elbow can fold to.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from srs_drake.core.checks import Parameters

SEGMENTS = ("upper_arm", "forearm", "hand")
_REACH = 0.98  # the farthest the fingertip goes from the shoulder, of the arm's length


def minimum_jerk(tau):
    """The minimum-jerk profile on [0, 1] (clipped outside): 0 -> 1, at rest at both ends."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


@dataclass
class HumanArmSpec(Parameters):
    """A person's arm (an `obstacles` entry with shape human_arm): where the shoulder is,
    the segments' lengths and radii (an adult's by default), and one reach: the
    fingertip leaves `rest` at time `start`, reaches `target` after `duration` on a
    minimum-jerk profile, holds for `hold`, and goes back in the same time. `rest` empty:
    the arm hangs relaxed, the fingertip 80 % of the arm's length below the shoulder and
    10 % of it out toward the target."""

    shoulder: list[float] = field(default_factory=lambda: [0.55, 0.75, 1.25])  # m, world
    target: list[float] = field(default_factory=lambda: [0.24, 0.0, 0.71])  # fingertip, m
    rest: list[float] = field(default_factory=list)  # fingertip at rest (m); empty: hanging
    start: float = 0.3  # s
    duration: float = 1.0  # s, rest to target
    hold: float = 1.5  # s at the target
    swivel_deg: float = 0.0  # the elbow's turn about the shoulder-fingertip axis
    lengths: list[float] = field(default_factory=lambda: [0.30, 0.27, 0.19])  # m
    radii: list[float] = field(default_factory=lambda: [0.050, 0.040, 0.045])  # m

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""

        for name in ("shoulder", "target"):
            value = getattr(self, name)
            ok = len(value) == 3 and all(math.isfinite(x) for x in value)
            self.require(ok, name, f"must be 3 finite numbers [x, y, z], got {value}")
        ok = len(self.rest) in (0, 3) and all(math.isfinite(x) for x in self.rest)
        self.require(ok, "rest", f"must be empty or 3 finite numbers, got {self.rest}")
        for name in ("lengths", "radii"):
            value = getattr(self, name)
            ok = len(value) == 3 and all(math.isfinite(x) and x > 0.0 for x in value)
            self.require(ok, name, "must be 3 positive numbers (upper arm, forearm, hand)")
        self.require(math.isfinite(self.start) and self.start >= 0.0, "start", "must be >= 0 (s)")
        ok = math.isfinite(self.duration) and self.duration > 0.0
        self.require(ok, "duration", f"must be > 0 (s), got {self.duration}")
        ok = math.isfinite(self.hold) and self.hold >= 0.0
        self.require(ok, "hold", f"must be >= 0 (s), got {self.hold}")
        self.require(math.isfinite(self.swivel_deg), "swivel_deg", "must be finite")

    @property
    def reach_length(self) -> float:
        """Shoulder to fingertip, the arm straight (m)."""
        return float(sum(self.lengths))

    def rest_point(self) -> np.ndarray:
        """The fingertip at rest (m, world)."""
        if self.rest:
            return np.asarray(self.rest, float)
        S, T = np.asarray(self.shoulder, float), np.asarray(self.target, float)
        out = np.array([T[0] - S[0], T[1] - S[1], 0.0])
        n = np.linalg.norm(out)
        out = out / n if n > 1e-9 else out
        L = self.reach_length
        return S + L * (0.1 * out - np.array([0.0, 0.0, 0.8]))

    def end_time(self) -> float:
        """When the fingertip is back at rest (s)."""
        return self.start + 2.0 * self.duration + self.hold

    def peak_speed(self) -> float:
        """The fingertip's peak speed on the way in (m/s) toward the reachable target."""
        D = float(np.linalg.norm(self.fingertip_at(self.start + self.duration) - self.rest_point()))
        return 1.875 * D / self.duration

    def progress(self, t):
        """How far along rest -> target the fingertip is at time(s) t, in [0, 1]."""
        t = np.asarray(t, float)
        back = self.start + self.duration + self.hold
        going = minimum_jerk((t - self.start) / self.duration)
        coming = 1.0 - minimum_jerk((t - back) / self.duration)
        return np.where(t < back, going, coming)

    def _progress(self, t: float) -> float:
        """progress(t) for one time, in plain floats (the hot path of a pose)."""
        back = self.start + self.duration + self.hold
        tau = min(1.0, max(0.0, ((t - back) if t >= back else (t - self.start)) / self.duration))
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        return 1.0 - s if t >= back else s

    def fingertip_at(self, t) -> np.ndarray:
        """The fingertip (3,) at time t, on the line rest -> target, kept within reach."""
        return self.joints(t)[3]

    def joints(self, t) -> np.ndarray:
        """(4, 3): shoulder, elbow, wrist and fingertip at time t (m, world)."""
        S = np.asarray(self.shoulder, float)
        F0, F1 = self.rest_point(), np.asarray(self.target, float)
        F = F0 + self._progress(float(t)) * (F1 - F0)
        a, b, h = (float(x) for x in self.lengths)
        c = b + h
        u = F - S
        d = float(np.linalg.norm(u))
        u = u / d if d > 1e-9 else np.array([0.0, 0.0, -1.0])
        d = min(max(d, abs(a - c) + 0.02 * min(a, c)), _REACH * (a + c))
        F = S + d * u
        cos_alpha = (a * a + d * d - c * c) / (2.0 * a * d)
        sin_alpha = math.sqrt(max(0.0, 1.0 - cos_alpha * cos_alpha))
        e = elbow_direction(u, math.radians(self.swivel_deg))
        E = S + a * (cos_alpha * u + sin_alpha * e)
        W = E + (b / c) * (F - E)
        return np.stack([S, E, W, F])


def elbow_direction(u: np.ndarray, swivel: float) -> np.ndarray:
    """The unit direction, perpendicular to the axis u, in which the elbow bends out:
    the lowest one (world -z without its part along u) turned by `swivel` about u; where
    the axis is vertical, world -x stands in for "down"."""
    down = np.array([0.0, 0.0, -1.0])
    e0 = down - (down @ u) * u
    n = np.linalg.norm(e0)
    if n < 1e-6:
        e0 = np.array([-1.0, 0.0, 0.0]) - (-u[0]) * u
        n = np.linalg.norm(e0)
    e0 = e0 / n
    side = np.array(
        [u[1] * e0[2] - u[2] * e0[1], u[2] * e0[0] - u[0] * e0[2], u[0] * e0[1] - u[1] * e0[0]]
    )  # u x e0
    return math.cos(swivel) * e0 + math.sin(swivel) * side


def axis_rotation(v: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z axis is the unit vector v (a capsule's axis)."""
    z = v / np.linalg.norm(v)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class _JointsAtTime:
    """The joints of one arm at the last time asked (its three segments ask in turn at
    every pose evaluation: one solve serves them), recomputed when the time or the
    arm's settings change."""

    def __init__(self, arm: HumanArmSpec):
        self.arm, self._key, self._joints = arm, None, None

    def __call__(self, t: float) -> np.ndarray:
        key = (float(t), repr(self.arm))
        if key != self._key:
            self._joints, self._key = self.arm.joints(t), key
        return self._joints


@dataclass(frozen=True, eq=False)
class HumanArmSegment:
    """One capsule of a human arm: segment k (0 upper arm, 1 forearm, 2 hand) between
    joints k and k + 1, with the arm's radius for it. The same interface as a sphere or
    capsule obstacle's body (shape, radius, length, pose, position)."""

    arm: HumanArmSpec
    index: int
    joints_at: _JointsAtTime
    shape: str = "capsule"

    @property
    def name(self) -> str:
        return SEGMENTS[self.index]

    @property
    def radius(self) -> float:
        return float(self.arm.radii[self.index])

    @property
    def length(self) -> float:
        """The capsule's cylinder length: the segment's (its ends are the joints)."""
        return float(self.arm.lengths[self.index])

    def endpoints(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        J = self.joints_at(t)
        return J[self.index], J[self.index + 1]

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R_WB, p_WB): the capsule's axis z along the segment, its centre midway."""
        p, q = self.endpoints(t)
        return axis_rotation(q - p), 0.5 * (p + q)

    def position(self, t: float) -> np.ndarray:
        p, q = self.endpoints(t)
        return 0.5 * (p + q)


def human_arm_segments(arm: HumanArmSpec) -> tuple[HumanArmSegment, ...]:
    """The three capsules of a person's arm (sharing one solve of its joints per time)."""
    joints_at = _JointsAtTime(arm)
    return tuple(HumanArmSegment(arm, k, joints_at) for k in range(3))
