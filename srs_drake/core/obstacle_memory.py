"""Obstacle memory for rvg-plus: each perceived point tracked between RVG updates.

A point the extractor reports updates its track: the last position, the time it was
seen and a low-pass filtered velocity (differences of positions between updates at
least MIN_DT and at most MAX_DT apart). A point no longer reported is remembered for
memory_time after it was last seen, at its last position moved with the velocity for at
most extrapolation_time (an obstacle does not keep its speed through the arm; one that
the arm occludes or the self-filter hides is still where it was going). Pure numpy, the
state in plain arrays (the RVG keeps them as discrete state).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# Velocity estimates from updates closer together than this are too noisy (s), and from
# updates farther apart are of another approach (s).
MIN_DT = 0.02
MAX_DT = 0.3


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
