"""Making the RVG's new target IK-feasible (the last step of each update).

The candidate target is accepted if the analytic IK on the arm's branch stays inside the
joint limits, tightened by margins from the singular sets (q2 = 0, q6 = 0, the stretched
elbow) and from the limits themselves, at the target and at points along the straight
path the vOTG will take to it (position line, orientation geodesic, psi line), without a
joint jump between neighbouring points. Otherwise the arm angle is clamped into the
nearest feasible interval, and then the step from the previous target is shortened by
bisection; if nothing is feasible the previous target is kept.

The path check (`path_is_feasible`) runs whole in compiled code (`_path_feasible`: the
path's poses, srs_ik's kernel at each, the limit and jump tests). Its rotations come from
so3.rotation_exp compiled from the same source, and the product with the start rotation is
summed in plain order, so the check is the same on every machine (no BLAS in the loop).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from srs_drake.core import srs_ik
from srs_drake.core.barrier_qp import chain_axes
from srs_drake.core.ik_common import BRANCHES
from srs_drake.core.known_world import FIXED_PAIRS, world_contacts
from srs_drake.core.reaction import RvgParams
from srs_drake.core.so3 import compiled_rotation_exp, exp_matrix, log_matrix, orthonormalize

__all__ = [
    "WorldCheck",
    "branch_limits",
    "feasible_by_component",
    "feasible_target",
    "path_is_feasible",
]


def branch_limits(arm, branch, params: RvgParams):
    """Joint limits of `branch` tightened by the singularity margins (and by
    margin_limits everywhere)."""
    lo, hi = arm.q_lower + params.margin_limits, arm.q_upper - params.margin_limits
    g2, g4, g6 = branch
    if g2 > 0:
        lo[1] = max(lo[1], params.margin_q2)
    else:
        hi[1] = min(hi[1], -params.margin_q2)
    if g6 > 0:
        lo[5] = max(lo[5], params.margin_q6)
    else:
        hi[5] = min(hi[5], -params.margin_q6)
    stretched = arm.sigma[3] * arm.delta
    if g4 > 0:
        lo[3] = max(lo[3], stretched + params.margin_q4)
    else:
        hi[3] = min(hi[3], stretched - params.margin_q4)
    return lo, hi


def _interpolate(a, b, f):
    pa, Ra, sa = a
    pb, Rb, sb = b
    return pa + f * (pb - pa), exp_matrix(f * log_matrix(Rb @ Ra.T)) @ Ra, sa + f * (sb - sa)


class WorldCheck(NamedTuple):
    """The known world a target's path keeps clear of (rvg-plus with known_world): each
    configuration along the path keeps every contact of core.known_world (the floor and
    the base column when `fixed`, the declared boxes always) at least `margin` away, or no
    nearer than the path's start already is (a target never moves the arm closer to a
    world body it is already within the margin of)."""

    chain: np.ndarray  # the S-R-S chain's constants (damper_qp.arm_constants' first 36)
    radii: np.ndarray  # the capsule radii of the shoulder, upper arm, forearm and hand
    world: np.ndarray  # core.known_world.world_array
    fixed: bool
    margin: float

    @classmethod
    def of(cls, arm, radii, boxes, fixed: bool, margin: float) -> WorldCheck:
        from srs_drake.core.damper_qp import arm_constants
        from srs_drake.core.known_world import world_array

        zeros = np.zeros(7)
        chain = arm_constants(arm, np.zeros(4), zeros, zeros)[:36].copy()
        world = world_array(0.0, boxes)  # the scene's floor is at z = 0
        return cls(chain, np.asarray(radii, float), world, bool(fixed), float(margin))


_NO_WORLD = (np.zeros(36), np.zeros(4), np.zeros(2), False, 0.0)


def path_is_feasible(
    arm, start, goal, branch, hint, lo, hi, path_points: int, world: WorldCheck | None = None
) -> bool:
    """IK-feasible (tight limits) at `goal` and at path_points points on the straight
    path (position line, orientation geodesic, psi line) from `start`, without a joint
    jump between neighbouring points; with `world`, clear of the known world along it
    (WorldCheck)."""
    p0, R0, s0 = start
    p1, R1, s1 = goal
    w = log_matrix(R1 @ R0.T)
    chain, radii, known, fixed, margin = _NO_WORLD if world is None else world
    return _path_feasible(
        arm.ik_kernel_constants,
        np.asarray(p0, float),
        np.ascontiguousarray(R0, float),
        float(s0),
        np.asarray(p1, float),
        float(s1),
        w,
        BRANCHES.index(tuple(branch)),
        np.array(hint, float),
        np.asarray(lo, float),
        np.asarray(hi, float),
        int(path_points),
        world is not None,
        chain,
        radii,
        known,
        fixed,
        margin,
    )


@njit(cache=True)
def _world_distances(q, chain, radii, world):
    """The distances of core.known_world's contacts at q."""
    _, _, P, _ = chain_axes(q, chain)
    return world_contacts(P, radii, chain[33:36], world)[2]


