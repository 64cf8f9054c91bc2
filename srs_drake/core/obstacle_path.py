"""ObstacleSpec: a scripted obstacle's shape and timed path (the scenario's `obstacle`),
and where it is at a time; its rigid bodies (one for a sphere or a capsule, three for a
person's arm). ScriptedObstacle moves them in a diagram."""

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from srs_drake.core.checks import ParameterError, Parameters
from srs_drake.core.human_arm import HumanArmSpec, human_arm_segments

SHAPES = ("sphere", "capsule", "human_arm")


@functools.lru_cache(maxsize=64)
def _rpy(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    from pydrake.math import RollPitchYaw

    angles = (math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
    R = RollPitchYaw(*angles).ToRotationMatrix().matrix()
    R.setflags(write=False)
    return R


def rpy_matrix(roll_deg, pitch_deg, yaw_deg) -> np.ndarray:
    """The rotation of roll, pitch, yaw (degrees, about fixed x, y, z), Drake's
    RollPitchYaw: computed once per angle triple (an obstacle is posed every step),
    read-only."""
    return _rpy(float(roll_deg), float(pitch_deg), float(yaw_deg))


@dataclass
class ObstacleSpec(Parameters):
    """One scripted obstacle: a sphere (a hand) or a capsule (a forearm; axis z of its
    rpy_deg, length m), its centre moved piecewise linearly through [t, x, y, z] waypoints
    (world frame, s and m, times increasing) and held after the last one; or a person's
    arm (shape human_arm: the `human_arm` section, core.human_arm; waypoints, radius,
    length and rpy_deg unused). The same class is a scenario's `obstacle` (and each entry
    of `obstacles`)."""

    waypoints: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.9, 0.0, 0.9], [3.0, 0.55, 0.0, 0.75]]
    )
    radius: float = 0.05  # m
    shape: str = "sphere"  # "sphere" | "capsule" | "human_arm"
    length: float = 0.0  # the capsule's cylinder length (m)
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    human_arm: HumanArmSpec = field(default_factory=HumanArmSpec)

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""

        self.require(self.radius > 0.0, "radius", f"must be > 0, got {self.radius}")
        self.require(
            self.shape in SHAPES,
            "shape",
            f"must be one of {', '.join(SHAPES)}, got {self.shape!r}",
        )
        if self.shape == "human_arm":
            try:
                self.human_arm.validate()
            except ParameterError as e:
                raise ParameterError(
                    type(self).__name__, f"human_arm.{e.field}", e.reason
                ) from None
        self.require(
            self.shape != "capsule" or self.length > 0.0, "length", "must be > 0 for a capsule"
        )
        self.require(len(self.waypoints) > 0, "waypoints", "needs at least one [t, x, y, z] row")
        for i, w in enumerate(self.waypoints):
            ok = len(w) == 4 and all(math.isfinite(x) for x in w)
            self.require(ok, f"waypoints[{i}]", f"must be 4 finite numbers [t, x, y, z], got {w}")
            ok = i == 0 or w[0] > self.waypoints[i - 1][0]
            self.require(
                ok,
                f"waypoints[{i}]",
                "times must increase: strictly increasing from the previous row",
            )
        self.require(len(self.rpy_deg) == 3, "rpy_deg", "must be 3 angles")

    def position(self, t: float) -> np.ndarray:
        w = np.asarray(self.waypoints, float)
        return np.array([np.interp(t, w[:, 0], w[:, i]) for i in (1, 2, 3)])

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R_WB, p_WB) of a sphere or capsule at time t (its rpy_deg, its centre)."""
        return self.rotation(), self.position(t)

    def rotation(self) -> np.ndarray:
        """R_WB of a sphere or capsule: its rpy_deg (roll, pitch, yaw about fixed x, y, z)."""
        return rpy_matrix(*self.rpy_deg)

    def bodies(self) -> tuple:
        """The rigid bodies of this obstacle, each with shape ("sphere" or "capsule"),
        radius, length, pose(t) and position(t): the obstacle itself, or a person's arm's
        three capsules."""
        if self.shape == "human_arm":
            return human_arm_segments(self.human_arm)
        return (self,)


def obstacle_bodies(specs) -> tuple:
    """Every rigid body of the obstacles `specs`, in order."""
    return tuple(body for spec in specs for body in spec.bodies())


@dataclass
class BoxSpec(Parameters):
    """A static box in the world the arm knows about (a table beside it, a shelf): an
    entry of a scenario's `boxes`. Rendered (the camera sees it), never an obstacle the
    perception reports (its points are dropped like the floor's), and counted as a
    collision like the floor when the arm's geometry enters it. size (m, full extents
    along the box's axes), position (its centre, m, world) and rpy_deg (degrees)."""

    size: list[float] = field(default_factory=lambda: [0.6, 0.8, 0.02])
    position: list[float] = field(default_factory=lambda: [0.0, 0.7, 0.45])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""

        ok = len(self.size) == 3 and all(math.isfinite(x) and x > 0.0 for x in self.size)
        self.require(ok, "size", f"must be 3 positive extents (m), got {self.size}")
        ok = len(self.position) == 3 and all(math.isfinite(x) for x in self.position)
        self.require(ok, "position", f"must be 3 finite numbers (m), got {self.position}")
        ok = len(self.rpy_deg) == 3 and all(math.isfinite(x) for x in self.rpy_deg)
        self.require(ok, "rpy_deg", f"must be 3 finite angles (deg), got {self.rpy_deg}")

    def rotation(self) -> np.ndarray:
        """R_WB (roll, pitch, yaw about fixed x, y, z)."""
        return rpy_matrix(*self.rpy_deg)

    def signed_distance(self, points) -> np.ndarray:
        """Signed distance (m) of points (..., 3) to the box: negative inside."""
        p = (np.asarray(points, float) - np.asarray(self.position, float)) @ self.rotation()
        q = np.abs(p) - 0.5 * np.asarray(self.size, float)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        return outside + np.minimum(q.max(axis=-1), 0.0)
