"""Reads an SrsArm from a MultibodyPlant: axes, axis intersections, limits, base and tip.

Kept apart from kinematics.py so that the pure math imports without pydrake.
"""

from __future__ import annotations

import math

import numpy as np

from srs_drake.core.geometry import closest_points_of_lines, distance_point_to_line


def plant_from_model_file(path):
    """A finalized plant holding the model at `path`, its base welded at the origin."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from srs_drake.plant.models import add_model_package

    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    add_model_package(parser)
    instances = parser.AddModels(str(path))
    if len(instances) != 1:
        raise ValueError(f"{path}: expected one model, found {len(instances)}")
    instance = instances[0]
    world = plant.world_body()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
    if not any(j.parent_body().index() == world.index() for j in joints):
        children = {j.child_body().index() for j in joints}
        roots = [b for b in plant.GetBodyIndices(instance) if b not in children]
        if len(roots) != 1:
            raise ValueError(f"{path}: cannot find the single base link to weld")
        plant.WeldFrames(world.body_frame(), plant.get_body(roots[0]).body_frame())
    plant.Finalize()
    return plant, instance


def read_srs_arm(plant, model_instance, tip_frame, tolerance):
    """The SrsArm of a finalized plant's model instance (see SrsArm.from_plant)."""
    from pydrake.multibody.tree import RevoluteJoint, WeldJoint

    from srs_drake.core.kinematics import SrsArm

    if not plant.is_finalized():
        raise ValueError("SrsArm.from_plant needs a finalized plant")
    if tip_frame is None:
        if not plant.HasFrameNamed("tip", model_instance):
            raise ValueError(
                f"model instance '{plant.GetModelInstanceName(model_instance)}' has no "
                "frame named 'tip'; pass tip_frame"
            )
        tip_frame = plant.GetFrameByName("tip", model_instance)
    # Walk from the tip body to the base: the inbound joint of each body.
    inbound = {}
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
    names = [j.name() for j in chain]
    base_body = chain[0].parent_body()
    welded = {b.index() for b in plant.GetBodiesWeldedTo(plant.world_body())}
    if base_body.index() not in welded:
        raise ValueError(f"the arm's base body '{base_body.name()}' is not welded to the world")
    ctx = plant.CreateDefaultContext()
    for j in chain:
        j.set_angle(ctx, 0.0)
    axes, points = [], []
    for j in chain:
        X_WF = j.frame_on_parent().CalcPoseInWorld(ctx)
        a = X_WF.rotation().matrix() @ np.asarray(j.revolute_axis(), float)
        axes.append(a / np.linalg.norm(a))
        points.append(np.asarray(X_WF.translation(), float))
    tol = float(tolerance)

    def parallel(i, ref, what):
        c = float(axes[i] @ ref)
        if abs(abs(c) - 1.0) > tol:
            raise ValueError(
                f"joint '{names[i]}' (joint {i + 1}) breaks the S-R-S pattern: its axis must "
                f"be parallel to {what} at q = 0 (axes z, y, z, y, z, y, z); cos = {c:.6f}"
            )
        return 1 if c > 0 else -1

    def perpendicular(i, ref, what):
        c = float(axes[i] @ ref)
        if abs(c) > tol:
            raise ValueError(
                f"joint '{names[i]}' (joint {i + 1}) breaks the S-R-S pattern: its axis must "
                f"be perpendicular to {what} at q = 0; cos = {c:.6f}"
            )

    # Shoulder: axes 1, 2, 3 concurrent at S.
    perpendicular(1, axes[0], "joint 1's axis")
    S, _, dist = closest_points_of_lines(points[0], axes[0], points[1], axes[1])
    if dist > tol:
        raise ValueError(
            f"joint '{names[1]}' (joint 2) axis misses joint 1's axis by {dist:.3g} m: "
            "the shoulder is not spherical"
        )
    parallel(2, axes[0], "joint 1's axis")
    d3 = distance_point_to_line(S, points[2], axes[2])
    if d3 > tol:
        raise ValueError(
            f"joint '{names[2]}' (joint 3) axis misses the shoulder point by {d3:.3g} m: "
            "the shoulder is not spherical"
        )
    # Wrist: axes 5, 6, 7 concurrent at W.
    perpendicular(5, axes[4], "joint 5's axis")
    W, _, dist = closest_points_of_lines(points[4], axes[4], points[5], axes[5])
    if dist > tol:
        raise ValueError(
            f"joint '{names[5]}' (joint 6) axis misses joint 5's axis by {dist:.3g} m: "
            "the wrist is not spherical"
        )
    d7 = distance_point_to_line(W, points[6], axes[6])
    if d7 > tol:
        raise ValueError(
            f"joint '{names[6]}' (joint 7) axis misses the wrist point by {d7:.3g} m: "
            "the wrist is not spherical"
        )
    # Base frame B: z along joint 1 (pointing from S towards W), y along joint 2.
    z = axes[0] if float((W - S) @ axes[0]) >= 0.0 else -axes[0]
    y = axes[1]
    x = np.cross(y, z)
    sigma = [0] * 7
    sigma[0] = 1 if float(axes[0] @ z) > 0 else -1
    sigma[1] = 1
    sigma[2] = parallel(2, z, "joint 1's axis")
    sigma[3] = parallel(3, y, "joint 2's axis")
    sigma[4] = parallel(4, z, "joint 1's axis")
    sigma[5] = parallel(5, y, "joint 2's axis")
    sigma[6] = parallel(6, z, "joint 1's axis")
    R_WB = np.column_stack([x, y, z])
    X_W_base = base_body.body_frame().CalcPoseInWorld(ctx)
    o = np.asarray(X_W_base.translation(), float)
    O_B = points[0] + float((o - points[0]) @ z) * z

    # Project onto the base frame (origin O_B on joint 1's axis).
    def in_B(pw):
        return R_WB.T @ (pw - O_B)

    S_B, W_B = in_B(S), in_B(W)
    if abs(S_B[0]) > tol or abs(S_B[1]) > tol:
        raise ValueError("internal: the shoulder point is off joint 1's axis")
    # Elbow: joint 4's axis is the line (a_se, t, z_E) in B (any t); joint 5's axis is
    # (x5, 0, t) and must lie in the arm plane y = 0.
    p4 = in_B(points[3])
    p5 = in_B(points[4])
    if abs(p5[1]) > tol:
        raise ValueError(
            f"joint '{names[4]}' (joint 5) axis is {p5[1]:.3g} m out of the arm plane at "
            "q = 0: an out-of-plane elbow offset is not an S-R-S arm"
        )
    d_bs = float(S_B[2])
    a_se = float(p4[0] - S_B[0])
    d_se = float(p4[2] - S_B[2])
    a_ew = float(p4[0] - p5[0])
    d_ew = float(W_B[2] - p4[2])
    if abs(W_B[0] - p5[0]) > tol:
        raise ValueError("internal: the wrist point is off joint 5's axis")
    if d_se <= 0.0 or d_ew <= 0.0:
        raise ValueError(
            f"joint '{names[3]}' (joint 4): the elbow must lie between shoulder and wrist "
            f"in the zero pose (d_se = {d_se:.4f}, d_ew = {d_ew:.4f} m)"
        )
    # Tip frame relative to the canonical wrist frame (identity rotation in B at q = 0).
    X_WT0 = tip_frame.CalcPoseInWorld(ctx)
    R_7T = R_WB.T @ X_WT0.rotation().matrix()
    p_7T = R_WB.T @ (np.asarray(X_WT0.translation(), float) - W)
    X_7T = (R_7T, p_7T)
    X_WB = (R_WB, O_B)
    lower = [j.position_lower_limits()[0] for j in chain]
    upper = [j.position_upper_limits()[0] for j in chain]
    vel = [min(-j.velocity_lower_limits()[0], j.velocity_upper_limits()[0]) for j in chain]
    effort = [math.inf] * 7
    for ai in plant.GetJointActuatorIndices():
        act = plant.get_joint_actuator(ai)
        for k, j in enumerate(chain):
            if act.joint().index() == j.index():
                effort[k] = act.effort_limit()
    arm = SrsArm(
        d_bs=d_bs,
        d_se=d_se,
        d_ew=d_ew,
        a_se=a_se,
        a_ew=a_ew,
        sigma=sigma,
        q_lower=lower,
        q_upper=upper,
        velocity_limits=vel,
        effort_limits=effort,
        X_WB=X_WB,
        X_7T=X_7T,
        joint_names=names,
    )
    arm.position_indices = tuple(j.position_start() for j in chain)
    arm.velocity_indices = tuple(j.velocity_start() for j in chain)
    _verify_against_plant(arm, plant, ctx, chain, tip_frame, tol)
    return arm


def _verify_against_plant(arm, plant, ctx, chain, tip_frame, tol):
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
