"""Sampling one run of a campaign: every draw from numpy's generator seeded with [seed, run]
alone, so any row can be recomputed exactly."""

import copy
import math

import numpy as np

from srs_drake.core.human_arm import HumanArmSpec
from srs_drake.core.obstacle_path import BoxSpec, ObstacleSpec
from srs_drake.core.task_motion import TaskMotion
from srs_drake.tools.campaign.config import CampaignConfig

_ARMS = {}


def campaign_arm(arm_config):
    """The SrsArm of a scenario's arm section (its description keys), read once."""
    key = arm_config.settings()
    if key not in _ARMS:
        from srs_drake.plant.arm_reader import load_srs_arm

        _ARMS[key] = load_srs_arm(arm_config)
    return _ARMS[key]


def _task_waypoints(direction_xy, amplitude, speed, duration):
    """[t, dx, dy, dz, dpsi] rows of a triangle wave 0 -> +A -> -A -> +A ... (m)."""
    if amplitude == 0.0:
        return []
    rows, t, x, sign = [[0.0, 0.0, 0.0, 0.0, 0.0]], 0.0, 0.0, 1.0
    while t < duration:
        x_next = sign * amplitude
        t += abs(x_next - x) / speed
        x, sign = x_next, -sign
        rows.append([t, x * direction_xy[0], x * direction_xy[1], 0.0, 0.0])
    return rows


def skeleton_point(pts, fraction):
    """The point at an arc-length fraction of the polyline S-E-W-T."""
    chain = [np.asarray(pts[k], float) for k in ("S", "E", "W", "T")]
    lengths = [float(np.linalg.norm(b - a)) for a, b in zip(chain, chain[1:])]
    s = fraction * sum(lengths)
    for i, L in enumerate(lengths):
        if s <= L or i == len(lengths) - 1:
            return chain[i] + (chain[i + 1] - chain[i]) * (min(1.0, s / L) if L > 0 else 0.0)
        s -= L
    return chain[-1]


# Which sampler the rows of a results folder come from (part of its fingerprint): 2 also
# redraws approaches that would hit the fixed base column or the shoulder.
SAMPLER_VERSION = 2
# The fixed base column's radius with a margin (the shipped models' is 0.085 m).
BASE_MARGIN = 0.1


def _path_clear_of_arm(pts, p_W_base, start, target, clearance, obstacle_radius):
    """Whether the approach from start to target stays `clearance` from the skeleton
    S-E-W-T until its last 0.15 m, and clear of the base column (base to S, the shoulder
    included) all the way."""
    from srs_drake.core.geometry import closest_point_on_segment
    from srs_drake.core.reaction import arm_threat_distance

    L = float(np.linalg.norm(target - start))
    for f in np.linspace(0.0, max(0.0, 1.0 - 0.15 / L), 24):
        if arm_threat_distance(pts, start + f * (target - start)) < clearance:
            return False
    base, S = np.asarray(p_W_base, float), np.asarray(pts["S"], float)
    for f in np.linspace(0.0, 1.0, 25):
        o = start + f * (target - start)
        if np.linalg.norm(o - closest_point_on_segment(base, S, o)) < obstacle_radius + BASE_MARGIN:
            return False
    return True


# The task path must stay this far inside the joint limits (rad) where it is checked, so
# that the vOTG's path between the checks stays inside too.
TASK_LIMIT_MARGIN = 0.05


def _draw_start_pose(config: CampaignConfig, arm, rng, index: int):
    """The start pose and the task direction. A draw that cannot be run is an error of this
    run (recorded), not redrawn, so that the draws do not depend on the arm."""
    q0 = np.asarray(config.scenario.arm.q_task, float)
    q0 = q0 + rng.uniform(-config.start_pose_spread, config.start_pose_spread, 7)
    phi = rng.uniform(0.0, 2 * math.pi)
    lo, hi = arm.q_lower + 0.1, arm.q_upper - 0.1
    outside = [i + 1 for i in range(7) if not lo[i] < q0[i] < hi[i]]
    if outside:
        raise ValueError(
            f"run {index}: the drawn start pose is not 0.1 rad inside the joint limits at "
            f"q{outside[0]} = {q0[outside[0] - 1]:.3f} rad"
        )
    if abs(q0[1]) < 0.2 or abs(q0[5]) < 0.2:
        raise ValueError(f"run {index}: the drawn start pose is within 0.2 rad of q2 or q6 = 0")
    return q0, phi


