"""Randomised campaigns: many sampled approaches, each run with every method, on Dask.

A campaign file (YAML, loaded with yaml_load_typed into CampaignConfig) holds a base
scenario and the ranges to sample. Run i draws, from numpy's generator seeded with
[seed, i] alone, a start pose (the task configuration, perturbed), a task motion (the tip
moving back and forth along a horizontal direction), an obstacle speed, a target point on
the arm (by arc length along S-E-W-T, where the arm will be when the obstacle arrives if
nothing reacts), an approach direction and the camera's noise seed. The obstacle comes
from `approach_distance` away, parks on the target point for `park` seconds and leaves the
way it came. Every method runs on the same draws, so the methods are compared pairwise.

Rows (one per run and method) are appended to results.csv as they finish; a campaign
started again skips the rows it has, and a run that raises is recorded with its error.
`run_one(config, i, method)` recomputes any row exactly (all but the wall-clock columns).
"""

import copy
import csv
import dataclasses as dc
import logging
import math
import os
import time
import traceback
from pathlib import Path

import numpy as np

from srs_drake.assembly.scenario import (
    METHODS,
    ObstacleConfig,
    Scenario,
    ScenarioError,
    _check_types,
    _short,
    _validate,
    resolve_scenarios_path,
)


@dc.dataclass
class CampaignConfig:
    description: str = ""
    # Runs per method, the base seed, the methods (srs_drake.assembly.scenario.METHODS).
    runs: int = 200
    seed: int = 0
    methods: list[str] = dc.field(default_factory=lambda: list(METHODS))
    # The base scenario: arm, reaction, vOTG, camera and stop-only settings. Its duration,
    # task and obstacles are replaced by each run's draw.
    scenario: Scenario = dc.field(default_factory=Scenario)
    # Start pose: each joint of scenario.arm.q_task perturbed uniformly by +- this (rad);
    # a draw not 0.1 rad inside the limits, or with |q2| or |q6| < 0.2 rad, fails its run.
    start_pose_spread: float = 0.3
    # Task: the tip moves back and forth by +- task_amplitude (m) along a random
    # horizontal direction at task_speed (m/s). 0 holds the task pose.
    task_amplitude: float = 0.08
    task_speed: float = 0.08
    # Obstacle: a sphere of this radius (m), speed range (m/s), starting this far (m) from
    # the target point, held still for `hold` s, parked on the point for `park` s, then
    # leaving; the run ends `after` s after it starts to leave.
    obstacle_radius: float = 0.05
    speed: list[float] = dc.field(default_factory=lambda: [0.2, 0.5])
    approach_distance: float = 0.5
    hold: float = 0.3
    park: float = 1.0
    after: float = 0.8
    # Target point: arc-length fraction of S-E-W-T, uniform in this range.
    target_range: list[float] = dc.field(default_factory=lambda: [0.2, 1.0])
    # Approach directions: uniform on the sphere, redrawn while the start is below
    # min_start_height (m) or the path passes the arm before its last 0.15 m.
    min_start_height: float = 0.15


class CampaignError(ValueError):
    """A campaign file that cannot be used; the message is one line."""


def _validate_campaign(c: CampaignConfig, where: str) -> None:
    def bad(key, msg):
        raise CampaignError(f"{where}: '{key}' {msg}")

    if c.runs < 1:
        bad("runs", f"must be >= 1, got {c.runs}")
    unknown = [m for m in c.methods if m not in METHODS]
    if unknown or not c.methods:
        bad("methods", f"must be a non-empty list of {', '.join(METHODS)}, got {c.methods}")
    if len(set(c.methods)) != len(c.methods):
        bad("methods", f"lists a method twice: {c.methods}")
    if len(c.speed) != 2 or not 0.0 < c.speed[0] <= c.speed[1]:
        bad("speed", f"must be [min, max] with 0 < min <= max (m/s), got {c.speed}")
    if len(c.target_range) != 2 or not 0.0 <= c.target_range[0] <= c.target_range[1] <= 1.0:
        bad("target_range", f"must be [lo, hi] within [0, 1], got {c.target_range}")
    for key in ("obstacle_radius", "approach_distance"):
        if not getattr(c, key) > 0.0:
            bad(key, "must be > 0")
    for key in ("start_pose_spread", "task_amplitude", "hold", "park", "after"):
        if not getattr(c, key) >= 0.0:
            bad(key, "must be >= 0")
    if c.task_amplitude > 0.0 and not c.task_speed > 0.0:
        bad("task_speed", "must be > 0 when task_amplitude > 0")
    try:
        _validate(c.scenario, f"{where}: scenario")
    except ScenarioError as e:
        raise CampaignError(str(e)) from None


