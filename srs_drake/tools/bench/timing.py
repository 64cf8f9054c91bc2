"""Timing helpers shared by the benchmark sections."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np


def median_time_per_call(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over `repeats` of the mean time of `calls` calls of fn, in seconds."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def random_targets(arm, n: int, seed: int):
    """(rng, qs, tip poses, arm angles) of n random configurations within 95 % of the limits."""
    rng = np.random.default_rng(seed)
    qs = rng.uniform(arm.q_lower * 0.95, arm.q_upper * 0.95, (n, 7))
    poses = [arm.tip_pose_matrix(q) for q in qs]
    psis = np.array([arm.arm_angle(q) for q in qs])
    return rng, qs, poses, psis
