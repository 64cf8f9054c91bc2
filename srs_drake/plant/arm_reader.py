"""Reads an SrsArm from a MultibodyPlant: axes, axis intersections, limits, base and tip.

The arm is the chain of revolute joints from the model's base up to the tip frame. At
q = 0 the shoulder axes 1-3 must meet in one point S and the wrist axes 5-7 in one point
W (spherical joints), axis 2 must be perpendicular to axis 1, axes 3, 5, 7 parallel to
axis 1 and 4, 6 parallel to axis 2, and joint 5's axis must lie in the arm plane (an
in-plane elbow offset is allowed). The base frame B has z along joint 1 (towards W) and y
along joint 2; lengths and offsets are read in B. A formula FK is then compared with the
plant's at a few configurations. Every refusal names the joint and what it broke.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from srs_drake.core.geometry import closest_points_of_lines, distance_point_to_line
from srs_drake.core.kinematics import SrsArm
from srs_drake.plant.arm_plant import plant_from_model_file


def read_srs_arm(plant, model_instance, tip_frame=None, tolerance: float = 1e-6, arm_type=SrsArm):
    """The S-R-S arm of a finalized plant's model instance, as `arm_type` (SrsArm or a
    subclass).

    The arm is the chain of revolute joints from the instance's base up to the tip frame
    (the instance's frame named "tip" unless `tip_frame` is given). Lengths, offsets, axis
    signs, limits and the base pose are read at q = 0; S and W are the intersections of the
    shoulder and wrist axes (not link-frame origins). An arm that is not S-R-S raises
    ValueError naming the joint that breaks the pattern.
    """
    if not plant.is_finalized():
        raise ValueError("reading an SrsArm needs a finalized plant")
    tip_frame = _tip_frame(plant, model_instance, tip_frame)
    chain = _revolute_chain(plant, tip_frame)
    ctx = plant.CreateDefaultContext()
    axes = _ZeroPoseAxes(plant, ctx, chain, float(tolerance))
    S, W = axes.spherical_centres()
    R_WB, O_B, sigma = axes.base_frame(S, W, chain[0].parent_body())
    lengths = axes.lengths(R_WB, O_B, S, W)
    # Tip frame relative to the canonical wrist frame (identity rotation in B at q = 0).
    X_WT0 = tip_frame.CalcPoseInWorld(ctx)
    R_7T = R_WB.T @ X_WT0.rotation().matrix()
    p_7T = R_WB.T @ (np.asarray(X_WT0.translation(), float) - W)
    arm = arm_type(
        **lengths,
        sigma=sigma,
        **_limits(plant, chain),
        X_WB=(R_WB, O_B),
        X_7T=(R_7T, p_7T),
        joint_names=axes.names,
    )
    arm.position_indices = tuple(j.position_start() for j in chain)
    arm.velocity_indices = tuple(j.velocity_start() for j in chain)
    _verify_against_plant(arm, ctx, chain, tip_frame, axes.tol)
    return arm


def load_srs_arm(path, tip_frame_name: str = "tip", tolerance: float = 1e-6, arm_type=SrsArm):
    """The S-R-S arm of a model file (a shipped model's name or a path; base welded at the
    world origin unless the file welds it)."""
    plant, instance = plant_from_model_file(path)
    tip = plant.GetFrameByName(tip_frame_name, instance)
    return read_srs_arm(plant, instance, tip, tolerance, arm_type)


def _tip_frame(plant, model_instance, tip_frame):
    if tip_frame is not None:
        return tip_frame
    if not plant.HasFrameNamed("tip", model_instance):
        raise ValueError(
            f"model instance '{plant.GetModelInstanceName(model_instance)}' has no "
            "frame named 'tip'; pass tip_frame"
        )
    return plant.GetFrameByName("tip", model_instance)


def _revolute_chain(plant, tip_frame) -> list:
    """The seven revolute joints from the base to the tip, base first (welds skipped)."""
    from pydrake.multibody.tree import RevoluteJoint, WeldJoint

    inbound = {}  # the inbound joint of each body
    for ji in plant.GetJointIndices():
        j = plant.get_joint(ji)
        inbound[j.child_body().index()] = j
    chain = []
    body = tip_frame.body()
    world = plant.world_body().index()
    while body.index() != world:
        j = inbound.get(body.index())
        if j is None:
            break
        if isinstance(j, RevoluteJoint):
            chain.append(j)
        elif not isinstance(j, WeldJoint):
            if len(chain) >= 7:
                break  # below the arm's base (e.g. a rail); the weld check reports it
            raise ValueError(
                f"joint '{j.name()}' is a {j.type_name()} joint; an S-R-S arm has only "
                "revolute joints (and welds) between its base and tip"
            )
        body = j.parent_body()
    chain.reverse()
    if len(chain) != 7:
        raise ValueError(
            f"an S-R-S arm has 7 revolute joints between base and tip; found {len(chain)}"
            + (f" ({', '.join(j.name() for j in chain)})" if chain else "")
        )
    base_body = chain[0].parent_body()
    welded = {b.index() for b in plant.GetBodiesWeldedTo(plant.world_body())}
    if base_body.index() not in welded:
        raise ValueError(f"the arm's base body '{base_body.name()}' is not welded to the world")
    return chain


@dataclass
class _ZeroPoseAxes:
    """The joint axes at q = 0 (world frame) and the S-R-S pattern checks on them."""

    plant: object
    ctx: object
    chain: list
    tol: float

    def __post_init__(self):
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
        if abs(abs(c) - 1.0) > self.tol:
            raise ValueError(
                f"joint '{self.names[i]}' (joint {i + 1}) breaks the S-R-S pattern: its axis "
                f"must be parallel to {what} at q = 0 (axes z, y, z, y, z, y, z); cos = {c:.6f}"
            )
        return 1 if c > 0 else -1

    def perpendicular(self, i, ref, what) -> None:
        c = float(self.axes[i] @ ref)
        if abs(c) > self.tol:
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
        if dist > self.tol:
            raise ValueError(
                f"joint '{names[b]}' (joint {b + 1}) axis misses joint {a + 1}'s axis by "
                f"{dist:.3g} m: the {part} is not spherical"
            )
        if part == "shoulder":
            self.parallel(c, axes[a], "joint 1's axis")
        d = distance_point_to_line(X, points[c], axes[c])
        if d > self.tol:
            raise ValueError(
                f"joint '{names[c]}' (joint {c + 1}) axis misses the {part} point by "
                f"{d:.3g} m: the {part} is not spherical"
            )
        return X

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
        if abs(p5[1]) > tol:
            raise ValueError(
                f"joint '{names[4]}' (joint 5) axis is {p5[1]:.3g} m out of the arm plane at "
                "q = 0: an out-of-plane elbow offset is not an S-R-S arm"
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
    """Position, velocity and effort limits of the chain's joints (effort: inf where no
    actuator drives the joint)."""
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
        "effort_limits": effort,
    }


def _verify_against_plant(arm, ctx, chain, tip_frame, tol):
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
        if err > 100.0 * tol:
            raise ValueError(
                f"the model passed the S-R-S structure checks but its tip pose differs "
                f"from the S-R-S formula by {err:.3g}; it is not an S-R-S arm"
            )
