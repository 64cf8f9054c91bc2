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

from srs_drake.assembly.driver_settings import (
    DEFAULT_CAMERA_LCM_URL,
    DEFAULT_LCM_URL,
    DriverConfig,
)
from srs_drake.assembly.methods import method_names
from srs_drake.core.barrier_params import BarrierParams
from srs_drake.core.checks import ParameterError
from srs_drake.core.obstacle_memory import FrontEndParams
from srs_drake.core.obstacle_path import BoxSpec, ObstacleSpec
from srs_drake.core.peer_settings import QpParams, StopOnlyConfig
from srs_drake.core.perception import CameraConfig, ExtractorParams
from srs_drake.core.pose_otg import VotgConfig
from srs_drake.core.reaction import RvgParams, RvgPlusParams
from srs_drake.plant.arm_description import ArmDescription

DEFAULT_Q_TASK = [0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0]

# The avoidance methods a scenario can run: assembly.methods (the registry).


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message is one line."""


@dc.dataclass
class ArmConfig(ArmDescription):
    # The description keys (model, packages, tip_frame, tip_offset, base_frame,
    # base_pose, inertia, density, velocity_limits, srs_tolerance) are ArmDescription's.
    # Task configuration: the arm holds the tip pose and arm angle of this q (rad).
    q_task: list[float] = dc.field(default_factory=lambda: list(DEFAULT_Q_TASK))
    # Impedance: per-joint stiffness (1/s^2) and damping ratio.
    stiffness: float = 400.0
    damping_ratio: float = 1.0
    # Plant time step (s).
    time_step: float = 0.001


@dc.dataclass
class TaskConfig:
    # The task the arm follows: [t, dx, dy, dz, dpsi] rows (s, m, rad), offsets of the tip
    # position (world frame) and of the arm angle from the pose of arm.q_task, piecewise
    # linear, held after the last row. Empty: hold the task pose (the paper).
    waypoints: list[list[float]] = dc.field(default_factory=list)


@dc.dataclass
class Scenario:
    description: str = ""
    # Simulated time (s).
    duration: float = 5.0
    arm: ArmConfig = dc.field(default_factory=ArmConfig)
    task: TaskConfig = dc.field(default_factory=TaskConfig)
    obstacle: ObstacleSpec = dc.field(default_factory=ObstacleSpec)
    # Several obstacles: when given, these replace `obstacle`.
    obstacles: list[ObstacleSpec] = dc.field(default_factory=list)
    # Static boxes the arm knows about (a table beside it): rendered, dropped from what
    # perception reports, a collision like the floor's when entered.
    boxes: list[BoxSpec] = dc.field(default_factory=list)
    # The RVG: the paper's parameters, the extensions, its period, points and trigger.
    reaction: RvgParams = dc.field(default_factory=RvgParams)
    votg: VotgConfig = dc.field(default_factory=VotgConfig)
    camera: CameraConfig = dc.field(default_factory=CameraConfig)
    # Several depth cameras (synchronised: one period): when given, these replace
    # `camera`, whose keys are then left at their defaults.
    cameras: list[CameraConfig] = dc.field(default_factory=list)
    extractor: ExtractorParams = dc.field(default_factory=ExtractorParams)
    # The avoidance method of the main run, and the one `srs-drake run` compares with
    # (a registered method: assembly.methods).
    method: str = "rvg"
    baseline: str = "none"
    stop_only: StopOnlyConfig = dc.field(default_factory=StopOnlyConfig)
    # The QP peer (methods qp, qp-vel).
    qp: QpParams = dc.field(default_factory=QpParams)
    # srs-drake's path barrier (method path-barrier).
    barrier: BarrierParams = dc.field(default_factory=BarrierParams)
    # The RVG's fixes beyond the paper (methods rvg-plus, rvg-plus-event, rvg+<fix>).
    rvg_plus: RvgPlusParams = dc.field(default_factory=RvgPlusParams)
    # The perception front end every method but the paper's rvg shares (and the numbers
    # of rvg-plus's memory and near-filter fixes).
    front_end: FrontEndParams = dc.field(default_factory=FrontEndParams)
    # On a real arm (srs-drake robot-sim / control): the LCM bus and the arm's driver.
    lcm_url: str = DEFAULT_LCM_URL
    # The depth images' LCM bus (the camera's and perception's only); lcm_url's value
    # puts them on the one bus.
    camera_lcm_url: str = DEFAULT_CAMERA_LCM_URL
    driver: DriverConfig = dc.field(default_factory=DriverConfig)
    # Set by the loader (not a YAML key): the scenario's name and file.
    name: str = ""
    source: str = ""

    def all_cameras(self) -> "list[CameraConfig]":
        """The depth cameras: `cameras`, or the one `camera`."""
        return list(self.cameras) or [self.camera]

    def one_camera(self) -> CameraConfig:
        """The camera of a process that takes one (the real-arm processes): ScenarioError
        if the scenario has several."""
        if len(self.cameras) > 1:
            raise ScenarioError(
                f"{self.source}: scenario '{self.name}': 'cameras' has {len(self.cameras)} "
                "cameras; the real-arm processes take one"
            )
        return self.first_camera()

    def first_camera(self) -> CameraConfig:
        """The first camera (whose period every camera shares)."""
        return self.all_cameras()[0]


# Keys that moved to the section that is their one home: a file or --set naming the old
# key is refused, naming the new one (the old copies were overwritten or unread).
MOVED_KEYS = {
    "extractor.near_margin": "front_end.near_margin",
    "extractor.link_distance": "front_end.link_distance",
    "rvg_plus.near_margin": "front_end.near_margin",
    "rvg_plus.link_distance": "front_end.link_distance",
    "rvg_plus.memory_time": "front_end.memory_time",
    "rvg_plus.extrapolation_time": "front_end.extrapolation_time",
    "rvg_plus.velocity_filter": "front_end.velocity_filter",
    "qp.velocity_filter": "front_end.velocity_filter",
}

# The sections that are parameter classes of the layers below, each validated by itself.
_SECTIONS = (
    "arm",
    "reaction",
    "votg",
    "camera",
    "extractor",
    "stop_only",
    "qp",
    "barrier",
    "rvg_plus",
    "front_end",
    "driver",
)


def validate_scenario(s: Scenario, where: str) -> None:
    """ScenarioError (one line naming `where` and the key) unless every value is usable."""

    def bad(key, msg):
        raise ScenarioError(f"{where}: '{key}' {msg}")

    for key in ("method", "baseline"):
        if getattr(s, key) not in method_names():
            bad(key, f"must be one of {', '.join(method_names())}, got {getattr(s, key)!r}")
    for i, w in enumerate(s.task.waypoints):
        if len(w) != 5 or not all(math.isfinite(x) for x in w):
            bad(f"task.waypoints[{i}]", f"must be 5 finite numbers [t, dx, dy, dz, dpsi], got {w}")
        if i and w[0] <= s.task.waypoints[i - 1][0]:
            bad(f"task.waypoints[{i}]", "time must increase from the previous row")
    if not (math.isfinite(s.duration) and s.duration > 0.0):
        bad("duration", f"must be a positive number of seconds, got {s.duration}")
    if len(s.arm.q_task) != 7 or not all(math.isfinite(x) for x in s.arm.q_task):
        bad("arm.q_task", "must be 7 finite joint angles")
    for key in ("stiffness", "time_step"):
        if not getattr(s.arm, key) > 0.0:
            bad(f"arm.{key}", "must be > 0")
    sections = [(key, getattr(s, key)) for key in _SECTIONS] + obstacles_with_keys(s)
    sections += [(f"boxes[{i}]", box) for i, box in enumerate(s.boxes)]
    sections += [(f"cameras[{i}]", camera) for i, camera in enumerate(s.cameras)]
    for key, section in sections:
        try:
            section.validate()
        except ParameterError as e:
            bad(f"{key}.{e.field}", e.reason)
    if s.cameras and s.camera != CameraConfig():
        bad("camera", "and cameras are both given: put the first camera's keys in cameras[0]")
    for i, camera in enumerate(s.cameras):
        if camera.period != s.cameras[0].period:
            bad(f"cameras[{i}].period", "must equal cameras[0].period (synchronised cameras)")
    near, margin = s.front_end.near_margin, s.extractor.self_margin
    if not near <= margin:  # the near filter works inside the extractor's margin
        bad(
            "front_end.near_margin", f"must be at most extractor.self_margin ({margin}), got {near}"
        )
    try:  # the RVG and the extractor work on the same number of points
        s.reaction.weights_for(s.reaction.num_points)
    except ParameterError as e:
        bad(f"reaction.{e.field}", e.reason)


def obstacles_with_keys(s: Scenario) -> "list[tuple[str, ObstacleSpec]]":
    """The scenario's obstacles with their YAML keys: `obstacles` if given, else `obstacle`."""
    if s.obstacles:
        return [(f"obstacles[{i}]", o) for i, o in enumerate(s.obstacles)]
    return [("obstacle", s.obstacle)]


