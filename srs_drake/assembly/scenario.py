"""Scenario files: typed dataclasses loaded with Drake's yaml_load_typed.

A file holds several named scenarios (a mapping name -> scenario); every field has a
default, so a scenario can be a few lines. Unknown keys, wrong types, malformed
waypoints and out-of-range numbers are refused with a one-line ScenarioError that names
the file, the scenario and the key.
"""

import dataclasses as dc
import math
import typing
from pathlib import Path

DEFAULT_Q_TASK = [0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0]

# The avoidance methods a scenario can run (srs_drake.assembly.diagram.build_diagram):
#   rvg        the paper's RVG at its period (reaction.trigger as configured)
#   rvg-event  the RVG with trigger = "event": also on each new camera frame while the
#              threat rises
#   tip-only   the RVG with Gamma = {tip}
#   stop-only  no reaction; the vOTG's speed scaled by exp(k (d - d_thr)) near the
#              perceived obstacle (MoveIt Servo style), never moving away
#   none       no avoidance: the arm follows the task and the obstacle moves as scripted
METHODS = ("rvg", "rvg-event", "tip-only", "stop-only", "none")


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message is one line."""


@dc.dataclass
class ArmConfig:
    # Task configuration: the arm holds the tip pose and arm angle of this q (rad).
    q_task: list[float] = dc.field(default_factory=lambda: list(DEFAULT_Q_TASK))
    # Model file among the shipped ones (srs_arm.sdf, srs_arm_elbow_offset.sdf).
    model: str = "srs_arm.sdf"
    # Impedance: per-joint stiffness (1/s^2) and damping ratio.
    stiffness: float = 400.0
    damping_ratio: float = 1.0
    # Plant time step (s).
    time_step: float = 0.001


@dc.dataclass
class ObstacleConfig:
    # Sphere (a hand) or capsule (a forearm; axis z of rpy_deg, length m).
    shape: str = "sphere"
    radius: float = 0.05
    length: float = 0.0
    rpy_deg: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    # [t, x, y, z] rows in the world frame (s, m), piecewise linear, held after the last.
    waypoints: list[list[float]] = dc.field(
        default_factory=lambda: [[0.0, 0.9, 0.0, 0.9], [3.0, 0.55, 0.0, 0.75]]
    )


@dc.dataclass
class TaskConfig:
    # The task the arm follows: [t, dx, dy, dz, dpsi] rows (s, m, rad), offsets of the tip
    # position (world frame) and of the arm angle from the pose of arm.q_task, piecewise
    # linear, held after the last row. Empty: hold the task pose (the paper).
    waypoints: list[list[float]] = dc.field(default_factory=list)


@dc.dataclass
class StopOnlyConfig:
    # The stop-only baseline: scale = exp(k (d - d_thr)) for d < d_thr, k = ln(1 /
    # scale_at_contact) / d_thr, 0 at d <= 0, where d is the perceived distance between
    # the arm and the nearest obstacle point.
    d_thr: float = 0.25
    scale_at_contact: float = 0.001


@dc.dataclass
class ReactionConfig:
    # The paper's parameters (section V-B) and reaction.md's extensions.
    modes: list[str] = dc.field(default_factory=lambda: ["tip", "wrist", "arm"])
    d_max: float = 0.8
    rho: float = 0.25
    k_theta: float = 1.0
    k_psi: float = 1.0
    shape: str = "printed"
    tip_point: str = "segment"
    attraction: float = 0.0
    omega_max: float = math.pi / 6
    psi_step_max: float = 0.5
    signs: str = "fixed"
    weights: list[float] = dc.field(default_factory=list)
    period: float = 0.12
    # How many obstacle points (the extractor's k nearest clusters) the RVG reacts to.
    num_points: int = 1
    # "periodic": every period (the paper); "event": also on each new camera frame
    # while the threat rises (the nearest obstacle point comes closer) [ext].
    trigger: str = "periodic"


@dc.dataclass
class VotgConfig:
    period: float = 0.001
    position_a_max: float = 2.0
    position_v_max: float = 0.5
    orientation_a_max: float = 4.0
    orientation_v_max: float = 1.5
    arm_angle_a_max: float = 4.0
    arm_angle_v_max: float = 1.5
    synchronized: bool = False


@dc.dataclass
class CameraConfig:
    # The paper's Kinect: 1.85 m from the base horizontally, 1 m high, 640x480 at 30 Hz.
    position: list[float] = dc.field(default_factory=lambda: [1.85, 0.0, 1.0])
    target: list[float] = dc.field(default_factory=lambda: [0.35, 0.0, 0.65])
    width: int = 640
    height: int = 480
    fov_y_deg: float = 43.0
    period: float = 1.0 / 30.0
    z_min: float = 0.8
    z_max: float = 4.0
    noise: bool = False
    pixel_dropout: float = 0.0
    frame_drop: float = 0.0
    latency_frames: int = 0
    seed: int = 0
    stride: int = 1  # the extractor's pixel stride
    self_margin: float = 0.03  # the extractor's self-filter margin (m)


@dc.dataclass
class Scenario:
    description: str = ""
    # Simulated time (s).
    duration: float = 5.0
    arm: ArmConfig = dc.field(default_factory=ArmConfig)
    task: TaskConfig = dc.field(default_factory=TaskConfig)
    obstacle: ObstacleConfig = dc.field(default_factory=ObstacleConfig)
    # Several obstacles: when given, these replace `obstacle`.
    obstacles: list[ObstacleConfig] = dc.field(default_factory=list)
    reaction: ReactionConfig = dc.field(default_factory=ReactionConfig)
    votg: VotgConfig = dc.field(default_factory=VotgConfig)
    camera: CameraConfig = dc.field(default_factory=CameraConfig)
    # The avoidance method of the main run, and the one `srs-drake run` compares with
    # (one of METHODS).
    method: str = "rvg"
    baseline: str = "none"
    stop_only: StopOnlyConfig = dc.field(default_factory=StopOnlyConfig)
    # Set by the loader (not a YAML key): the scenario's name and file.
    name: str = ""
    source: str = ""


def _validate(s: Scenario, where: str) -> None:
    def bad(key, msg):
        raise ScenarioError(f"{where}: '{key}' {msg}")

    for key in ("method", "baseline"):
        if getattr(s, key) not in METHODS:
            bad(key, f"must be one of {', '.join(METHODS)}, got {getattr(s, key)!r}")
    for i, w in enumerate(s.task.waypoints):
        if len(w) != 5 or not all(math.isfinite(x) for x in w):
            bad(f"task.waypoints[{i}]", f"must be 5 finite numbers [t, dx, dy, dz, dpsi], got {w}")
        if i and w[0] <= s.task.waypoints[i - 1][0]:
            bad(f"task.waypoints[{i}]", "time must increase from the previous row")
    if not (s.stop_only.d_thr > 0.0 and 0.0 < s.stop_only.scale_at_contact < 1.0):
        bad("stop_only", "needs d_thr > 0 and 0 < scale_at_contact < 1")
    if not (math.isfinite(s.duration) and s.duration > 0.0):
        bad("duration", f"must be a positive number of seconds, got {s.duration}")
    if len(s.arm.q_task) != 7 or not all(math.isfinite(x) for x in s.arm.q_task):
        bad("arm.q_task", "must be 7 finite joint angles")
    for key in ("stiffness", "time_step"):
        if not getattr(s.arm, key) > 0.0:
            bad(f"arm.{key}", "must be > 0")
    for key, o in obstacle_configs_with_keys(s):
        _validate_obstacle(o, key, bad)
    r = s.reaction
    for key in ("d_max", "k_theta", "k_psi", "omega_max", "psi_step_max"):
        if not getattr(r, key) >= 0.0:
            bad(f"reaction.{key}", "must be >= 0")
    for key in ("rho", "period"):
        if not getattr(r, key) > 0.0:
            bad(f"reaction.{key}", "must be > 0")
    if r.trigger not in ("periodic", "event"):
        bad("reaction.trigger", f"must be periodic or event, got {r.trigger!r}")
    if r.num_points < 1:
        bad("reaction.num_points", f"must be >= 1, got {r.num_points}")
    if r.weights and len(r.weights) != r.num_points:
        bad("reaction.weights", f"needs one weight per point ({r.num_points}), got {r.weights}")
    unknown = [m for m in r.modes if m not in ("tip", "wrist", "arm")]
    if unknown:
        bad("reaction.modes", f"has unknown mode(s) {unknown}; known: tip, wrist, arm")
    for key in ("period", "position_a_max", "orientation_a_max", "arm_angle_a_max"):
        if not getattr(s.votg, key) > 0.0:
            bad(f"votg.{key}", "must be > 0")
    c = s.camera
    if not (c.period > 0.0 and c.width > 0 and c.height > 0 and 0.0 < c.fov_y_deg < 180.0):
        bad("camera", "needs period > 0, a positive size and 0 < fov_y_deg < 180")
    if c.latency_frames < 0 or c.stride < 1:
        bad("camera", "needs latency_frames >= 0 and stride >= 1")


def obstacle_configs_with_keys(s: Scenario) -> "list[tuple[str, ObstacleConfig]]":
    """The scenario's obstacles with their YAML keys: `obstacles` if given, else `obstacle`."""
    if s.obstacles:
        return [(f"obstacles[{i}]", o) for i, o in enumerate(s.obstacles)]
    return [("obstacle", s.obstacle)]


