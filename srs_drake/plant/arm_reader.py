"""Reads an SrsArm from a MultibodyPlant: axes, axis intersections, limits, base and tip.

The arm is the chain of revolute joints from the model's base up to the tip frame. At
q = 0 the shoulder axes 1-3 must meet in one point S and the wrist axes 5-7 in one point
W (spherical joints), axis 2 must be perpendicular to axis 1, axes 3, 5, 7 parallel to
axis 1 and 4, 6 parallel to axis 2, and joint 5's axis must lie in the arm plane (an
in-plane elbow offset is allowed). The base frame B has z along joint 1 (towards W) and y
along joint 2; lengths and offsets are read in B. A formula FK is then compared with the
plant's at a few configurations. Every refusal names the joint and what it broke.

Real descriptions carry sub-millimetre offsets between axes that meet on the real robot.
Distances up to `tolerance` are accepted: the S-R-S arm is then the one fitted to the
axes (S on joint 1's axis where joint 2's passes closest, W likewise on joint 5's), its
largest offset is reported (`SrsArm.srs_offset`), and srs_offset_warning samples the worst
tip error its IK then makes on the actual plant. Axis directions must match to 1e-6 (cos).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srs_drake.core.geometry import closest_points_of_lines, distance_point_to_line
from srs_drake.core.kinematics import IkError, SrsArm
from srs_drake.plant.arm_description import (
    ArmDescription,
    ModelError,
    revolute_chain,
    warn_once,
)
from srs_drake.plant.arm_plant import plant_from_model_file
from srs_drake.plant.arm_preparation import prepare_arm

ANGLE_TOLERANCE = 1e-6  # |cos| of the angle between axes that must be parallel/perpendicular


def read_srs_arm(plant, model_instance, tip_frame=None, tolerance: float = 1e-6) -> SrsArm:
    """The S-R-S arm of a finalized plant's model instance.

    The arm is the chain of revolute joints from the instance's base up to the tip frame
    (the instance's frame named "tip" unless `tip_frame` is given). Lengths, offsets, axis
    signs, limits and the base pose are read at q = 0; S and W are the intersections of the
    shoulder and wrist axes (not link-frame origins). An arm that is not S-R-S raises
    ValueError naming the joint that breaks the pattern.
    """
    if not plant.is_finalized():
        raise ValueError("reading an SrsArm needs a finalized plant")
    tip_frame = _tip_frame(plant, model_instance, tip_frame)
    chain = revolute_chain(plant, tip_frame)
    ctx = plant.CreateDefaultContext()
    axes = _ZeroPoseAxes(plant, ctx, chain, float(tolerance))
    S, W = axes.spherical_centres()
    R_WB, O_B, sigma = axes.base_frame(S, W, chain[0].parent_body())
    lengths = axes.lengths(R_WB, O_B, S, W)
    # Tip frame relative to the canonical wrist frame (identity rotation in B at q = 0).
    X_WT0 = tip_frame.CalcPoseInWorld(ctx)
    R_7T = R_WB.T @ X_WT0.rotation().matrix()
    p_7T = R_WB.T @ (np.asarray(X_WT0.translation(), float) - W)
    arm = SrsArm(
        **lengths,
        sigma=sigma,
        **_limits(plant, chain),
        X_WB=(R_WB, O_B),
        X_7T=(R_7T, p_7T),
        joint_names=axes.names,
    )
    arm.position_indices = tuple(j.position_start() for j in chain)
    arm.velocity_indices = tuple(j.velocity_start() for j in chain)
    arm.srs_offset = max(axes.offsets, key=lambda o: o[1])
    _verify_against_plant(arm, ctx, chain, tip_frame, 1e-4 + 20.0 * arm.srs_offset[1])
    return arm


def load_srs_arm(
    path,
    tip_frame: str = "tip",
    tolerance: float = 1e-3,
    tip_offset=(0.0, 0.0, 0.0),
    packages=None,
) -> SrsArm:
    """The S-R-S arm of a model file (a shipped model's name, a path or an ArmDescription;
    base welded at the world origin unless the file welds it): the tip is the frame
    `tip_frame` moved by `tip_offset` (m, in that frame), package:// URIs resolve
    through `packages` (name -> folder) and any package.xml above the file, meshes are
    converted (plant.arm_description), and axis offsets up to `tolerance` (m) are accepted
    as S-R-S. A model problem raises ModelError (a ValueError), one line."""
    if isinstance(path, ArmDescription):
        description = path
    else:
        description = ArmDescription(
            model=str(path),
            tip_frame=tip_frame,
            tip_offset=list(tip_offset),
            packages=dict(packages or {}),
            srs_tolerance=tolerance,
        )
    prepared = prepare_arm(description)
    plant, instance = plant_from_model_file(prepared)
    return read_prepared_arm(plant, instance, prepared)[0]


def read_prepared_arm(plant, instance, prepared) -> tuple[SrsArm, object]:
    """(the SrsArm, its tip frame) of a prepared description added to plant as instance:
    what every reader of a user's arm (a model file, a scenario's diagram) does the same
    way, so that a model that is not S-R-S is refused in one line (ModelError naming
    arm.model and the file) and a nearly S-R-S one warned about once."""
    tip = plant.GetFrameByName(prepared.tip_frame_name, instance)
    try:
        arm = read_srs_arm(plant, instance, tip, prepared.srs_tolerance)
    except ValueError as e:
        raise ModelError("arm.model", f"{prepared.source}: {e}") from None
    warn_srs_offset(arm, plant, instance, tip, prepared.source)
    return arm, tip


def warn_srs_offset(arm, plant, instance, tip_frame, source) -> None:
    """Logs srs_offset_warning once per process and model, if the arm is nearly S-R-S."""
    warning = srs_offset_warning(arm, plant, instance, tip_frame)
    if warning:
        warn_once(f"{Path(source).name}: {warning}", str(source))


def srs_offset_warning(arm, plant, instance, tip_frame, samples: int = 200) -> str | None:
    """None for an exact S-R-S arm (offsets below 1 um); else one line with the largest
    offset and the worst tip error (mm, mrad) the fitted arm's IK makes on the actual
    plant over random configurations within the limits (seeded)."""
    where, offset = arm.srs_offset
    if offset < 1e-6:
        return None
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    lo = np.maximum(arm.q_lower, -math.pi)
    hi = np.minimum(arm.q_upper, math.pi)
    worst_p = worst_R = 0.0
    for _ in range(samples):
        q = rng.uniform(lo, hi)
        X = _plant_tip(plant, ctx, arm, tip_frame, q)
        try:
            q_ik = arm.ik_nearest(X, arm.arm_angle(q), q)
        except (IkError, ValueError):
            continue  # a singular draw: the arm angle is undefined there
        Y = _plant_tip(plant, ctx, arm, tip_frame, q_ik)
        worst_p = max(worst_p, float(np.linalg.norm(Y.translation() - X.translation())))
        R = Y.rotation().matrix().T @ X.rotation().matrix()
        worst_R = max(worst_R, math.acos(min(1.0, max(-1.0, 0.5 * (np.trace(R) - 1.0)))))
    return (
        f"nearly S-R-S: the largest axis offset is {offset * 1e3:.3g} mm ({where}); the "
        f"S-R-S IK fitted to the axes misses the actual tip by up to {worst_p * 1e3:.3g} mm "
        f"and {worst_R * 1e3:.3g} mrad ({samples} random configurations)"
    )


def _plant_tip(plant, ctx, arm, tip_frame, q):
    x = plant.GetPositions(ctx)
    x[list(arm.position_indices)] = q
    plant.SetPositions(ctx, x)
    return tip_frame.CalcPoseInWorld(ctx)


def _tip_frame(plant, model_instance, tip_frame):
    if tip_frame is not None:
        return tip_frame
    if not plant.HasFrameNamed("tip", model_instance):
        raise ValueError(
            f"model instance '{plant.GetModelInstanceName(model_instance)}' has no "
            "frame named 'tip'; pass tip_frame"
        )
    return plant.GetFrameByName("tip", model_instance)


@dataclass
class _ZeroPoseAxes:
    """The joint axes at q = 0 (world frame) and the S-R-S pattern checks on them."""

    plant: object
    ctx: object
    chain: list
    tol: float

    def __post_init__(self):
        self.offsets = [("none", 0.0)]  # (where, distance) of every accepted offset
        self.names = [j.name() for j in self.chain]
        for j in self.chain:
            j.set_angle(self.ctx, 0.0)
        self.axes, self.points = [], []
        for j in self.chain:
            X_WF = j.frame_on_parent().CalcPoseInWorld(self.ctx)
            a = X_WF.rotation().matrix() @ np.asarray(j.revolute_axis(), float)
            self.axes.append(a / np.linalg.norm(a))
            self.points.append(np.asarray(X_WF.translation(), float))

    def parallel(self, i, ref, what) -> int:
        """The sign of axis i along ref; ValueError unless they are parallel."""
        c = float(self.axes[i] @ ref)
        if abs(abs(c) - 1.0) > ANGLE_TOLERANCE:
            raise ValueError(
                f"joint '{self.names[i]}' (joint {i + 1}) breaks the S-R-S pattern: its axis "
                f"must be parallel to {what} at q = 0 (axes z, y, z, y, z, y, z); cos = {c:.6f}"
            )
        return 1 if c > 0 else -1

    def perpendicular(self, i, ref, what) -> None:
        c = float(self.axes[i] @ ref)
        if abs(c) > ANGLE_TOLERANCE:
            raise ValueError(
                f"joint '{self.names[i]}' (joint {i + 1}) breaks the S-R-S pattern: its axis "
                f"must be perpendicular to {what} at q = 0; cos = {c:.6f}"
            )

    def _centre(self, first: int, part: str):
        """Where axes first, first + 1 and first + 2 meet (the shoulder or wrist point)."""
        axes, points, names = self.axes, self.points, self.names
        a, b, c = first, first + 1, first + 2
        self.perpendicular(b, axes[a], f"joint {a + 1}'s axis")
        X, _, dist = closest_points_of_lines(points[a], axes[a], points[b], axes[b])
        self.offset(dist, f"joints '{names[a]}' and '{names[b]}'", f"the {part} is not spherical")
        if part == "shoulder":
            self.parallel(c, axes[a], "joint 1's axis")
        d = distance_point_to_line(X, points[c], axes[c])
        self.offset(d, f"joint '{names[c]}' and the {part} point", f"the {part} is not spherical")
        return X

    def offset(self, distance: float, where: str, meaning: str) -> None:
        """Records an offset between axes that should meet; ValueError beyond tol."""
        if distance > self.tol:
            raise ValueError(
                f"{where}: the axes miss each other by {distance * 1e3:.3g} mm at q = 0 "
                f"(tolerance {self.tol * 1e3:.3g} mm, arm.srs_tolerance): {meaning}"
            )
        self.offsets.append((where, float(distance)))

    def spherical_centres(self):
        """(S, W): the shoulder and wrist points."""
        return self._centre(0, "shoulder"), self._centre(4, "wrist")

    def base_frame(self, S, W, base_body):
        """(R_WB, O_B, sigma): z along joint 1 (pointing from S towards W), y along joint
        2, the origin on joint 1's axis level with the base body; the axis signs."""
        axes = self.axes
        z = axes[0] if float((W - S) @ axes[0]) >= 0.0 else -axes[0]
        y = axes[1]
        x = np.cross(y, z)
        sigma = [1 if float(axes[0] @ z) > 0 else -1, 1]
        sigma.append(self.parallel(2, z, "joint 1's axis"))
        sigma.append(self.parallel(3, y, "joint 2's axis"))
        sigma.append(self.parallel(4, z, "joint 1's axis"))
        sigma.append(self.parallel(5, y, "joint 2's axis"))
        sigma.append(self.parallel(6, z, "joint 1's axis"))
        R_WB = np.column_stack([x, y, z])
        o = np.asarray(base_body.body_frame().CalcPoseInWorld(self.ctx).translation(), float)
        O_B = self.points[0] + float((o - self.points[0]) @ z) * z
        return R_WB, O_B, sigma

    def lengths(self, R_WB, O_B, S, W) -> dict:
        """d_bs, d_se, d_ew, a_se, a_ew in the base frame."""
        tol, names = self.tol, self.names

        def in_B(pw):
            return R_WB.T @ (pw - O_B)

        S_B, W_B = in_B(S), in_B(W)
        if abs(S_B[0]) > tol or abs(S_B[1]) > tol:
            raise ValueError("internal: the shoulder point is off joint 1's axis")
        # Elbow: joint 4's axis is the line (a_se, t, z_E) in B (any t); joint 5's axis is
        # (x5, 0, t) and must lie in the arm plane y = 0.
        p4, p5 = in_B(self.points[3]), in_B(self.points[4])
        self.offset(
            abs(float(p5[1])),
            f"joint '{names[4]}' and the arm plane",
            "an out-of-plane elbow offset is not an S-R-S arm",
        )
        if abs(W_B[0] - p5[0]) > tol:
            raise ValueError("internal: the wrist point is off joint 5's axis")
        d_se, d_ew = float(p4[2] - S_B[2]), float(W_B[2] - p4[2])
        if d_se <= 0.0 or d_ew <= 0.0:
            raise ValueError(
                f"joint '{names[3]}' (joint 4): the elbow must lie between shoulder and wrist "
                f"in the zero pose (d_se = {d_se:.4f}, d_ew = {d_ew:.4f} m)"
            )
        return {
            "d_bs": float(S_B[2]),
            "d_se": d_se,
            "d_ew": d_ew,
            "a_se": float(p4[0] - S_B[0]),
            "a_ew": float(p4[0] - p5[0]),
        }


