"""The reaction vector generator (RVG) of the paper's section III, with its sign fixes.

From the closest obstacle point O and the arm's representative points S, P, E, A, W, T it
computes how to move the tip (RV_T), turn the tool (R_theta) and swing the arm plane
(delta psi). As printed, eqs. (3)-(8) turn the tool and the arm plane toward the
obstacle; here the tool turns about unit(mu x u_WT) (mu = RV_X - RV_T) and the arm-angle
sign moves the elbow away from O (signs="paper" keeps the printed ones). It then updates
the pose target (eq. (9) with an optional attraction to the task pose) and makes the new
target IK-feasible (core.feasibility) on the arm's branch, with margins from the singular
sets, along the path the vOTG will take.

Vectors "OX" point from the obstacle to the point: OX = X - O. Numpy throughout: this
runs at 8.3 Hz.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np

from srs_drake.core.checks import ParameterError, Parameters
from srs_drake.core.geometry import (
    closest_point_on_segment,
    closest_point_on_triangle,
    cross3,
    unit,
)
from srs_drake.core.so3 import axis_angle_matrix, exp_matrix, log_matrix, orthonormalize

__all__ = [
    "MODES",
    "PLUS_FIXES",
    "Closeness",
    "Reaction",
    "RvgParams",
    "RvgPlusParams",
    "RvgState",
    "combine_reactions",
    "reaction",
    "repulsive_magnitude",
    "update_target",
]

MODES = ("tip", "wrist", "arm")
_EPS = 1e-9


# ---------------------------------------------------------------- parameters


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

    # Obstacle memory: a point the extractor no longer reports is held for memory_time,
    # moved with its estimated velocity for at most extrapolation_time; meanwhile the
    # psi-sign latch is kept and the attraction to the task is suspended.
    memory: bool = True
    memory_time: float = 0.5  # s
    extrapolation_time: float = 0.25  # s
    velocity_filter: float = 0.5  # weight of a new velocity estimate (differences of points)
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
    # Self-filter: a point between near_margin and the extractor's self_margin from the
    # arm's per-link capsules is kept when it joins (link_distance, chained) obstacle
    # points beyond self_margin.
    near_filter: bool = True
    near_margin: float = 0.01  # m
    link_distance: float = 0.015  # m

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""
        for name in PLUS_FIXES:
            v = getattr(self, name)
            self.require(isinstance(v, bool), name, f"must be true or false, got {v!r}")
        for name in (
            "memory_time",
            "extrapolation_time",
            "contact_horizon",
            "near_margin",
            "link_distance",
        ):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0
            self.require(ok, name, f"must be a finite number >= 0, got {v!r}")
        self.require(0.0 < self.velocity_filter <= 1.0, "velocity_filter", "must be in (0, 1]")
        self.require(self.r_perp_min > 0.0, "r_perp_min", "must be > 0")

    def only(self, fix: str) -> "RvgPlusParams":
        """These parameters with `fix` alone switched on (the ablation)."""
        if fix not in PLUS_FIXES:
            raise ValueError(f"unknown fix {fix!r}; known: {', '.join(PLUS_FIXES)}")
        return replace(self, **{f: f == fix for f in PLUS_FIXES})


# ---------------------------------------------------------------- eq. (2)


def repulsive_magnitude(d, d_max: float, rho: float, shape: str = "printed"):
    """rv(d) of eq. (2): D_max (1/2 + 1/2 tanh(4 rho - 8 d)) ("printed", the default) or
    D_max (1/2 + 1/2 tanh(4 - 8 d / rho)) ("normalized"); exactly 0 where the tanh
    argument is below -3 (rv < 0.25 % of D_max). d < 0 counts as 0; never NaN."""
    if not rho > 0.0:
        raise ValueError(f"rho must be > 0, got {rho}")
    if not d_max >= 0.0:
        raise ValueError(f"d_max must be >= 0, got {d_max}")
    d = np.maximum(np.asarray(d, float), 0.0)
    if shape == "printed":
        arg = 4.0 * rho - 8.0 * d
    elif shape == "normalized":
        arg = 4.0 - 8.0 * d / rho
    else:
        raise ValueError(f"shape must be 'printed' or 'normalized', got {shape!r}")
    rv = np.where(arg < -3.0, 0.0, d_max * (0.5 + 0.5 * np.tanh(arg)))
    return float(rv) if rv.ndim == 0 else rv


# ---------------------------------------------------------------- one obstacle point


@dataclass
class RvgState:
    """What the RVG remembers between updates, per obstacle point: the psi sign in use,
    whether it is latched, and the last non-degenerate tip push direction."""

    psi_sign: list[int] = field(default_factory=list)
    latched: list[bool] = field(default_factory=list)
    tip_direction: list[np.ndarray | None] = field(default_factory=list)

    def ensure(self, n: int) -> None:
        while len(self.psi_sign) < n:
            self.psi_sign.append(0)
            self.latched.append(False)
            self.tip_direction.append(None)


@dataclass
class Reaction:
    """The reaction to one (or several, combined) obstacle point(s)."""

    dp_WT: np.ndarray  # RV_T (m), world frame
    R_theta: np.ndarray  # tool rotation, applied as R_WT <- R_theta R_WT
    omega: float  # its angle (rad)
    axis: np.ndarray  # its unit axis (zeros when no rotation)
    dpsi: float  # delta psi (rad)
    nearest: str = ""  # X, the representative point of {P, E, A, W} nearest to O
    p_WX: np.ndarray = field(default_factory=lambda: np.zeros(3))
    distance: float = math.inf  # |OX|
    psi_sign: int = 0  # the sign used for delta psi (after hysteresis and latch)

    @staticmethod
    def none() -> "Reaction":
        return Reaction(np.zeros(3), np.eye(3), 0.0, np.zeros(3), 0.0)


@dataclass(frozen=True)
class Closeness:
    """[ext, rvg-plus "early"] How close a point of the arm is, for eqs. (1)-(8): its
    distance to O less the radius of its link, less the closing speed (the rate at which
    that distance falls, from the arm's and the obstacle's velocities) times `horizon`,
    never below 0. The arm angle's step is then the displacement of the nearest point N
    of S-E-W: a swing by delta psi moves N by r_perp delta psi (r_perp: N's distance to
    the S-W axis), so delta psi = rv(d_N) / r_perp moves it by rv; within r_perp_min of
    the axis, where a swing barely moves N, the step tapers to 0 as rv r_perp /
    r_perp_min^2 (a threat at the wrist is the tip's and the tool's to answer)."""

    radii: tuple  # capsule radii: base column, upper arm, forearm, hand (m)
    horizon: float  # s
    r_perp_min: float  # m
    v_O: np.ndarray  # the obstacle point's velocity (world frame, m/s)
    v_points: dict  # velocities of the arm's points S, P, E, A, W, T (m/s)

    def distance(self, O, X, v_X, radius: float) -> float:
        """The effective distance from O to the surface around arm point X."""
        OX = np.asarray(X, float) - O
        d = float(np.linalg.norm(OX))
        closing = 0.0
        if d > _EPS:
            closing = -float(OX @ (np.asarray(v_X, float) - self.v_O)) / d
        return max(0.0, d - radius - self.horizon * max(0.0, closing))

    def on_segment(self, a: str, b: str, points, O):
        """The nearest point of segment a-b to O, its velocity (interpolated) and the
        fraction along it."""
        A, B = np.asarray(points[a], float), np.asarray(points[b], float)
        C = closest_point_on_segment(A, B, O)
        L2 = float((B - A) @ (B - A))
        f = float((C - A) @ (B - A)) / L2 if L2 > _EPS else 0.0
        v = (1.0 - f) * np.asarray(self.v_points[a]) + f * np.asarray(self.v_points[b])
        return C, v


# The capsule radius index (base, upper arm, forearm, hand) of each representative point.
_POINT_RADIUS = {"P": 1, "E": 1, "A": 2, "W": 2, "T": 3}


def reaction(
    arm_points,
    R_WT,
    p_WO,
    params: RvgParams,
    state: RvgState | None = None,
    index: int = 0,
    closeness: Closeness | None = None,
) -> Reaction:
    """The reaction to one obstacle point O (eqs. (1)-(8) with the sign fixes, caps included).

    arm_points: dict with "S", "P", "E", "A", "W", "T" (world frame, from SrsArm.points of
    the measured configuration); R_WT the tip orientation used for the tool axis. With a
    `state`, the psi sign hysteresis and latch and the degenerate tip direction persist
    across calls (entry `index`). Modes not in params.modes give zero components. With
    `closeness` (rvg-plus), distances are measured as Closeness says; without it, as the
    paper does (point to point).
    """
    S, P, E, A, W, T = (np.asarray(arm_points[k], float) for k in ("S", "P", "E", "A", "W", "T"))
    O = np.asarray(p_WO, float).reshape(3)
    if not np.all(np.isfinite(O)):
        raise ValueError("p_WO contains NaN or inf")
    state = state if state is not None else RvgState()
    state.ensure(index + 1)
    rv = lambda d: repulsive_magnitude(d, params.d_max, params.rho, params.shape)  # noqa: E731
    R_WT = np.asarray(R_WT, float)
    u_WT = unit(T - W)
    if u_WT is None:
        u_WT = R_WT[:, 2]

    # RV_T (eq. 1), measured from T or from the nearest point of the hand segment W-T.
    C = T if params.tip_point == "tip" else closest_point_on_segment(W, T, O)
    OC = C - O
    dC = float(np.linalg.norm(OC))
    if dC > _EPS:
        dir_T = OC / dC
        state.tip_direction[index] = dir_T
    else:
        prev = state.tip_direction[index]
        dir_T = prev if prev is not None else -u_WT
    if closeness is not None:
        _, v_C = closeness.on_segment("W", "T", arm_points, O)
        dC = closeness.distance(O, C, v_C, closeness.radii[3])
    RV_T = rv(dC) * dir_T

    # X: nearest of P, E, A, W; RV_X by eqs. (1)-(2).
    names = ("P", "E", "A", "W")
    pts = (P, E, A, W)
    dists = [float(np.linalg.norm(X - O)) for X in pts]
    k = int(np.argmin(dists))
    X, dX = pts[k], dists[k]
    n_plane = cross3(W - S, E - S)
    if dX > _EPS:
        dir_X = (X - O) / dX
    else:  # O on X: push along the arm-plane normal (any finite choice is safe)
        dir_X = unit(n_plane)
        if dir_X is None:
            dir_X = -u_WT
    if closeness is not None:
        r = closeness.radii[_POINT_RADIUS[names[k]]]
        dX = closeness.distance(O, X, closeness.v_points[names[k]], r)
    RV_X = rv(dX) * dir_X

    # R_theta (eqs. 3-6): omega = k_theta |WT x mu|, axis unit(mu x u_WT) [fix].
    mu = RV_X - RV_T
    WT = T - W
    omega = min(params.k_theta * float(np.linalg.norm(cross3(WT, mu))), params.omega_max)
    cross = cross3(mu, u_WT) if params.signs == "fixed" else cross3(u_WT, mu)
    axis = unit(cross)
    if axis is None or omega <= 0.0 or "wrist" not in params.modes:
        omega, axis_out, R_theta = 0.0, np.zeros(3), np.eye(3)
    else:
        axis_out, R_theta = axis, axis_angle_matrix(axis, omega)

    # delta psi (eqs. 7-8): magnitude from X and Q (nearest point of triangle S, E, W).
    Q = closest_point_on_triangle(S, E, W, O)
    OQ = Q - O
    if closeness is None:
        r_psi = rv(math.sqrt(dX * dX + float(OQ @ OQ)))
        mag = min(params.k_psi * r_psi, params.psi_step_max)
    else:
        r_psi, r_perp = _threatened_point(closeness, arm_points, O, rv)
        r_min = closeness.r_perp_min
        mag = min(r_psi * r_perp / max(r_perp, r_min) ** 2, params.psi_step_max)
    sign = _psi_sign(S, E, W, O, OQ, r_psi, params, state, index)
    dpsi = sign * mag if "arm" in params.modes else 0.0
    if "tip" not in params.modes:
        RV_T = np.zeros(3)
    return Reaction(RV_T, R_theta, omega, axis_out, dpsi, names[k], X.copy(), dX, sign)


def _threatened_point(closeness: Closeness, arm_points, O, rv):
    """rv at the point N of S-E-W nearest to O (its effective distance) and N's distance
    to the S-W axis (how far a unit swing of the arm plane moves it)."""
    best = None
    for a, b, radius in (("S", "E", closeness.radii[1]), ("E", "W", closeness.radii[2])):
        N, v_N = closeness.on_segment(a, b, arm_points, O)
        d = closeness.distance(O, N, v_N, radius)
        if best is None or d < best[0]:
            best = (d, N)
    d, N = best
    S, W = np.asarray(arm_points["S"], float), np.asarray(arm_points["W"], float)
    u = unit(W - S)
    SN = N - S
    r_perp = float(np.linalg.norm(SN - (SN @ u) * u)) if u is not None else 0.0
    return rv(d), r_perp


def _psi_sign(S, E, W, O, OQ, r_psi, params, state, index) -> int:
    if params.signs == "paper":
        # Eq. (8) as printed: + if (u_SE x u_EW) . u_OQ > 0. With the right-hand psi this
        # moves the elbow toward the obstacle.
        u_se, u_ew, u_oq = unit(E - S), unit(W - E), unit(OQ)
        if u_se is None or u_ew is None or u_oq is None:
            return 1
        return 1 if float(cross3(u_se, u_ew) @ u_oq) >= 0.0 else -1
    if r_psi <= 0.0:
        state.latched[index] = False
        return state.psi_sign[index] or 1
    if state.latched[index] and state.psi_sign[index]:
        return state.psi_sign[index]
    u_sw = unit(W - S)
    m = cross3(u_sw, E - S) if u_sw is not None else np.zeros(3)  # dE/dpsi
    EO = E - O
    nm, ne = float(np.linalg.norm(m)), float(np.linalg.norm(EO))
    cos = float(m @ EO) / (nm * ne) if nm > _EPS and ne > _EPS else 0.0
    if abs(cos) < params.psi_sign_threshold:  # in the arm plane, or S, E, W collinear
        sign = state.psi_sign[index] or 1
    else:
        sign = 1 if cos > 0.0 else -1
    state.psi_sign[index] = sign
    state.latched[index] = True
    return sign


def combine_reactions(reactions: list[Reaction], weights, params: RvgParams) -> Reaction:
    """RV = sum_k K_k RV(O_k), each component's magnitude then capped (D_max for the
    position, omega_max for the rotation, psi_step_max for the arm angle)."""
    if not reactions:
        return Reaction.none()
    if len(reactions) == 1 and weights[0] == 1.0:
        return reactions[0]  # the paper's case: already capped, returned unchanged
    dp = sum(w * r.dp_WT for r, w in zip(reactions, weights))
    n = float(np.linalg.norm(dp))
    if n > params.d_max:
        dp = dp * (params.d_max / n)
    w_rot = sum(w * r.omega * r.axis for r, w in zip(reactions, weights))
    omega = float(np.linalg.norm(w_rot))
    if omega > params.omega_max:
        w_rot, omega = w_rot * (params.omega_max / omega), params.omega_max
    axis = w_rot / omega if omega > 0.0 else np.zeros(3)
    dpsi = float(sum(w * r.dpsi for r, w in zip(reactions, weights)))
    dpsi = max(-params.psi_step_max, min(params.psi_step_max, dpsi))
    closest = min(reactions, key=lambda r: r.distance)
    return Reaction(
        dp,
        exp_matrix(w_rot),
        omega,
        axis,
        dpsi,
        closest.nearest,
        closest.p_WX,
        closest.distance,
        closest.psi_sign,
    )


def scale_reaction(rv: Reaction, fraction: float) -> Reaction:
    """The reaction applied over a fraction of an RVG period (the event-triggered RVG
    updates more often, each by the elapsed share of a period, so the reaction per second
    is the periodic one's): RV_T, omega and delta psi times `fraction`."""
    f = float(fraction)
    if f == 1.0:
        return rv
    omega = rv.omega * f
    return Reaction(
        rv.dp_WT * f,
        axis_angle_matrix(rv.axis, omega) if omega > 0.0 else np.eye(3),
        omega,
        rv.axis,
        rv.dpsi * f,
        rv.nearest,
        rv.p_WX,
        rv.distance,
        rv.psi_sign,
    )


def arm_threat_distance(arm_points, p_WO) -> float:
    """Distance from an obstacle point to the arm's skeleton S-E-W-T (m): the event-
    triggered RVG's measure of how close the threat is."""
    S, E, W, T = (np.asarray(arm_points[k], float) for k in ("S", "E", "W", "T"))
    o = np.asarray(p_WO, float)
    return float(
        min(
            np.linalg.norm(o - closest_point_on_segment(a, b, o))
            for a, b in ((S, E), (E, W), (W, T))
        )
    )


# ---------------------------------------------------------------- eq. (9) and feasibility


def update_target(target, rv: Reaction, task, attraction: float):
    """x_{i+1} from x_i = target = (p, R, psi), eq. (9) with an attraction lambda:
    p + RV_T + lambda (p_task - p), R_theta Exp(lambda Log(R_task R^T)) R,
    psi + dpsi + lambda (psi_task - psi)."""
    p, R, psi = target
    p_task, R_task, psi_task = task
    lam = float(attraction)
    p_new = p + rv.dp_WT + lam * (p_task - p)
    if lam > 0.0:
        R_pull = exp_matrix(lam * log_matrix(R_task @ R.T))
        R_new = orthonormalize(rv.R_theta @ R_pull @ R)
    elif rv.omega > 0.0:
        R_new = orthonormalize(rv.R_theta @ R)
    else:  # nothing turns the tool: keep R bit for bit (Gamma = {arm} holds the tip pose)
        R_new = np.array(R, float)
    psi_new = psi + rv.dpsi + lam * (psi_task - psi)
    return p_new, R_new, float(psi_new)