def _validate_obstacle(o: ObstacleConfig, key: str, bad) -> None:
    if not o.radius > 0.0:
        bad(f"{key}.radius", f"must be > 0, got {o.radius}")
    if o.shape not in ("sphere", "capsule"):
        bad(f"{key}.shape", f"must be sphere or capsule, got {o.shape!r}")
    if o.shape == "capsule" and not o.length > 0.0:
        bad(f"{key}.length", "must be > 0 for a capsule")
    if not o.waypoints:
        bad(f"{key}.waypoints", "needs at least one [t, x, y, z] row")
    for i, w in enumerate(o.waypoints):
        if len(w) != 4 or not all(math.isfinite(x) for x in w):
            bad(f"{key}.waypoints[{i}]", f"must be 4 finite numbers [t, x, y, z], got {w}")
        if i and w[0] <= o.waypoints[i - 1][0]:
            bad(f"{key}.waypoints[{i}]", "time must increase from the previous row")
    if len(o.rpy_deg) != 3:
        bad(f"{key}.rpy_deg", "must be 3 angles")


def _check_types(value, tp, key: str, where: str) -> None:
    """Walks a raw YAML value against the dataclass schema, naming the key on a
    mismatch (yaml_load_typed's own messages do not always name it)."""

    def bad(msg):
        raise ScenarioError(f"{where}: '{key}' {msg}")

    if dc.is_dataclass(tp):
        if not isinstance(value, dict):
            bad(f"must be a mapping, got {value!r}")
        fields = {f.name: f for f in dc.fields(tp) if f.name not in ("name", "source")}
        for k, v in value.items():
            sub = f"{key}.{k}" if key else str(k)
            if k not in fields:
                raise ScenarioError(
                    f"{where}: unknown key '{sub}'; known: {', '.join(sorted(fields))}"
                )
            _check_types(v, fields[k].type, sub, where)
    elif typing.get_origin(tp) is list:
        (inner,) = typing.get_args(tp)
        if not isinstance(value, list):
            bad(f"must be a list, got {value!r}")
        for i, v in enumerate(value):
            _check_types(v, inner, f"{key}[{i}]", where)
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            bad(f"must be a number, got {value!r}")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            bad(f"must be a whole number, got {value!r}")
    elif tp is bool:
        if not isinstance(value, bool):
            bad(f"must be true or false, got {value!r}")
    elif tp is str and not isinstance(value, str):
        bad(f"must be a string, got {value!r}")


