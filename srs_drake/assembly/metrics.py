"""The metrics of one simulated run, from its logs (SI units).

Clearance is the ground truth from the arm's collision geometry and the obstacle's shape
(not from the camera), at every plant step; deviations are measured against the task
pose; the joint-speed ratio is max_i |v_i| / limit_i; the reaction latency is the time
from an obstacle's first entry into the reaction range (ground truth) to the first RVG
update with a non-zero reaction; the return time is how long the arm takes, after the
obstacles have left the reaction range, to be back at the task pose for good (within
RETURN_TOLERANCE).
"""

from __future__ import annotations

import math

import numpy as np

from srs_drake.assembly.diagram import BuiltDiagram, rvg_params
from srs_drake.core.geometry import segment_distances, triangle_distances
from srs_drake.systems.analytic_ik import AnalyticIkStatus
from srs_drake.systems.qp_controller import QpStatus
from srs_drake.systems.reaction_vector_generator import REACTION_FIELDS

# Back at the task pose: within these of it (tip position m, orientation rad, arm angle rad).
RETURN_TOLERANCE = (0.01, 0.02, 0.02)


def _first(mask, times):
    idx = np.flatnonzero(mask)
    return float(times[idx[0]]) if idx.size else math.nan


def read_logs(built: BuiltDiagram, context, start: float = 0.0, end: float = math.inf) -> dict:
    """Every logger's samples in [start, end], with times from start, copied out of the
    finished run's context (which may be reused): the logs every metric here reads."""
    logs = {}
    for name, logger in built.loggers.items():
        log = logger.FindLog(context)
        t, x = log.sample_times(), log.data()
        keep = (t >= start - 1e-9) & (t <= end + 1e-9)
        logs[name] = (t[keep] - start, x[:, keep].copy())
    return logs


def joint_speed_ratio(arm, v) -> float:
    """The peak joint speed over its limit, max_i |v_i| / limit_i, over the samples v (7
    rows); NaN when there is no sample. Every run's and certificate's speed ratio."""
    v = np.asarray(v, float)
    if not v.size:
        return math.nan
    return float((np.abs(v) / arm.velocity_limits[:, None]).max())


def arm_metrics(built: BuiltDiagram, logs) -> dict:
    """Deviations from the task pose (the logged one: it may move), joint speeds and
    limits, IK failures, and whether every state is finite."""
    arm = built.arm
    t, x = logs["arm_state"]
    q, v = x[:7], x[7:]
    task = logs["task_pose"][1]
    n = min(q.shape[1], task.shape[1])
    tips = built.geometry.tip_poses(q[:, :n].T) if built.geometry is not None else None
    dev_p, dev_R, dev_psi = tip_deviation(arm, q[:, :n], task[:, :n], tips)
    lo, hi = arm.q_lower[:, None], arm.q_upper[:, None]
    return {
        "max_tip_position_deviation_m": float(dev_p.max()),
        "max_tip_orientation_deviation_rad": float(dev_R.max()),
        "max_arm_angle_excursion_rad": float(dev_psi.max()),
        "max_joint_speed_ratio": joint_speed_ratio(arm, v),
        **acceleration_ratios(arm, t, v, logs.get("desired_acceleration")),
        "joint_limit_violations": int(np.count_nonzero(np.any((q < lo) | (q > hi), axis=0))),
        "ik_failures": command_failures(logs),
        "finite": bool(np.all(np.isfinite(x))),
        "_deviations": (dev_p, dev_R, dev_psi),
    }


def ground_truth_metrics(built: BuiltDiagram, logs) -> tuple[dict, tuple]:
    """The metrics every run of a plant has, from its ground truth (a simulated run, its
    baseline, a real arm's robot side alike): the least clearance to the obstacle (its
    series added to logs as "true_clearance"), what was hit (contact_metrics), whether
    every state is finite (all_finite) and the arm's motion (arm_metrics, ARM_METRIC_KEYS);
    and the tip's deviations from the task pose, which return_time reads."""
    m = arm_metrics(built, logs)
    t, clearance = true_clearance(built, logs)
    logs["true_clearance"] = (t, clearance[None, :])
    deviations = m.pop("_deviations")
    finite = m.pop("finite")
    return {
        "min_clearance_m": float(clearance.min()),
        **contact_metrics(built, logs, clearance),
        "all_finite": finite,
        **m,
    }, deviations


