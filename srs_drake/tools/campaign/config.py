"""The campaign file: CampaignConfig (a base scenario and the ranges to sample), loaded
with yaml_load_typed and validated with one-line errors naming the key."""

import dataclasses as dc
from pathlib import Path

from srs_drake.assembly.methods import method_names
from srs_drake.assembly.scenario import (
    Overrides,
    Scenario,
    ScenarioError,
    check_types,
    one_line,
    resolve_arm_paths,
    resolve_scenarios_path,
    validate_scenario,
)


@dc.dataclass
class HumanReachRanges:
    """The draws of a person's reach (campaigns with obstacle_kind human_arm): the
    shoulder's straight-line distance from the target (m, within the arm's reach) and
    height (m), at least min_standoff (m) horizontally from the robot's base axis; the
    fingertip's peak speed (m/s, a person's hand: 0.5-1.5), the hold at the target (s),
    the elbow's swivel (deg); with probability table_probability a table (a static box:
    table_size, its top at a height in table_height) on the arm's side away from the
    person, its centre table_distance (m) from the base axis, kept clear of the arm's
    task."""

    shoulder_distance: list[float] = dc.field(default_factory=lambda: [0.45, 0.68])
    shoulder_height: list[float] = dc.field(default_factory=lambda: [1.05, 1.45])
    min_standoff: float = 0.45
    peak_speed: list[float] = dc.field(default_factory=lambda: [0.5, 1.5])
    hold: list[float] = dc.field(default_factory=lambda: [0.5, 1.5])
    swivel_deg: list[float] = dc.field(default_factory=lambda: [0.0, 60.0])
    table_probability: float = 0.5
    table_size: list[float] = dc.field(default_factory=lambda: [0.6, 0.8, 0.04])
    table_height: list[float] = dc.field(default_factory=lambda: [0.2, 0.45])
    table_distance: list[float] = dc.field(default_factory=lambda: [0.55, 0.8])


@dc.dataclass
class CampaignConfig:
    description: str = ""
    # Runs per method, the base seed, the methods (a registered method: srs_drake.assembly.methods).
    runs: int = 200
    seed: int = 0
    methods: list[str] = dc.field(default_factory=lambda: list(method_names()))
    # The base scenario: arm, reaction, vOTG, camera and stop-only settings. Its duration,
    # task and obstacles are replaced by each run's draw.
    scenario: Scenario = dc.field(default_factory=Scenario)
    # Per method: overrides of the scenario for that method alone ("key=value" as for
    # --set), e.g. a tuned method's frozen parameters; recorded in campaign.json.
    method_settings: dict[str, list[str]] = dc.field(default_factory=dict)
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
    # The obstacle: "sphere" (the above) or "human_arm" (a person's reach: `human`; the
    # target point as above, `hold` the time before the reach starts, `after` the time
    # after the hand is back at rest).
    obstacle_kind: str = "sphere"
    human: HumanReachRanges = dc.field(default_factory=HumanReachRanges)

    def speed_band(self, speed: float) -> int:
        """Which of three equal bands of the drawn speed range `speed` (the row's
        `speed_mps`) falls in (0, 1, 2; the ends clipped): the sphere's approach speed,
        or for a person's reach the fingertip's peak speed."""
        return sum(speed >= e for e in self.speed_band_edges()[1:3])

    def speed_band_edges(self) -> list[float]:
        """The four edges of the three speed bands (m/s)."""
        lo, hi = self.human.peak_speed if self.obstacle_kind == "human_arm" else self.speed
        return [lo + (hi - lo) * i / 3 for i in range(4)]

    def speed_band_names(self) -> list[str]:
        """The three bands as a report's column heads ("0.50-0.83 m/s")."""
        e = self.speed_band_edges()
        return [f"{e[i]:.2f}-{e[i + 1]:.2f} m/s" for i in range(3)]


class CampaignError(ValueError):
    """A campaign file that cannot be used; the message is one line."""


def validate_campaign(c: CampaignConfig, where: str) -> None:
    def bad(key, msg):
        raise CampaignError(f"{where}: '{key}' {msg}")

    if c.runs < 1:
        bad("runs", f"must be >= 1, got {c.runs}")
    unknown = [m for m in c.methods if m not in method_names()]
    if unknown or not c.methods:
        bad("methods", f"must be a non-empty list of {', '.join(method_names())}, got {c.methods}")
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
    if c.obstacle_kind not in ("sphere", "human_arm"):
        bad("obstacle_kind", f"must be sphere or human_arm, got {c.obstacle_kind!r}")
    h = c.human
    for key in ("shoulder_distance", "shoulder_height", "peak_speed", "hold", "swivel_deg"):
        value = getattr(h, key)
        if len(value) != 2 or not value[0] <= value[1]:
            bad(f"human.{key}", f"must be [min, max] with min <= max, got {value}")
    if not 0.0 < h.peak_speed[0]:
        bad("human.peak_speed", "must be > 0")
    if not 0.0 <= h.table_probability <= 1.0:
        bad("human.table_probability", "must be in [0, 1]")
    if c.task_amplitude > 0.0 and not c.task_speed > 0.0:
        bad("task_speed", "must be > 0 when task_amplitude > 0")
    try:
        validate_scenario(c.scenario, f"{where}: scenario")
    except ScenarioError as e:
        raise CampaignError(str(e)) from None
    for method, settings in c.method_settings.items():
        if method not in c.methods:
            bad(f"method_settings.{method}", f"is not one of the campaign's methods {c.methods}")
        try:  # each method's overrides are valid settings of the scenario
            scenario = Overrides(list(settings)).apply(
                dc.replace(c.scenario), Scenario, f"{where}: method_settings.{method}"
            )
            validate_scenario(scenario, f"{where}: method_settings.{method}")
        except (ScenarioError, ValueError) as e:
            raise CampaignError(one_line(e)) from None


def load_campaign(path, overrides: Overrides | None = None) -> CampaignConfig:
    """A campaign file, with the overrides merged over it (CampaignError naming the file
    and key on any problem)."""
    from pydrake.common.yaml import yaml_load, yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise CampaignError(f"{path}: no such campaign file")
    try:
        raw = yaml_load(filename=str(path))
    except Exception as e:  # noqa: BLE001
        raise CampaignError(f"{path}: not valid YAML: {one_line(e)}") from None
    if not isinstance(raw, dict):
        raise CampaignError(f"{path}: expected a mapping of campaign keys")
    where = str(path)
    try:
        check_types(raw, CampaignConfig, "", where)
    except ScenarioError as e:
        raise CampaignError(str(e)) from None
    try:
        config = yaml_load_typed(schema=CampaignConfig, filename=str(path))
    except Exception as e:  # noqa: BLE001
        raise CampaignError(f"{where}: {one_line(e)}") from None
    if overrides is not None:
        config = overrides.apply(config, CampaignConfig, where, CampaignError)
    resolve_arm_paths(config.scenario.arm, path.parent)
    validate_campaign(config, where)
    config.scenario.source = str(path)
    return config


def resolve_campaign_path(name_or_path) -> Path:
    """A path, or the name of a shipped campaign (srs_drake/scenarios/NAME.yaml)."""
    return resolve_scenarios_path(name_or_path)
