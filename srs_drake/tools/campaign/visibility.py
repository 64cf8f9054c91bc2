"""How much of a draw's approach the camera can see: rays from the camera to the
obstacle's visible surface, tested against the arm.

For each of VISIBILITY_SAMPLES instants over the stretch of the approach from
VISIBLE_FROM to VISIBLE_TO metres before the target (where the reaction decides; closer
in, the obstacle meets the arm's own capsules), the arm is placed where the task puts it
then (on the start pose's branch, as the sampler checks it) and the obstacle where its
waypoints put it; the rays from the camera to RAY_COUNT points of the sphere's
camera-facing half are tested against the arm's part capsules (base column, upper arm,
forearm, hand; perception.ArmCapsules, the shipped radii unless given), by points about
RAY_STEP apart along each ray. A draw's visible share is the mean share of unblocked
rays; below OCCLUDED_BELOW it counts as occluded. This is a property of the draw, the
same for every method (the arm's actual motion differs by method; the nominal one is
what the camera would see without a reaction). A person's reach is watched at its
fingertip (a sphere of the hand's radius) along its way in; with several cameras a
draw's share is that of the camera that sees the most.
"""

from __future__ import annotations

import numpy as np

from srs_drake.core.geometry import segment_distances
from srs_drake.core.human_arm import minimum_jerk
from srs_drake.core.perception import ArmCapsules
from srs_drake.core.task_motion import TaskMotion

VISIBLE_FROM, VISIBLE_TO = 0.45, 0.15  # m before the target
VISIBILITY_SAMPLES = 10
RAY_COUNT = 48
RAY_STEP = 0.02  # m
OCCLUDED_BELOW = 0.5


def _hemisphere(n: int) -> np.ndarray:
    """n unit vectors spread over the half sphere z >= 0 (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = i / n
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _facing(u: np.ndarray, n: int) -> np.ndarray:
    """The hemisphere of directions around unit vector u."""
    h = _hemisphere(n)
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(u, a)
    x /= np.linalg.norm(x)
    y = np.cross(u, x)
    return h[:, :1] * x + h[:, 1:2] * y + h[:, 2:] * u


def _approach(spec):
    """(t0, start, t1, target, radius, where(f) -> time at fraction f of the way in)."""
    if spec.shape == "human_arm":
        reach = spec.human_arm
        start, target = reach.rest_point(), np.asarray(reach.target, float)

        def when(f):  # the minimum-jerk profile inverted by bisection
            lo, hi = 0.0, 1.0
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if minimum_jerk(mid) < f else (lo, mid)
            return reach.start + 0.5 * (lo + hi) * reach.duration

        return start, target, float(reach.radii[2]), when
    wp = np.asarray(spec.waypoints, float)  # [t, x, y, z]: start, hold, arrive, ...
    (t0, *start), (t1, *target) = wp[1], wp[2]
    return np.asarray(start), np.asarray(target), spec.radius, lambda f: t0 + f * (t1 - t0)


def visible_share(arm, scenario, radii=None) -> float:
    """The mean share of the obstacle's camera-facing surface the camera sees over the
    stretch of the approach between VISIBLE_FROM and VISIBLE_TO before the target
    (scenario: a sampled campaign run); with several cameras, the best camera's."""
    return max(
        _visible_share(arm, scenario, np.asarray(c.position, float), radii)
        for c in scenario.all_cameras()
    )


def _visible_share(arm, scenario, camera, radii=None) -> float:
    start, target, radius, when = _approach(scenario.obstacle)
    L = float(np.linalg.norm(target - start))
    q_task = np.asarray(scenario.arm.q_task, float)
    motion = TaskMotion.from_configuration(arm, q_task, scenario.task.waypoints)
    branch = arm.branch(q_task)
    q = list(q_task)
    shares = []
    f0, f1 = max(0.0, 1.0 - VISIBLE_FROM / L), max(0.0, 1.0 - VISIBLE_TO / L)
    for f in np.linspace(f0, f1, VISIBILITY_SAMPLES):
        t = when(f)
        p, R, psi = motion.pose(t)
        try:
            q = arm.ik_on_branch(R, p, psi, branch, q)
        except ValueError:
            continue
        caps = ArmCapsules.from_points(arm.points(q), arm.p_WB, radii)
        center = start + f * (target - start)
        u = camera - center
        u /= np.linalg.norm(u)
        surface = center + radius * _facing(u, RAY_COUNT)
        n = max(2, int(np.linalg.norm(camera - center) / RAY_STEP))
        f_ray = np.linspace(0.0, 1.0, n)[None, :, None]
        along = (camera + f_ray * (surface[:, None, :] - camera)).reshape(-1, 3)
        blocked = np.zeros(along.shape[0], bool)
        for a, b, r in zip(caps.a, caps.b, caps.r):
            blocked |= segment_distances(a, b, along) < r
        blocked = blocked.reshape(RAY_COUNT, n).any(axis=1)
        shares.append(1.0 - blocked.mean())
    return float(np.mean(shares)) if shares else float("nan")