def _arm_at_arrival(arm, q0, task, duration: float, t_arrive: float, index: int):
    """The configuration following the task at t_arrive; ValueError if the task leaves the
    reachable set on the start pose's branch, within the limits."""
    branch = arm.branch(q0)
    source = TaskMotion.from_configuration(arm, q0, task)
    q, q_arrive = list(q0), None
    for t in np.unique(np.append(np.linspace(0.0, duration, 41), t_arrive)):
        p, R, psi = source.pose(t)
        try:
            q = arm.ik_on_branch(R, p, psi, branch, q)
        except ValueError:
            q = None
        if q is None or not arm.within_limits(q, tolerance=-TASK_LIMIT_MARGIN):
            raise ValueError(
                f"run {index}: the drawn task leaves the reachable set at t = {t:.2f} s"
            )
        if t == t_arrive:
            q_arrive = np.array(q)
    return q_arrive


def _run_scenario(config, index: int, duration: float, q0, task):
    """The campaign's scenario for run `index`: its name, duration, start pose and task
    (its obstacle is the caller's)."""
    s = copy.deepcopy(config.scenario)
    s.name = f"run-{index}"
    s.duration = float(duration)
    s.arm.q_task = [float(x) for x in q0]
    s.task.waypoints = [[float(x) for x in row] for row in task]
    s.obstacles = []
    return s


def _draws(config, index, attempt, q0, phi, speed, fraction, target, u, camera_seed) -> dict:
    """A run's record of its draws (the results table's draw columns but its duration)."""
    return {
        "run": int(index),
        "seed": int(config.seed),
        "attempts": attempt,
        "q_start": " ".join(repr(float(x)) for x in q0),
        "task_direction_deg": math.degrees(phi),
        "speed_mps": float(speed),
        "target_fraction": float(fraction),
        "target_x": float(target[0]),
        "target_y": float(target[1]),
        "target_z": float(target[2]),
        "approach_azimuth_deg": math.degrees(math.atan2(u[1], u[0])),
        "approach_elevation_deg": math.degrees(math.asin(max(-1.0, min(1.0, u[2])))),
        "camera_seed": camera_seed,
    }


def sample_run(config: CampaignConfig, index: int):
    """(scenario, draws) of run `index`: the same for every method and every call."""
    rng = np.random.default_rng([int(config.seed), int(index)])
    arm = campaign_arm(config.scenario.arm)
    camera_seed = int(rng.integers(2**31 - 1))
    q0, phi = _draw_start_pose(config, arm, rng, index)
    if config.obstacle_kind == "human_arm":
        return _sample_reach(config, arm, rng, index, q0, phi, camera_seed)
    for attempt in range(1, 201):  # noqa: B007 (recorded in the draws)
        speed = rng.uniform(*config.speed)
        fraction = rng.uniform(*config.target_range)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        t_arrive = config.hold + config.approach_distance / speed
        t_leave = t_arrive + config.park
        duration = t_leave + config.after
        task = _task_waypoints(
            (math.cos(phi), math.sin(phi)), config.task_amplitude, config.task_speed, duration
        )
        pts = arm.points(_arm_at_arrival(arm, q0, task, duration, t_arrive, index))
        target = skeleton_point(pts, fraction)
        start = target + config.approach_distance * u
        if start[2] < config.min_start_height:
            continue
        r = config.obstacle_radius
        if not _path_clear_of_arm(pts, arm.p_WB, start, target, r + 0.07, r):
            continue
        break
    else:
        raise RuntimeError(f"run {index}: no valid approach in 200 attempts (check the ranges)")
    t_gone = t_leave + config.approach_distance / speed
    waypoints = [
        [0.0, *start],
        [config.hold, *start],
        [t_arrive, *target],
        [t_leave, *target],
        [t_gone, *start],
    ]
    s = _run_scenario(config, index, duration, q0, task)
    s.obstacle = ObstacleSpec(
        shape="sphere",
        radius=config.obstacle_radius,
        waypoints=[[float(x) for x in row] for row in waypoints],
    )
    s.camera.seed = camera_seed
    draws = _draws(config, index, attempt, q0, phi, speed, fraction, target, u, camera_seed)
    return s, {**draws, "duration_s": float(duration)}