def load_campaign(path) -> CampaignConfig:
    """A campaign file (CampaignError naming the file and key on any problem)."""
    from pydrake.common.yaml import yaml_load, yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise CampaignError(f"{path}: no such campaign file")
    try:
        raw = yaml_load(filename=str(path))
    except Exception as e:  # noqa: BLE001
        raise CampaignError(f"{path}: not valid YAML: {_short(e)}") from None
    if not isinstance(raw, dict):
        raise CampaignError(f"{path}: expected a mapping of campaign keys")
    where = str(path)
    try:
        _check_types(raw, CampaignConfig, "", where)
    except ScenarioError as e:
        raise CampaignError(str(e)) from None
    try:
        config = yaml_load_typed(schema=CampaignConfig, filename=str(path))
    except Exception as e:  # noqa: BLE001
        raise CampaignError(f"{where}: {_short(e)}") from None
    _validate_campaign(config, where)
    config.scenario.source = str(path)
    return config


def resolve_campaign_path(name_or_path) -> Path:
    """A path, or the name of a shipped campaign (srs_drake/scenarios/NAME.yaml)."""
    return resolve_scenarios_path(name_or_path)


# ---------------------------------------------------------------- sampling one run

_ARMS = {}


def _arm(model: str):
    if model not in _ARMS:
        from srs_drake.core.kinematics import SrsArm
        from srs_drake.plant.models import model_path

        _ARMS[model] = SrsArm.from_model_file(model_path(model))
    return _ARMS[model]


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


def _skeleton_point(pts, fraction):
    """The point at an arc-length fraction of the polyline S-E-W-T."""
    chain = [np.asarray(pts[k], float) for k in ("S", "E", "W", "T")]
    lengths = [float(np.linalg.norm(b - a)) for a, b in zip(chain, chain[1:])]
    s = fraction * sum(lengths)
    for i, L in enumerate(lengths):
        if s <= L or i == len(lengths) - 1:
            return chain[i] + (chain[i + 1] - chain[i]) * (min(1.0, s / L) if L > 0 else 0.0)
        s -= L
    return chain[-1]


def _path_clear_of_arm(pts, start, target, clearance):
    """Whether the approach from start to target stays `clearance` from the skeleton
    until its last 0.15 m."""
    from srs_drake.core.reaction import arm_threat_distance

    L = float(np.linalg.norm(target - start))
    for f in np.linspace(0.0, max(0.0, 1.0 - 0.15 / L), 24):
        if arm_threat_distance(pts, start + f * (target - start)) < clearance:
            return False
    return True


# The task path must stay this far inside the joint limits (rad) where it is checked, so
# that the vOTG's path between the checks stays inside too.
TASK_LIMIT_MARGIN = 0.05


