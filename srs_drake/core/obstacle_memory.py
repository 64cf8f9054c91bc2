"""The obstacle memory and velocity estimator of the shared perception front end (and of
rvg-plus's memory fix): each perceived point tracked from frame to frame.

A point the extractor reports updates its track: the last position, the time it was
seen and a low-pass filtered velocity (differences of positions between updates at
least MIN_DT and at most MAX_DT apart). A point no longer reported is remembered for
memory_time after it was last seen, at its last position moved with the velocity for at
most extrapolation_time (an obstacle does not keep its speed through the arm; one that
the arm occludes or the self-filter hides is still where it was going). Pure numpy, the
state in plain arrays (the RVG keeps them as discrete state).
"""

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from srs_drake.core.checks import Parameters

# Velocity estimates from updates closer together than this are too noisy (s), and from
# updates farther apart are of another approach (s).
MIN_DT = 0.02
MAX_DT = 0.3


# No `from __future__ import annotations` here: the YAML loader reads FrontEndParams'
# field types, and postponed annotations would hand it strings.
@dataclass
class FrontEndParams(Parameters):
    """The perception front end every method but the paper's `rvg` shares (the scenario's
    `front_end` section): the near self-filter's numbers and the obstacle memory's. Times
    are the depth images' capture times, so a dropped (repeated) frame neither moves a
    track nor corrupts its velocity."""

    # Near self-filter (perception.NearFilter; these are its only settings): a point
    # between near_margin and the extractor's self_margin from the arm's per-link capsules
    # is kept when it joins (link_distance, chained) obstacle points beyond self_margin.
    near_margin: float = 0.01  # m
    link_distance: float = 0.015  # m
    # Memory: a point no longer reported is held for memory_time after it was last seen,
    # moved with its estimated velocity for at most extrapolation_time.
    memory_time: float = 0.5  # s
    extrapolation_time: float = 0.25  # s
    velocity_filter: float = 0.5  # weight of a new velocity estimate

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""
        for name in ("near_margin", "link_distance", "memory_time", "extrapolation_time"):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0
            self.require(ok, name, f"must be a finite number >= 0, got {v!r}")
        self.require(self.link_distance > 0.0, "link_distance", "must be > 0")
        self.require(0.0 < self.velocity_filter <= 1.0, "velocity_filter", "must be in (0, 1]")


def empty_track(k: int) -> "Track":
    """A track of k points, none seen yet."""
    return Track(np.zeros((k, 3)), np.zeros((k, 3)), np.full(k, -np.inf))


class Track(NamedTuple):
    """Per obstacle point k: last position (k, 3), velocity (k, 3), time last seen (k,)."""

    last: np.ndarray
    velocity: np.ndarray
    t_seen: np.ndarray


class Recall(NamedTuple):
    """The points to react to after one update of the track."""

    points: np.ndarray  # (k, 3): perceived or remembered
    used: np.ndarray  # (k,) bool: perceived now or remembered
    remembered: np.ndarray  # (k,) bool: not perceived now, held by the memory
    track: Track


def recall(
    track: Track,
    t: float,
    points,
    found,
    memory_time: float,
    extrapolation_time: float,
    velocity_filter: float,
) -> Recall:
    """Updates the track with the points found at time t and recalls the lost ones."""
    points = np.asarray(points, float).reshape(-1, 3)
    found = np.asarray(found, bool)
    last, v, t_seen = (np.array(a, float) for a in track)
    out = np.array(points)
    used = found.copy()
    remembered = np.zeros(found.shape, bool)
    for k in range(found.size):
        age = t - t_seen[k]
        if found[k]:
            if np.isfinite(age) and MIN_DT <= age <= MAX_DT:
                estimate = (points[k] - last[k]) / age
                v[k] = (1.0 - velocity_filter) * v[k] + velocity_filter * estimate
            elif not (np.isfinite(age) and age < MIN_DT):
                v[k] = 0.0  # a new track
            if not (np.isfinite(age) and age < MIN_DT):
                last[k], t_seen[k] = points[k], t
        elif np.isfinite(age) and age <= memory_time:
            out[k] = last[k] + v[k] * min(age, extrapolation_time)
            used[k] = remembered[k] = True
    return Recall(out, used, remembered, Track(last, v, t_seen))