def _reach_clear_of_arm(pts, p_W_base, reach: HumanArmSpec, rest: float, path: float) -> bool:
    """Whether the person's arm at rest stays `rest` (m, beyond its own radius) from the
    robot's skeleton, the fingertip's way in `path` until its last 0.15 m, and both clear
    of the base column."""
    from srs_drake.core.geometry import closest_point_on_segment
    from srs_drake.core.reaction import arm_threat_distance

    J = reach.joints(0.0)
    r = max(reach.radii)
    points = [
        (J[k] + f * (J[k + 1] - J[k]), rest + r) for k in range(3) for f in np.linspace(0, 1, 6)
    ]
    F0, F1 = reach.rest_point(), np.asarray(reach.target, float)
    L = float(np.linalg.norm(F1 - F0))
    points += [
        (F0 + f * (F1 - F0), path + reach.radii[2])
        for f in np.linspace(0.0, max(0.0, 1.0 - 0.15 / L), 16)
    ]
    base, S = np.asarray(p_W_base, float), np.asarray(pts["S"], float)
    for o, clearance in points:
        if arm_threat_distance(pts, o) < clearance:
            return False
        if np.linalg.norm(o - closest_point_on_segment(base, S, o)) < r + BASE_MARGIN:
            return False
    return True


def _table_clear_of_task(arm, q0, task, duration, box: BoxSpec, clearance: float) -> bool:
    """Whether the robot's skeleton (S-E-W-T and the base column) stays `clearance` from
    the table along the whole task."""
    source = TaskMotion.from_configuration(arm, q0, task)
    branch, q = arm.branch(q0), list(q0)
    for t in np.linspace(0.0, duration, 21):
        p, R, psi = source.pose(t)
        q = arm.ik_on_branch(R, p, psi, branch, q)
        pts = arm.points(np.asarray(q))
        chain = [np.asarray(arm.p_WB, float)] + [np.asarray(pts[k]) for k in ("S", "E", "W", "T")]
        for a, b in zip(chain, chain[1:]):
            samples = a + np.linspace(0.0, 1.0, 9)[:, None] * (b - a)
            if box.signed_distance(samples).min() < clearance:
                return False
    return True


def _reach(shoulder, target, azimuth, start, hold, swivel, speed) -> HumanArmSpec:
    """A reach from `shoulder` to `target` starting at `start`, its duration the one of a
    minimum-jerk way in at peak `speed`, from a rest posture hanging from the shoulder a
    little back from the arm (the person stands at `azimuth` from the target)."""
    out = np.array([-math.cos(azimuth), -math.sin(azimuth), 0.0])  # toward the arm
    L = 0.98 * sum(HumanArmSpec().lengths)
    rest = shoulder + L * (-0.15 * out - np.array([0.0, 0.0, 0.8]))
    reach = HumanArmSpec(
        shoulder=[float(x) for x in shoulder],
        target=[float(x) for x in target],
        rest=[float(x) for x in rest],
        start=float(start),
        duration=1.0,
        hold=float(hold),
        swivel_deg=float(swivel),
    )
    D = float(np.linalg.norm(np.asarray(reach.target) - reach.rest_point()))
    reach.duration = 1.875 * D / speed
    return reach


