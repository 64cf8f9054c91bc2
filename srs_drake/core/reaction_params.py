"""The RVG's settings: RvgParams (the paper's parameters, its period, points and trigger,
and the extensions) and RvgPlusParams (rvg-plus's fixes). The scenario's `reaction` and
`rvg_plus` sections; core.reaction runs them."""

import math
from dataclasses import dataclass, field, replace

from srs_drake.core.checks import ParameterError, Parameters

MODES = ("tip", "wrist", "arm")


TRIGGERS = ("periodic", "event")


@dataclass
class RvgParams(Parameters):
    """RVG parameters; the paper's values where it gives them ([paper]), extensions marked
    [ext]. The same class is the scenario's `reaction` section."""

    d_max: float = 0.8  # D_max, maximum admissible displacement per update (m) [paper]
    rho: float = 0.25  # shaping factor rho (m) [paper]
    k_theta: float = 1.0  # rad/m^2, eq. (4) [paper]
    k_psi: float = 1.0  # rad/m, eq. (7) [ext: the paper gives none]
    shape: str = "printed"  # "printed" eq. (2) | "normalized" (the text's description)
    tip_point: str = "segment"  # "segment": nearest point of W-T | "tip": T (the paper)
    modes: list[str] = field(default_factory=lambda: list(MODES))  # Gamma [paper]
    attraction: float = 0.0  # lambda: 0 is the paper's eq. (9); 0.2 for new scenarios
    omega_max: float = math.pi / 6  # cap on the tool rotation per update (rad) [ext]
    psi_step_max: float = 0.5  # cap on |delta psi| per update (rad) [ext]
    psi_sign_threshold: float = 0.05  # |cos| below which the psi sign is kept [ext]
    signs: str = "fixed"  # "fixed" (away from the obstacle) | "paper" (as printed: toward)
    weights: list[float] = field(default_factory=list)  # K per obstacle point; [] = all 1
    margin_q2: float = 0.1  # |q2| >= margin on the branch (rad) [ext]
    margin_q6: float = 0.1  # |q6| >= margin (rad) [ext]
    margin_q4: float = 0.3  # |q4 - stretched| >= margin (rad) [ext]
    # Every joint this far inside its limits at the checked points, so that the vOTG's path
    # between them stays inside (rad) [ext].
    margin_limits: float = 0.02
    path_points: int = 8  # feasibility checks along the vOTG's path [ext]
    period: float = 0.12  # update period (s) [paper]
    num_points: int = 1  # obstacle points (the extractor's k nearest clusters) [ext]
    # "periodic": every period (the paper); "event": also on each new camera frame while
    # the threat rises (the nearest obstacle point comes closer) [ext].
    trigger: str = "periodic"

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""

        for name in ("d_max", "k_theta", "k_psi", "omega_max", "psi_step_max"):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0
            self.require(ok, name, f"must be a finite number >= 0, got {v!r}")
        self.require(
            math.isfinite(self.rho) and self.rho > 0.0, "rho", f"must be > 0, got {self.rho!r}"
        )
        for name, allowed in (
            ("shape", ("printed", "normalized")),
            ("tip_point", ("segment", "tip")),
            ("signs", ("fixed", "paper")),
            ("trigger", TRIGGERS),
        ):
            v = getattr(self, name)
            self.require(
                v in allowed, name, f"must be {' or '.join(map(repr, allowed))}, got {v!r}"
            )
        unknown = [m for m in self.modes if m not in MODES]
        self.require(
            not unknown, "modes", f"has unknown mode(s) {unknown}; known: {', '.join(MODES)}"
        )
        self.require(
            0.0 <= self.attraction <= 1.0,
            "attraction",
            f"must be in [0, 1], got {self.attraction!r}",
        )
        self.require(
            0.0 <= self.psi_sign_threshold < 1.0, "psi_sign_threshold", "must be in [0, 1)"
        )
        w = [float(x) for x in self.weights]
        self.require(
            all(math.isfinite(x) and x >= 0.0 for x in w),
            "weights",
            f"must be finite and >= 0, got {self.weights!r}",
        )
        for name in ("margin_q2", "margin_q6", "margin_q4", "margin_limits"):
            self.require(getattr(self, name) >= 0.0, name, "must be >= 0")
        self.require(
            int(self.path_points) == self.path_points and self.path_points >= 0,
            "path_points",
            "must be a whole number >= 0",
        )
        self.require(
            math.isfinite(self.period) and self.period > 0.0,
            "period",
            f"must be > 0, got {self.period!r}",
        )
        self.require(
            int(self.num_points) == self.num_points and self.num_points >= 1,
            "num_points",
            f"must be >= 1, got {self.num_points!r}",
        )

    def weights_for(self, n: int) -> tuple[float, ...]:
        """The weights K for n obstacle points; ValueError if they do not match."""
        if not self.weights:
            return (1.0,) * n
        if len(self.weights) != n:
            raise ParameterError(
                "RvgParams", "weights", f"has {len(self.weights)} entries for {n} obstacle points"
            )
        return tuple(float(x) for x in self.weights)

    def cutoff_distance(self) -> float:
        """Distance beyond which rv(d) is exactly 0."""
        if self.shape == "printed":
            return self.rho / 2.0 + 3.0 / 8.0
        return 7.0 * self.rho / 8.0