def sample_run(config: CampaignConfig, index: int):
    """(scenario, draws) of run `index`: the same for every method and every call."""
    from srs_drake.systems.task_pose_source import TaskPoseSource

    rng = np.random.default_rng([int(config.seed), int(index)])
    base = config.scenario
    arm = _arm(base.arm.model)
    camera_seed = int(rng.integers(2**31 - 1))
    # The start pose and the task: drawn once; a draw that cannot be run is an error of
    # this run (recorded), not redrawn, so that the draws do not depend on the arm.
    q0 = np.asarray(base.arm.q_task, float)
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
    branch = arm.branch(q0)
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
        source = TaskPoseSource(arm, q0, task)
        # The task must stay reachable on the start pose's branch, within the limits.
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
        pts = arm.points(q_arrive)
        target = _skeleton_point(pts, fraction)
        start = target + config.approach_distance * u
        if start[2] < config.min_start_height:
            continue
        if not _path_clear_of_arm(pts, start, target, config.obstacle_radius + 0.07):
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
    s = copy.deepcopy(base)
    s.name = f"run-{index}"
    s.duration = float(duration)
    s.arm.q_task = [float(x) for x in q0]
    s.task.waypoints = [[float(x) for x in row] for row in task]
    s.obstacles = []
    s.obstacle = ObstacleConfig(
        shape="sphere",
        radius=config.obstacle_radius,
        waypoints=[[float(x) for x in row] for row in waypoints],
    )
    s.camera.seed = camera_seed
    draws = {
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
        "duration_s": float(duration),
    }
    return s, draws


# ---------------------------------------------------------------- one row

RESULT_KEYS = (
    "min_clearance_m",
    "collided",
    "reaction_latency_s",
    "return_time_s",
    "max_tip_position_deviation_m",
    "max_arm_angle_excursion_rad",
    "max_joint_speed_ratio",
    "joint_limit_violations",
    "ik_failures",
    "all_finite",
    "camera_frames",
    "rvg_updates",
)
DRAW_KEYS = (
    "run",
    "seed",
    "attempts",
    "q_start",
    "task_direction_deg",
    "speed_mps",
    "target_fraction",
    "target_x",
    "target_y",
    "target_z",
    "approach_azimuth_deg",
    "approach_elevation_deg",
    "camera_seed",
    "duration_s",
)
TIMING_KEYS = ("wall_s",)
COLUMNS = ("method", *DRAW_KEYS, *RESULT_KEYS, "error", *TIMING_KEYS)


def run_one(config: CampaignConfig, index: int, method: str) -> dict:
    """The row of run `index` with `method`. An error in the run (not in the arguments)
    is recorded in the row's `error` column with NaN results."""
    from srs_drake.assembly.simulate import run_method

    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    t0 = time.perf_counter()
    row = {"method": method, "run": int(index), "seed": int(config.seed), "error": ""}
    try:
        scenario, draws = sample_run(config, index)
        row.update(draws)
        _, _, metrics = run_method(scenario, method, progress=False)
        row.update({k: metrics[k] for k in RESULT_KEYS})
    except Exception as e:  # noqa: BLE001 (recorded, the campaign goes on)
        last = traceback.extract_tb(e.__traceback__)[-1]
        # Where it was raised, without the line number (the row must not change with an
        # edit elsewhere in the file).
        row["error"] = (
            f"{type(e).__name__}: {_short(e)} (in {Path(last.filename).stem}.{last.name})"
        )
    row["wall_s"] = time.perf_counter() - t0
    return {k: row.get(k, math.nan) for k in COLUMNS}


# ---------------------------------------------------------------- the table