def _draw_table(h, arm, rng, q0, task, duration: float, azimuth: float) -> list:
    """[a table] (a BoxSpec on the arm's side away from the person's azimuth, 12 cm clear
    of the task) with probability h.table_probability, else []; [] too if 50 draws of its
    place all come too close."""
    if not rng.uniform() < h.table_probability:
        return []
    for _ in range(50):
        side = azimuth + math.pi + rng.uniform(-0.25 * math.pi, 0.25 * math.pi)
        r = rng.uniform(*h.table_distance)
        top = rng.uniform(*h.table_height)
        size = [float(x) for x in h.table_size]
        centre = [
            float(arm.p_WB[0] + r * math.cos(side)),
            float(arm.p_WB[1] + r * math.sin(side)),
            float(top - 0.5 * size[2]),
        ]
        box = BoxSpec(size=size, position=centre, rpy_deg=[0.0, 0.0, math.degrees(side)])
        if _table_clear_of_task(arm, q0, task, duration, box, 0.12):
            return [box]
    return []


def _sample_reach(config: CampaignConfig, arm, rng, index: int, q0, phi, camera_seed: int):
    """(scenario, draws) of a person's reach (obstacle_kind human_arm): the fingertip aims
    at a point of the arm (where it will be on arrival) from a shoulder drawn around it,
    at a peak speed drawn across a person's range, from a rest posture hanging from the
    shoulder a little back from the arm; a table in some draws."""
    h = config.human
    for attempt in range(1, 201):  # noqa: B007 (recorded in the draws)
        speed = rng.uniform(*h.peak_speed)
        fraction = rng.uniform(*config.target_range)
        hold = rng.uniform(*h.hold)
        swivel = rng.uniform(*h.swivel_deg)
        distance = rng.uniform(*h.shoulder_distance)
        height = rng.uniform(*h.shoulder_height)
        azimuth = rng.uniform(0.0, 2 * math.pi)
        # The arrival time depends on the reach's length, which depends on the target:
        # the target where the arm is at a first guess of it, then at the reach's own.
        t_arrive, reach, target = config.hold + 0.8, None, None
        for _ in range(2):
            duration = t_arrive + hold + 2.0 * (t_arrive - config.hold) + config.after
            task = _task_waypoints(
                (math.cos(phi), math.sin(phi)), config.task_amplitude, config.task_speed, duration
            )
            pts = arm.points(_arm_at_arrival(arm, q0, task, duration, t_arrive, index))
            target = skeleton_point(pts, fraction)
            dz = height - target[2]
            if distance <= abs(dz):
                break
            rho = math.sqrt(distance**2 - dz**2)
            shoulder = target + np.array([rho * math.cos(azimuth), rho * math.sin(azimuth), dz])
            reach = _reach(shoulder, target, azimuth, config.hold, hold, swivel, speed)
            t_arrive = config.hold + reach.duration
        if distance <= abs(height - target[2]) or reach is None:
            continue
        if math.hypot(*(np.asarray(reach.shoulder[:2]) - arm.p_WB[:2])) < h.min_standoff:
            continue
        if not _reach_clear_of_arm(pts, arm.p_WB, reach, 0.15, 0.07):
            continue
        break
    else:
        raise RuntimeError(f"run {index}: no valid reach in 200 attempts (check the ranges)")
    duration = reach.end_time() + config.after
    task = _task_waypoints(
        (math.cos(phi), math.sin(phi)), config.task_amplitude, config.task_speed, duration
    )
    boxes = _draw_table(h, arm, rng, q0, task, duration, azimuth)
    s = _run_scenario(config, index, duration, q0, task)
    s.obstacle = ObstacleSpec(shape="human_arm", human_arm=reach)
    s.boxes = boxes
    for k, camera in enumerate(s.all_cameras()):  # each camera's noise its own
        camera.seed = camera_seed + k
    u = np.asarray(reach.target) - reach.rest_point()
    u /= np.linalg.norm(u)
    draws = _draws(config, index, attempt, q0, phi, speed, fraction, target, u, camera_seed)
    return s, {**draws, "duration_s": float(duration)}