def acceleration_ratios(arm, t, v, commanded) -> dict:
    """The peak joint acceleration over its limit, commanded (the desired acceleration the
    controller was given, logged each step) and measured (the plant's velocity differenced
    between steps); 0 where the arm has no acceleration limits."""
    limit = arm.acceleration_limits[:, None]
    out = {"max_commanded_acceleration_ratio": 0.0, "max_measured_acceleration_ratio": 0.0}
    if not np.all(np.isfinite(limit)):
        return out
    if commanded is not None:
        out["max_commanded_acceleration_ratio"] = float((np.abs(commanded[1]) / limit).max())
    if t.size > 1:
        out["max_measured_acceleration_ratio"] = measured_acceleration_ratio(arm, t, v)
    return out


def measured_acceleration_ratio(arm, t, v) -> float:
    """The peak measured joint acceleration over its limit, max_i |a_i| / limit_i, the
    velocities v (7 rows) differenced between the samples t (at least two): what a run
    and an oracle certificate reached alike."""
    a = np.diff(v, axis=1) / np.diff(t)[None, :]
    return float((np.abs(a) / arm.acceleration_limits[:, None]).max())


def contact_metrics(built: BuiltDiagram, logs, obstacle_clearance) -> dict:
    """The least clearance to the obstacle, the floor and the arm's own links (m), whether
    any was penetrated, and which ("obstacle", "floor", "box" (a static box of the
    scenario's), "self", comma-separated)."""
    from srs_drake.plant.arm_contact import box_clearance, floor_clearance, self_contact

    q = logs["arm_state"][1][:7].T
    floor = float(floor_clearance(built.geometry, q).min())
    boxes = float(box_clearance(built.model, q, built.scenario.boxes).min())
    own = float(self_contact(built.model, built.scenario.arm.q_task).min_distance(q[::10]).min())
    hit = [
        name
        for name, d in (
            ("obstacle", float(obstacle_clearance.min())),
            ("floor", floor),
            ("box", boxes),
            ("self", own),
        )
        if d < 0.0
    ]
    return {
        "min_floor_clearance_m": floor,
        "min_self_distance_m": own,
        "min_box_clearance_m": boxes,
        "collided": bool(hit),
        "collided_with": ",".join(hit),
    }


def command_failures(logs) -> int | None:
    """Failures of what turns the task into joint commands: the IK's (vOTG methods), or
    the QP's infeasible solves, after which it braked (qp, qp-vel); None where the
    commands came from elsewhere (the robot side of a real arm) or nothing was logged."""
    for name, field in (("ik_status", AnalyticIkStatus), ("qp_status", QpStatus)):
        if name in logs and logs[name][1].size:
            column = "failures" if name == "ik_status" else "infeasible"
            return int(logs[name][1][field._fields.index(column)].max())
    return None


def tip_deviation(arm, q: np.ndarray, task: np.ndarray, tips=None):
    """Per sample: tip position error (m), tool orientation error (rad) and arm-angle
    excursion (rad; pi where the arm angle is undefined) against the task poses (13, N).
    tips: the actual plant's tip poses (N, 4, 4), e.g. ArmGeometry.tip_poses (default:
    the S-R-S formula's, the same for an exact S-R-S arm)."""
    fk = arm.fk_batch(q.T)
    p_T, R_T = (fk["T"], fk["R_WT"]) if tips is None else (tips[:, :3, 3], tips[:, :3, :3])
    dev_p = np.linalg.norm(p_T - task[:3].T, axis=1)
    R_task = task[3:12].T.reshape(-1, 3, 3)
    # The angle of R R_task^T from its trace and its skew part (accurate near 0 and pi).
    M = R_T @ np.transpose(R_task, (0, 2, 1))
    cos = 0.5 * (np.trace(M, axis1=1, axis2=2) - 1.0)
    sin = 0.5 * np.linalg.norm(
        np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], 1),
        axis=1,
    )
    dev_R = np.arctan2(sin, cos)
    dev_psi = np.abs(np.remainder(fk["psi"] - task[12] + np.pi, 2 * np.pi) - np.pi)
    dev_psi[np.isnan(dev_psi)] = np.pi
    return dev_p, dev_R, dev_psi