def _cell(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


_INT_KEYS = frozenset(
    ("run", "seed", "attempts", "camera_seed", "joint_limit_violations", "ik_failures")
    + ("camera_frames", "rvg_updates")
)


def _parse(key: str, text: str):
    if key in ("method", "q_start", "error"):
        return text
    if text in ("true", "false"):
        return text == "true"
    if key in _INT_KEYS:
        try:
            return int(text)
        except ValueError:  # "nan": a failed run's empty result
            return math.nan
    return float(text) if text else math.nan


def read_rows(path) -> list[dict]:
    """The complete rows of a results table; a line cut short by an interruption (the
    wrong number of cells) is skipped."""
    path = Path(path)
    if not path.is_file():
        return []
    rows = []
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            return []
        if tuple(header) != COLUMNS:
            raise CampaignError(
                f"{path}: not a results table of this version (columns {header[:4]}...)"
            )
        for cells in reader:
            if len(cells) != len(COLUMNS):
                continue
            try:
                rows.append({k: _parse(k, c) for k, c in zip(COLUMNS, cells)})
            except ValueError:
                continue
    return rows


class ResultsTable:
    """results.csv, appended one row at a time (flushed and synced, so an interrupted
    campaign loses at most the row being written)."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rows = read_rows(self.path)
        self.done = {(r["run"], r["method"]) for r in rows}
        if not self.path.is_file() or not rows:
            with self.path.open("w", newline="") as f:
                csv.writer(f).writerow(COLUMNS)
        else:
            self._rewrite_if_torn(rows)

    def _rewrite_if_torn(self, rows):
        text = self.path.read_text()
        if text.count("\n") != len(rows) + 1 or not text.endswith("\n"):
            with self.path.open("w", newline="") as f:  # drop the torn line
                w = csv.writer(f)
                w.writerow(COLUMNS)
                for r in rows:
                    w.writerow([_cell(r[k]) for k in COLUMNS])

    def append(self, row: dict) -> None:
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow([_cell(row[k]) for k in COLUMNS])
            f.flush()
            os.fsync(f.fileno())
        self.done.add((row["run"], row["method"]))


def _fingerprint(config: CampaignConfig) -> dict:
    """What the rows depend on: the whole config but the number of runs."""
    d = dc.asdict(config)
    d.pop("runs")
    d["scenario"].pop("source", None)
    d["scenario"].pop("name", None)
    return d


def check_out_dir(config: CampaignConfig, out_dir) -> None:
    """An output folder belongs to one campaign: its config (but `runs`) is kept in
    campaign.json, and resuming with another config is refused (rows would mix)."""
    import json

    path = Path(out_dir) / "campaign.json"
    mine = json.loads(json.dumps(_fingerprint(config)))
    if path.is_file():
        theirs = json.loads(path.read_text())
        if theirs != mine:
            keys = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
            raise CampaignError(
                f"{out_dir} holds a campaign with another configuration (differs in "
                f"{', '.join(keys)}); use another --out or remove it"
            )
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(mine, indent=2) + "\n")


def make_client(workers: int = 2, scheduler: str | None = None):
    """A Dask client: to `scheduler` (an address such as tcp://host:8786) if given, else a
    local cluster of `workers` single-threaded processes, everything (the scheduler's
    status page too, on a free port) listening on 127.0.0.1 only."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler)
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        memory_limit=0,
        # Closing a local cluster can race a worker's heartbeat, which distributed logs as
        # an ERROR with a traceback (dask/distributed#7105): benign, so the workers' logs
        # are kept to CRITICAL. A run's own errors come back in its row.
        silence_logs=logging.CRITICAL,
    )
    return Client(cluster)


def run_campaign(
    config: CampaignConfig,
    out_dir,
    workers: int = 2,
    scheduler: str | None = None,
    limit: int | None = None,
    progress=None,
) -> dict:
    """Runs every (run, method) not yet in out_dir/results.csv on Dask, appending rows as
    they finish. limit: stop after that many new rows. Returns {"computed": n, "skipped":
    n, "failed": n}."""
    from distributed import as_completed

    check_out_dir(config, out_dir)
    table = ResultsTable(Path(out_dir) / "results.csv")
    todo = [(i, m) for i in range(config.runs) for m in config.methods if (i, m) not in table.done]
    skipped = config.runs * len(config.methods) - len(todo)
    if limit is not None:
        todo = todo[: max(0, int(limit))]
    counts = {"computed": 0, "skipped": skipped, "failed": 0}
    if not todo:
        return counts
    client = make_client(workers, scheduler)
    try:
        futures = {
            client.submit(run_one, config, i, m, pure=False, key=f"srs-drake-run-{i}-{m}"): (i, m)
            for i, m in todo
        }
        t0 = time.perf_counter()
        for future in as_completed(futures):
            i, m = futures[future]
            try:
                row = future.result()
            except Exception as e:  # noqa: BLE001 (a worker lost, say: recorded)
                row = {k: math.nan for k in COLUMNS}
                row.update(
                    method=m, run=i, seed=config.seed, error=f"{type(e).__name__}: {_short(e)}"
                )
            table.append(row)
            counts["computed"] += 1
            counts["failed"] += bool(row["error"])
            if progress:
                done = counts["computed"]
                eta = (time.perf_counter() - t0) / done * (len(todo) - done)
                progress(
                    f"[{done}/{len(todo)}] run {i} {m}: "
                    + (
                        f"error {row['error']}"
                        if row["error"]
                        else f"clearance {row['min_clearance_m'] * 100:+.1f} cm"
                    )
                    + f"  (eta {eta / 60:.1f} min)"
                )
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None:
            cluster.close()
    return counts


# ---------------------------------------------------------------- statistics

Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default); (nan, nan) for
    n = 0."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def summarize(rows: list[dict], methods=None) -> dict:
    """Per method: runs, failures, collisions, the rate with its Wilson 95 % interval,
    clearance quantiles, latency and safety counts."""
    methods = methods or sorted({r["method"] for r in rows}, key=METHODS.index)
    out = {}
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        ok = [r for r in mine if not r["error"]]
        n, k = len(ok), sum(bool(r["collided"]) for r in ok)
        lo, hi = wilson_interval(k, n)
        c = np.array([r["min_clearance_m"] for r in ok], float)
        lat = np.array([r["reaction_latency_s"] for r in ok], float)
        lat = lat[np.isfinite(lat)]
        out[m] = {
            "runs": len(mine),
            "failed": len(mine) - n,
            "collisions": k,
            "collision_rate": k / n if n else math.nan,
            "collision_rate_ci95": [lo, hi],
            "min_clearance_median_m": float(np.median(c)) if n else math.nan,
            "min_clearance_p05_m": float(np.percentile(c, 5)) if n else math.nan,
            "min_clearance_min_m": float(c.min()) if n else math.nan,
            "reaction_latency_median_s": float(np.median(lat)) if lat.size else math.nan,
            "reaction_latency_p95_s": float(np.percentile(lat, 95)) if lat.size else math.nan,
            "reaction_latency_max_s": float(lat.max()) if lat.size else math.nan,
            "joint_limit_violations": int(sum(r["joint_limit_violations"] for r in ok)),
            "non_finite_runs": int(sum(not r["all_finite"] for r in ok)),
            "ik_failure_runs": int(sum(r["ik_failures"] > 0 for r in ok)),
            "max_joint_speed_ratio": float(
                max((r["max_joint_speed_ratio"] for r in ok), default=math.nan)
            ),
        }
    return out