# The fixes of rvg-plus, each a switch of RvgPlusParams.
PLUS_FIXES = ("memory", "never_freeze", "early", "near_filter")


@dataclass
class RvgPlusParams(Parameters):
    """[ext] The RVG's fixes beyond the paper (methods rvg-plus and rvg-plus-event; the
    ablation methods rvg+<fix> switch on one alone). The scenario's `rvg_plus` section.
    Chosen from the campaign's failure analysis and the arm's speed limits, not tuned on
    the campaign's draws."""

    # Obstacle memory (its times: the scenario's front_end section): a point the extractor
    # no longer reports is held and moved with its estimated velocity; meanwhile the
    # psi-sign latch is kept and the attraction to the task is suspended.
    memory: bool = True
    # Never freeze: feasibility per component (the task and attraction part first, then
    # delta psi, the tool rotation, RV_T), each reaction component cut to the largest
    # feasible share instead of the whole step being dropped; and the vOTG synchronised,
    # so that it takes the straight path the feasibility step checks (independent groups
    # leave it when a large psi step arrives, and the IK then holds).
    never_freeze: bool = True
    # Earlier and rate-aware: distances from the link surfaces, shortened by the closing
    # speed times contact_horizon, and delta psi as a displacement of the threatened point
    # of S-E-W (k_psi = 1 / its distance r_perp to the S-W axis, tapering to 0 within
    # r_perp_min of the axis).
    early: bool = True
    contact_horizon: float = 0.3  # s
    r_perp_min: float = 0.1  # m
    # Near self-filter (its numbers: front_end): obstacle points near the arm kept when
    # they join the obstacle's other points.
    near_filter: bool = True
    # The known world (core.known_world): every target's path keeps the arm's segments
    # world_margin from the floor and its base column and from each declared box (or no
    # nearer than they already are); the boxes alone without it. Off: rvg-plus as the
    # recorded campaigns ran it.
    known_world: bool = False
    world_margin: float = 0.02  # m

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""
        for name in PLUS_FIXES:
            v = getattr(self, name)
            self.require(isinstance(v, bool), name, f"must be true or false, got {v!r}")
        v = self.contact_horizon
        ok = isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0
        self.require(ok, "contact_horizon", f"must be a finite number >= 0, got {v!r}")
        self.require(self.r_perp_min > 0.0, "r_perp_min", "must be > 0")
        v = self.known_world
        self.require(isinstance(v, bool), "known_world", f"must be true or false, got {v!r}")
        v = self.world_margin
        ok = isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0
        self.require(ok, "world_margin", f"must be a finite number >= 0, got {v!r}")

    def only(self, fix: str) -> "RvgPlusParams":
        """These parameters with `fix` alone switched on (the ablation)."""
        if fix not in PLUS_FIXES:
            raise ValueError(f"unknown fix {fix!r}; known: {', '.join(PLUS_FIXES)}")
        return replace(self, **{f: f == fix for f in PLUS_FIXES})