@njit(cache=True)
def _path_feasible(
    c,
    p0,
    R0,
    s0,
    p1,
    s1,
    w,
    branch,
    hint,
    lo,
    hi,
    path_points,
    use_world,
    chain,
    radii,
    world,
    fixed,
    margin,
):
    out = np.empty((8, 8))
    R = np.empty((3, 3))
    p = np.empty(3)
    q_prev = hint.copy()
    floor = np.zeros(1)
    if use_world:  # each contact's floor: the margin, or the start's distance if nearer
        floor = np.minimum(_world_distances(hint, chain, radii, world), margin) - 1e-6
    for i in range(1, path_points + 2):
        f = i / (path_points + 1)
        for k in range(3):
            p[k] = p0[k] + f * (p1[k] - p0[k])
        E = compiled_rotation_exp((f * w[0], f * w[1], f * w[2]))
        for r in range(3):
            for k in range(3):
                R[r, k] = E[3 * r] * R0[0, k] + E[3 * r + 1] * R0[1, k] + E[3 * r + 2] * R0[2, k]
        n = srs_ik.solve_pose(c, R, p, s0 + f * (s1 - s0), branch, q_prev, srs_ik.HAS_HINT, out)
        if n < 0:  # out of reach or a singular reference
            return False
        for j in range(7):
            if not lo[j] <= out[0, j] <= hi[j]:
                return False
        for j in range(7):
            if abs(out[0, j] - q_prev[j]) > 1.0:  # crossed a singular arm angle
                return False
        q_prev[:] = out[0, :7]
        if use_world:
            d = _world_distances(q_prev, chain, radii, world)
            for j in range(d.shape[0]):
                if (fixed or j >= FIXED_PAIRS) and d[j] < floor[j]:
                    return False
    return True


def _clamp_psi(arm, pose, branch, lo, hi, margin: float = 1e-3):
    """psi moved into the nearest feasible interval (tight limits), or None."""
    p, R, psi = pose
    intervals = arm.feasible_arm_angles((R, p), branch, q_lower=lo, q_upper=hi)
    if not intervals:
        return None
    w = math.remainder(psi, 2.0 * math.pi)
    best, best_d = None, math.inf
    for a, b in intervals:
        if b - a <= 2 * margin:
            continue
        for shift in (0.0, 2.0 * math.pi, -2.0 * math.pi):
            x = w + shift
            if a + margin <= x <= b - margin:
                return psi
            c = min(max(x, a + margin), b - margin)
            if abs(c - x) < best_d:
                best, best_d = c - x, abs(c - x)
    return None if best is None else psi + best


def feasible_target(
    arm, branch, q_hint, command, previous, candidate, params: RvgParams, world=None
):
    """The candidate target made IK-feasible on `branch` (see the module docstring).

    command: the vOTG's current pose command (the path starts there); previous: the last
    target handed on; candidate: the new one. Tries the candidate, then the candidate with
    psi clamped into the nearest feasible interval, then shrinks the step from `previous`
    by bisection. Returns (pose, factor) with factor 1 for the unchanged candidate, the
    bisection factor in [0, 1) otherwise, and -1 if only `previous` could be kept. world:
    a WorldCheck every accepted path keeps, or None.
    """
    lo, hi = branch_limits(arm, branch, params)
    n = params.path_points

    def ok(pose):
        return path_is_feasible(arm, command, pose, branch, q_hint, lo, hi, n, world)

    if ok(candidate):
        return candidate, 1.0
    clamped_psi = _clamp_psi(arm, candidate, branch, lo, hi)
    if clamped_psi is not None:
        clamped = (candidate[0], candidate[1], clamped_psi)
        if ok(clamped):
            return clamped, 1.0
    lo_f, hi_f = 0.0, 1.0
    best = None
    for _ in range(8):
        f = 0.5 * (lo_f + hi_f)
        pose = _interpolate(previous, candidate, f)
        if ok(pose):
            best, lo_f = (pose, f), f
        else:
            hi_f = f
    if best is not None:
        return best
    return previous, -1.0