def return_time(built: BuiltDiagram, logs, deviations, onset=None) -> float:
    """Time from the obstacles last leaving the reaction range (ground truth) until the
    arm is back within RETURN_TOLERANCE of the task pose for good (s). NaN if the obstacles
    never came within range or never left it; inf if the arm had not returned by the end."""
    t = logs["arm_state"][0]
    onset = reaction_onset(built, logs) if onset is None else onset
    if not onset.any() or onset[-1]:
        return math.nan
    i_left = int(np.flatnonzero(onset)[-1]) + 1
    dev_p, dev_R, dev_psi = deviations
    tol_p, tol_R, tol_psi = RETURN_TOLERANCE
    away = (dev_p > tol_p) | (dev_R > tol_R) | (dev_psi > tol_psi)
    away = away[: t.size]
    if away[-1]:
        return math.inf
    later = np.flatnonzero(away[i_left:])
    i_back = i_left + (int(later[-1]) + 1 if later.size else 0)
    return float(t[i_back] - t[i_left])


def true_clearance(built: BuiltDiagram, logs) -> tuple[np.ndarray, np.ndarray]:
    """(times, clearance): the exact clearance (m), the least over the obstacles, at every
    logged plant step; with a capsule among them (a person's arm is three), at the
    monitor's 10 ms samples."""
    specs = built.systems["scripted_obstacle"].bodies
    if any(spec.shape != "sphere" for spec in specs):
        return logs["clearance"][0], logs["clearance"][1][0]
    q = logs["arm_state"][1][:7].T
    centers = logs["obstacle_center"][1].T
    geometry = built.geometry
    return logs["arm_state"][0], np.min(
        [
            geometry.clearance(q, centers[:, 3 * i : 3 * i + 3], sp.radius)
            for i, sp in enumerate(specs)
        ],
        axis=0,
    )


def reaction_onset(built: BuiltDiagram, logs) -> np.ndarray:
    """Per sample, whether an obstacle (ground truth: its surface) is within the range
    where the RVG's active modes react (rv > 0 below the cut-off of eq. (2)): the hand
    segment W-T for RV_T, the nearest of P, E, A, W for R_theta, and
    sqrt(|OX|^2 + |OQ|^2) (Q on the triangle S, E, W) for delta psi. A method without the
    RVG uses the scenario's modes (its range is where the RVG would react)."""
    params = rvg_params(built.scenario, built.method_spec or built.method)
    d_cut = params.cutoff_distance()
    specs = built.systems["scripted_obstacle"].bodies  # capsules: by their centres
    fk = built.arm.fk_batch(logs["arm_state"][1][:7].T)
    centers = logs["obstacle_center"][1].T
    onset = np.zeros(centers.shape[0], bool)
    for i, spec in enumerate(specs):
        c = centers[:, 3 * i : 3 * i + 3]
        d_T = segment_distances(fk["W"], fk["T"], c) - spec.radius
        d_X = np.min([np.linalg.norm(c - fk[n], axis=1) for n in ("P", "E", "A", "W")], axis=0)
        d_X = d_X - spec.radius
        d_Q = np.maximum(triangle_distances(fk["S"], fk["E"], fk["W"], c) - spec.radius, 0.0)
        if "tip" in params.modes:
            onset |= d_T < d_cut
        if "wrist" in params.modes:
            onset |= np.minimum(d_T, d_X) < d_cut
        if "arm" in params.modes:
            onset |= np.hypot(np.maximum(d_X, 0.0), d_Q) < d_cut
    return onset


def reaction_latency(built: BuiltDiagram, logs, onset=None) -> float:
    """Time from an obstacle first entering the RVG's reaction range (ground truth) to
    the first RVG update with a non-zero reaction: one camera frame, the extraction and up
    to one RVG period (a camera frame with trigger = "event"). NaN if it never came within
    range (or the method has no RVG); inf if the RVG never reacted."""
    if "reaction" not in logs:
        return math.nan
    t = logs["arm_state"][0]
    onset = reaction_onset(built, logs) if onset is None else onset
    t_enter = _first(onset, t)
    if math.isnan(t_enter):
        return math.nan
    tr, rv = logs["reaction"]
    f = REACTION_FIELDS
    moving = np.any(rv[f["dp_WT"]] != 0.0, axis=0) | (rv[f["omega"]] > 0.0) | (rv[f["dpsi"]] != 0.0)
    reacting = moving & (tr >= t_enter)
    t_react = _first(reacting, tr)
    return t_react - t_enter if not math.isnan(t_react) else math.inf