def check_types(value, tp, key: str, where: str) -> None:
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
            if k not in fields and sub in MOVED_KEYS:
                raise ScenarioError(
                    f"{where}: '{sub}' is now '{MOVED_KEYS[sub]}' (one home per setting)"
                )
            if k not in fields:
                raise ScenarioError(
                    f"{where}: unknown key '{sub}'; known: {', '.join(sorted(fields))}"
                )
            check_types(v, fields[k].type, sub, where)
    elif typing.get_origin(tp) is dict:
        _, inner = typing.get_args(tp)
        if not isinstance(value, dict):
            bad(f"must be a mapping, got {value!r}")
        for k, v in value.items():
            check_types(v, inner, f"{key}.{k}", where)
    elif typing.get_origin(tp) is list:
        (inner,) = typing.get_args(tp)
        if not isinstance(value, list):
            bad(f"must be a list, got {value!r}")
        for i, v in enumerate(value):
            check_types(v, inner, f"{key}[{i}]", where)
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


def one_line(message) -> str:
    """A message on one line (YAML and parser errors span several)."""
    return " ".join(str(message).split())


@dc.dataclass
class Overrides:
    """Command-line changes merged over a file, as hardware_sim does: `--set key=value`
    (dotted keys, the value in YAML) and `--scenario-text YAML` (a mapping). Both are
    typed and validated exactly as the file is."""

    set_values: list[str] = dc.field(default_factory=list)
    text: str | None = None

    def mapping(self, error=ValueError) -> dict:
        """The overrides as one nested mapping (--scenario-text first, --set over it)."""
        from pydrake.common.yaml import yaml_load

        merged = {}
        if self.text:
            try:
                merged = yaml_load(data=self.text)
            except Exception as e:  # noqa: BLE001 (yaml syntax errors come in several types)
                raise error(f"--scenario-text: not valid YAML: {one_line(e)}") from None
            if not isinstance(merged, dict):
                raise error("--scenario-text: expected a mapping of keys")
        for item in self.set_values:
            key, sep, value = item.partition("=")
            if not sep or not key or any(not part for part in key.split(".")):
                raise error(f"--set {item!r}: expected key=value with a dotted key")
            try:
                parsed = yaml_load(data=f"value: {value}")["value"]
            except Exception as e:  # noqa: BLE001
                raise error(f"--set {key}: not a YAML value: {one_line(e)}") from None
            node = merged
            *parents, leaf = key.split(".")
            for part in parents:
                node = node.setdefault(part, {})
                if not isinstance(node, dict):
                    raise error(f"--set {key}: '{part}' is not a mapping")
            node[leaf] = parsed
        return merged

    def apply(self, config, schema, where: str, error=ValueError):
        """config with the overrides merged over it (a new object); the keys are checked
        against the schema first, so a bad one is refused naming it."""
        from pydrake.common.yaml import yaml_dump, yaml_load_typed

        overrides = self.mapping(error)
        if not overrides:
            return config
        try:
            check_types(overrides, schema, "", f"{where} (overridden)")
        except ScenarioError as e:
            raise error(str(e)) from None
        try:
            return yaml_load_typed(schema=schema, data=yaml_dump(overrides), defaults=config)
        except Exception as e:  # noqa: BLE001
            raise error(f"{where} (overridden): {one_line(e)}") from None


