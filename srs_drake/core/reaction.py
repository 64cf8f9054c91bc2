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
from dataclasses import dataclass, field

import numpy as np

from srs_drake.core.geometry import (
    closest_point_on_segment,
    closest_point_on_triangle,
    cross3,
    unit,
)
from srs_drake.core.reaction_params import MODES, PLUS_FIXES, RvgParams, RvgPlusParams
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

_EPS = 1e-9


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
    u_WT = unit(T - W)
    if u_WT is None:
        u_WT = np.asarray(R_WT, float)[:, 2]
    RV_T = _tip_reaction(arm_points, W, T, O, u_WT, params, state, index, closeness, rv)
    k, X, dX, RV_X = _nearest_point_reaction(arm_points, S, E, W, O, u_WT, closeness, rv)
    omega, axis_out, R_theta = _tool_rotation(RV_X - RV_T, W, T, u_WT, params)
    dpsi, sign = _arm_angle_step(arm_points, S, E, W, O, dX, params, state, index, closeness, rv)
    if "tip" not in params.modes:
        RV_T = np.zeros(3)
    return Reaction(RV_T, R_theta, omega, axis_out, dpsi, _NEAREST[k], X.copy(), dX, sign)


_NEAREST = ("P", "E", "A", "W")  # the candidates for X


def _tip_reaction(arm_points, W, T, O, u_WT, params, state, index, closeness, rv):
    """RV_T (eq. 1), measured from T or from the nearest point of the hand segment W-T."""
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
    return rv(dC) * dir_T


def _nearest_point_reaction(arm_points, S, E, W, O, u_WT, closeness, rv):
    """(index, X, its distance, RV_X): X the nearest of P, E, A, W, RV_X by eqs. (1)-(2)."""
    pts = tuple(np.asarray(arm_points[n], float) for n in _NEAREST)
    dists = [float(np.linalg.norm(X - O)) for X in pts]
    k = int(np.argmin(dists))
    X, dX = pts[k], dists[k]
    if dX > _EPS:
        dir_X = (X - O) / dX
    else:  # O on X: push along the arm-plane normal (any finite choice is safe)
        dir_X = unit(cross3(W - S, E - S))
        if dir_X is None:
            dir_X = -u_WT
    if closeness is not None:
        r = closeness.radii[_POINT_RADIUS[_NEAREST[k]]]
        dX = closeness.distance(O, X, closeness.v_points[_NEAREST[k]], r)
    return k, X, dX, rv(dX) * dir_X


def _tool_rotation(mu, W, T, u_WT, params):
    """(omega, axis, R_theta) by eqs. (3)-(6): omega = k_theta |WT x mu| (capped), axis
    unit(mu x u_WT) [fix], mu = RV_X - RV_T."""
    omega = min(params.k_theta * float(np.linalg.norm(cross3(T - W, mu))), params.omega_max)
    cross = cross3(mu, u_WT) if params.signs == "fixed" else cross3(u_WT, mu)
    axis = unit(cross)
    if axis is None or omega <= 0.0 or "wrist" not in params.modes:
        return 0.0, np.zeros(3), np.eye(3)
    return omega, axis, axis_angle_matrix(axis, omega)


def _arm_angle_step(arm_points, S, E, W, O, dX, params, state, index, closeness, rv):
    """(delta psi, its sign) by eqs. (7)-(8): the magnitude from X and Q (the nearest
    point of triangle S, E, W), or with closeness from the threatened point."""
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
    return (sign * mag if "arm" in params.modes else 0.0), sign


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