def _short(message: str) -> str:
    return " ".join(str(message).split())


def load_scenarios(path) -> "dict[str, Scenario]":
    """All scenarios of a YAML file, by name (ScenarioError on any problem)."""
    from pydrake.common.yaml import yaml_load, yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        raw = yaml_load(filename=str(path))
    except Exception as e:  # noqa: BLE001 (yaml syntax errors come in several types)
        raise ScenarioError(f"{path}: not valid YAML: {_short(e)}") from None
    if not isinstance(raw, dict) or not raw:
        raise ScenarioError(f"{path}: expected a mapping of scenario names to scenarios")
    out = {}
    for name, body in raw.items():
        where = f"{path}: scenario '{name}'"
        if not isinstance(body, dict):
            raise ScenarioError(f"{where}: must be a mapping of keys, got {type(body).__name__}")
        if "name" in body or "source" in body:
            raise ScenarioError(f"{where}: 'name' and 'source' are set by the loader")
        if "obstacle" in body and "obstacles" in body:
            raise ScenarioError(f"{where}: give either 'obstacle' or 'obstacles', not both")
        _check_types(body, Scenario, "", where)
        try:
            s = yaml_load_typed(schema=Scenario, filename=str(path), child_name=str(name))
        except Exception as e:  # noqa: BLE001
            raise ScenarioError(f"{where}: {_short(e)}") from None
        _validate(s, where)
        s.name, s.source = str(name), str(path)
        out[str(name)] = s
    return out


def load_scenario(name: str, path=None) -> Scenario:
    """One scenario by name, from `path` (or a shipped file's name) or paper.yaml."""
    path = resolve_scenarios_path(path)
    scenarios = load_scenarios(path)
    if name not in scenarios:
        raise ScenarioError(f"{path}: no scenario named '{name}'; it has {sorted(scenarios)}")
    return scenarios[name]


def paper_scenarios_path() -> Path:
    return Path(__file__).resolve().parent.parent / "scenarios" / "paper.yaml"


def resolve_scenarios_path(name_or_path=None) -> Path:
    """A scenario or campaign file: a path, or the name of a shipped one
    (srs_drake/scenarios/NAME.yaml: paper, beyond, campaign); None gives paper.yaml."""
    if not name_or_path:
        return paper_scenarios_path()
    p = Path(name_or_path)
    shipped = paper_scenarios_path().parent / f"{name_or_path}.yaml"
    if not p.is_file() and p.suffix not in (".yaml", ".yml") and shipped.is_file():
        return shipped
    return p