def paired_counts(rows: list[dict], method: str, other: str) -> dict:
    """On the runs both methods finished: how often only one of them collided."""
    by = {}
    for r in rows:
        if not r["error"]:
            by.setdefault(r["run"], {})[r["method"]] = bool(r["collided"])
    both = [v for v in by.values() if method in v and other in v]
    return {
        "runs": len(both),
        f"only_{method}": sum(v[method] and not v[other] for v in both),
        f"only_{other}": sum(v[other] and not v[method] for v in both),
    }


# ---------------------------------------------------------------- report

_LABELS = {
    "rvg": "RVG (120 ms)",
    "rvg-event": "RVG, event-triggered",
    "tip-only": "tip only",
    "stop-only": "stop-only scaling",
    "none": "no avoidance",
}


def _pct(x) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.1f} %"


def _cm(x) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:+.1f}"


def _ms(x) -> str:
    return "n/a" if not math.isfinite(x) else f"{1000 * x:.0f}"


def format_summary(summary: dict) -> str:
    """The per-method table (Markdown)."""
    lines = [
        "| method | runs | failed | collisions | rate | Wilson 95 % | clearance median / p5 / "
        "min (cm) | latency median / p95 / max (ms) | max joint speed / limit | limit "
        "violations | IK-hold runs | non-finite |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m, s in summary.items():
        lo, hi = s["collision_rate_ci95"]
        lines.append(
            f"| {_LABELS.get(m, m)} | {s['runs']} | {s['failed']} | {s['collisions']} | "
            f"{_pct(s['collision_rate'])} | {_pct(lo)} - {_pct(hi)} | "
            f"{_cm(s['min_clearance_median_m'])} / {_cm(s['min_clearance_p05_m'])} / "
            f"{_cm(s['min_clearance_min_m'])} | {_ms(s['reaction_latency_median_s'])} / "
            f"{_ms(s['reaction_latency_p95_s'])} / {_ms(s['reaction_latency_max_s'])} | "
            f"{s['max_joint_speed_ratio']:.3f} | {s['joint_limit_violations']} | "
            f"{s['ik_failure_runs']} | {s['non_finite_runs']} |"
        )
    return "\n".join(lines) + "\n"


def plot_campaign(rows: list[dict], summary: dict, out_dir) -> list[Path]:
    """collision_rate.png (rates with Wilson 95 % intervals), clearance.png (the
    distribution of each run's minimum clearance) and latency.png (reaction latency of
    the RVG methods)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    methods = list(summary)
    labels = [_LABELS.get(m, m) for m in methods]
    paths = []

    fig, ax = plt.subplots(figsize=(7, 3.6))
    rate = np.array([summary[m]["collision_rate"] for m in methods]) * 100
    ci = np.array([summary[m]["collision_rate_ci95"] for m in methods]) * 100
    ax.bar(labels, rate, color="#4c72b0")
    ax.errorbar(labels, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate], fmt="none", c="k", capsize=4)
    for x, (r, m) in enumerate(zip(rate, methods)):
        n = summary[m]["runs"] - summary[m]["failed"]
        ax.text(x, ci[x, 1] + 1.5, f"{r:.1f} %\n(n={n})", ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("collision rate (%)")
    ax.set_ylim(0, max(10.0, float(np.nanmax(ci[:, 1]))) * 1.18)
    ax.set_title("Collisions per method, Wilson 95 % intervals")
    ax.tick_params(axis="x", labelsize=8)
    fig.tight_layout()
    paths.append(out_dir / "collision_rate.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.6))
    for m, label in zip(methods, labels):
        c = np.sort(
            [r["min_clearance_m"] * 100 for r in rows if r["method"] == m and not r["error"]]
        )
        if c.size:
            ax.step(c, np.arange(1, c.size + 1) / c.size, where="post", label=label)
    ax.axvline(0.0, c="r", lw=0.8, ls="--")
    ax.set_xlabel("minimum clearance of a run (cm; < 0 is a collision)")
    ax.set_ylabel("fraction of runs")
    ax.set_title("Distribution of the minimum clearance (ECDF)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out_dir / "clearance.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    rvg = [m for m in methods if m in ("rvg", "rvg-event")]
    if rvg:
        fig, ax = plt.subplots(figsize=(7, 3.2))
        bins = np.linspace(0.0, 300.0, 61)
        for m in rvg:
            lat = np.array(
                [r["reaction_latency_s"] for r in rows if r["method"] == m and not r["error"]]
            )
            lat = lat[np.isfinite(lat)] * 1000
            if lat.size:
                beyond = int(np.sum(lat > bins[-1]))
                ax.hist(
                    np.minimum(lat, bins[-1] - 1e-9),
                    bins=bins,
                    histtype="step",
                    lw=1.5,
                    label=f"{_LABELS.get(m, m)} (n={lat.size}; {beyond} beyond "
                    f"{bins[-1]:.0f} ms, in the last bin)",
                )
        ax.axvline(1000 / 30, c="grey", ls=":", lw=1)
        ax.text(1000 / 30 + 2, ax.get_ylim()[1] * 0.9, "one frame", fontsize=7, color="grey")
        ax.set_xlabel("reaction latency (ms): obstacle in range -> first non-zero reaction")
        ax.set_ylabel("runs")
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(out_dir / "latency.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    return paths


def breakdown(config: CampaignConfig, rows: list[dict], methods) -> str:
    """Collisions by where the obstacle aimed (upper arm, forearm, hand: the segments of
    S-E-W-T at the task configuration) and by its speed (three equal bins), per method."""
    pts = _arm(config.scenario.arm.model).points(config.scenario.arm.q_task)
    L = [float(np.linalg.norm(pts[b] - pts[a])) for a, b in (("S", "E"), ("E", "W"), ("W", "T"))]
    cuts = np.cumsum(L)[:2] / sum(L)
    v0, v1 = config.speed
    edges = np.linspace(v0, v1, 4)
    head = ["upper arm", "forearm", "hand"] + [
        f"{edges[i]:.2f}-{edges[i + 1]:.2f} m/s" for i in range(3)
    ]
    lines = [
        "| method | " + " | ".join(head) + " |",
        "|---|" + "---|" * len(head),
    ]
    for m in methods:
        ok = [r for r in rows if r["method"] == m and not r["error"]]
        part = np.searchsorted(cuts, [r["target_fraction"] for r in ok], side="right")
        vbin = np.clip(np.searchsorted(edges, [r["speed_mps"] for r in ok], side="right") - 1, 0, 2)
        cells = []
        for groups in (part, vbin):
            for g in range(3):
                sel = [r for r, x in zip(ok, groups) if x == g]
                k = sum(bool(r["collided"]) for r in sel)
                cells.append(f"{k}/{len(sel)}" + (f" ({100 * k / len(sel):.0f} %)" if sel else ""))
        lines.append(f"| {_LABELS.get(m, m)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(config: CampaignConfig, out_dir) -> tuple[str, dict]:
    """report.md, summary.json and the plots from out_dir/results.csv."""
    import json

    out_dir = Path(out_dir)
    # Rows are appended in the order the workers finish them; sort them so the report
    # depends on the results only.
    order = {m: i for i, m in enumerate(config.methods)}
    rows = sorted(
        read_rows(out_dir / "results.csv"),
        key=lambda r: (r["run"], order.get(r["method"], len(order)), r["method"]),
    )
    methods = [m for m in config.methods if any(r["method"] == m for r in rows)]
    summary = summarize(rows, methods)
    pairs = {m: paired_counts(rows, "rvg", m) for m in methods if m != "rvg" and "rvg" in methods}
    errors = [r for r in rows if r["error"]]
    table = format_summary(summary)
    text = [
        f"# Campaign: {config.description or 'srs-drake sweep'}\n",
        f"{config.runs} runs per method, seed {config.seed}; every method on the same draws.\n",
        table,
    ]
    if pairs:
        text.append("\nPaired (same draws): runs where only one of the two collided\n")
        text.append("| vs | runs | only RVG | only the other |\n|---|---|---|---|")
        for m, p in pairs.items():
            text.append(
                f"| {_LABELS.get(m, m)} | {p['runs']} | {p['only_rvg']} | {p[f'only_{m}']} |"
            )
        text.append("")
    text.append("\nCollisions by the target's part of the arm and by the obstacle's speed\n")
    text.append(breakdown(config, rows, methods))
    if errors:
        text.append(f"\n{len(errors)} run(s) failed:\n")
        text += [f"* run {r['run']} {r['method']}: {r['error']}" for r in errors[:20]]
    paths = plot_campaign(rows, summary, out_dir)
    text.append("\n" + " ".join(f"![{p.stem}]({p.name})" for p in paths) + "\n")
    report = "\n".join(text)
    (out_dir / "report.md").write_text(report)
    with (out_dir / "summary.json").open("w") as f:
        json.dump({"methods": summary, "paired_vs_rvg": pairs}, f, indent=2, default=float)
    return table, summary