def load_scenarios(path, overrides: Overrides | None = None) -> "dict[str, Scenario]":
    """All scenarios of a YAML file, by name, with the overrides merged over each one
    (ScenarioError on any problem)."""
    from pydrake.common.yaml import yaml_load, yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        raw = yaml_load(filename=str(path))
    except Exception as e:  # noqa: BLE001 (yaml syntax errors come in several types)
        raise ScenarioError(f"{path}: not valid YAML: {one_line(e)}") from None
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
        check_types(body, Scenario, "", where)
        try:
            s = yaml_load_typed(schema=Scenario, filename=str(path), child_name=str(name))
        except Exception as e:  # noqa: BLE001
            raise ScenarioError(f"{where}: {one_line(e)}") from None
        if overrides is not None:
            s = overrides.apply(s, Scenario, where, ScenarioError)
        resolve_arm_paths(s.arm, path.parent)
        validate_scenario(s, where)
        s.name, s.source = str(name), str(path)
        out[str(name)] = s
    return out


def resolve_arm_paths(arm: ArmConfig, folder: Path) -> None:
    """The model file and package folders relative to the scenario file's folder (a
    shipped model's bare name stays as it is)."""
    if not arm.shipped and "://" not in arm.model and not Path(arm.model).is_absolute():
        arm.model = str((folder / arm.model).resolve())
    arm.packages = {
        k: v if "://" in v or Path(v).is_absolute() else str((folder / v).resolve())
        for k, v in arm.packages.items()
    }


def load_scenario(name: str, path=None, overrides: Overrides | None = None) -> Scenario:
    """One scenario by name, from `path` (or a shipped file's name) or paper.yaml."""
    path = resolve_scenarios_path(path)
    scenarios = load_scenarios(path, overrides)
    if name not in scenarios:
        raise ScenarioError(f"{path}: no scenario named '{name}'; it has {sorted(scenarios)}")
    return scenarios[name]


def paper_scenarios_path() -> Path:
    return Path(__file__).resolve().parent.parent / "scenarios" / "paper.yaml"


def resolve_scenarios_path(name_or_path=None) -> Path:
    """A scenario or campaign file: a path, or the name of a shipped one
    (srs_drake/scenarios/NAME.yaml: paper, beyond, iiwa, campaign); None gives paper.yaml."""
    if not name_or_path:
        return paper_scenarios_path()
    p = Path(name_or_path)
    shipped = paper_scenarios_path().parent / f"{name_or_path}.yaml"
    if not p.is_file() and p.suffix not in (".yaml", ".yml") and shipped.is_file():
        return shipped
    return p