def _largest_share(ok, make, steps: int = 6):
    """The pose make(f) for the largest f in [0, 1] found feasible by bisection (f = 1
    tried first), or None if even the smallest tried share is not."""
    if ok(make(1.0)):
        return make(1.0)
    lo_f, hi_f, best = 0.0, 1.0, None
    for _ in range(steps):
        f = 0.5 * (lo_f + hi_f)
        pose = make(f)
        if ok(pose):
            best, lo_f = pose, f
        else:
            hi_f = f
    return best


def _with_reaction(pose, reaction):
    """pose with the whole reaction added (eq. (9)'s reaction part)."""
    p, R, psi = pose
    R_new = orthonormalize(reaction.R_theta @ R) if reaction.omega > 0.0 else R
    return p + reaction.dp_WT, R_new, psi + reaction.dpsi


def feasible_by_component(
    arm, branch, q_hint, command, previous, base, reaction, params, p_WS, world=None
):
    """[ext, rvg-plus "never freeze"] The new target built feasible part by part.

    The whole candidate (base plus the reaction) when it is feasible. Otherwise, base:
    the previous target moved by the task and the attraction (eq. (9) without the
    reaction), taken whole when feasible (else the largest feasible share of the step from
    `previous`); then the reaction's parts are added in turn, delta psi (clamped into the
    nearest feasible arm-angle interval if it leaves it), the tool rotation R_theta and
    RV_T, each whole if the result is feasible, else its largest feasible share; what is
    left of RV_T then slides along the boundary of the reach (its component along the
    shoulder (p_WS) to tip direction removed), again by its largest feasible share. A part
    that cannot move is dropped, the others still move. Returns (pose, parts) with parts
    the number of reaction parts that were cut or dropped. world: as feasible_target's."""
    lo, hi = branch_limits(arm, branch, params)
    n = params.path_points

    def ok(pose):
        return path_is_feasible(arm, command, pose, branch, q_hint, lo, hi, n, world)

    whole = _with_reaction(base, reaction)
    if ok(whole):
        return whole, 0
    pose = _largest_share(ok, lambda f: _interpolate(previous, base, f)) or previous
    cut = 0
    p, R, psi = pose
    if reaction.dpsi != 0.0:
        moved = _largest_share(ok, lambda f: (p, R, psi + f * reaction.dpsi))
        if moved is None or moved[2] != psi + reaction.dpsi:
            cut += 1
            clamped = _clamp_psi(arm, (p, R, psi + reaction.dpsi), branch, lo, hi)
            if clamped is not None and ok((p, R, clamped)):
                moved = (p, R, clamped)
        pose = moved or pose
    p, R, psi = pose
    if reaction.omega > 0.0:
        w = reaction.omega * np.asarray(reaction.axis, float)
        moved = _largest_share(ok, lambda f: (p, exp_matrix(f * w) @ R, psi))
        cut += moved is None or not np.allclose(moved[1], reaction.R_theta @ R)
        pose = moved or pose
    p, R, psi = pose
    dp = np.asarray(reaction.dp_WT, float)
    if np.any(dp != 0.0):
        moved = _largest_share(ok, lambda f: (p + f * dp, R, psi)) or pose
        rest = p + dp - moved[0]
        if np.any(rest != 0.0):  # slide the rest along the reach's boundary
            cut += 1
            p1 = moved[0]
            radial = p1 - np.asarray(p_WS, float)
            u = radial / max(float(np.linalg.norm(radial)), 1e-9)
            tangent = rest - (rest @ u) * u
            moved = _largest_share(ok, lambda f: (p1 + f * tangent, R, psi)) or moved
        pose = moved
    return pose, cut
