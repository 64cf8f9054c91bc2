"""ObstacleSpec: a scripted obstacle's shape and timed path (the scenario's `obstacle`),
and where it is at a time. ScriptedObstacle moves it in a diagram."""

import math
from dataclasses import dataclass, field

import numpy as np

from srs_drake.core.checks import Parameters


@dataclass
class ObstacleSpec(Parameters):
    """One scripted obstacle: a sphere (a hand) or a capsule (a forearm; axis z of its
    rpy_deg, length m), its centre moved piecewise linearly through [t, x, y, z] waypoints
    (world frame, s and m, times increasing) and held after the last one. The same class
    is a scenario's `obstacle` (and each entry of `obstacles`)."""

    waypoints: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.9, 0.0, 0.9], [3.0, 0.55, 0.0, 0.75]]
    )
    radius: float = 0.05  # m
    shape: str = "sphere"  # "sphere" | "capsule"
    length: float = 0.0  # the capsule's cylinder length (m)
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""

        self.require(self.radius > 0.0, "radius", f"must be > 0, got {self.radius}")
        self.require(
            self.shape in ("sphere", "capsule"),
            "shape",
            f"must be sphere or capsule, got {self.shape!r}",
        )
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