def _limits(plant, chain) -> dict:
    """Position, velocity, acceleration and effort limits of the chain's joints (effort:
    inf where no actuator drives the joint; acceleration: inf where the model gives none)."""
    effort = [math.inf] * 7
    for ai in plant.GetJointActuatorIndices():
        act = plant.get_joint_actuator(ai)
        for k, j in enumerate(chain):
            if act.joint().index() == j.index():
                effort[k] = act.effort_limit()
    return {
        "q_lower": [j.position_lower_limits()[0] for j in chain],
        "q_upper": [j.position_upper_limits()[0] for j in chain],
        "velocity_limits": [
            min(-j.velocity_lower_limits()[0], j.velocity_upper_limits()[0]) for j in chain
        ],
        "acceleration_limits": [
            min(-j.acceleration_lower_limits()[0], j.acceleration_upper_limits()[0]) for j in chain
        ],
        "effort_limits": effort,
    }


def _verify_against_plant(arm, ctx, chain, tip_frame, threshold):
    """Compares the formula FK with the plant's at a few configurations."""
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 7)
        for j, qi in zip(chain, q):
            j.set_angle(ctx, qi)
        X = tip_frame.CalcPoseInWorld(ctx)
        R, p = arm.tip_pose_matrix(q)
        err = max(
            float(np.abs(R - X.rotation().matrix()).max()),
            float(np.abs(p - X.translation()).max()),
        )
        if err > threshold:
            raise ValueError(
                f"the model passed the S-R-S structure checks but its tip pose differs "
                f"from the S-R-S formula by {err:.3g}; it is not an S-R-S arm"
            )
