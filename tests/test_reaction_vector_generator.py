"""ReactionVectorGenerator alone: FixValue + EvalUniquePeriodicDiscreteUpdate."""

import dataclasses as dc

import numpy as np
import pytest

from srs_drake.core.pose import pack_pose, unpack_pose
from srs_drake.core.reaction import RvgParams, RvgState, reaction, update_target
from srs_drake.kinematics import SrsArm
from srs_drake.systems.reaction_vector_generator import ReactionVectorGenerator, RvgStatus

ARM = SrsArm()
Q_TASK = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])


def make(params=None, num_points=1, q_meas=Q_TASK):
    params = dc.replace(params or RvgParams(), num_points=num_points)
    rvg = ReactionVectorGenerator(ARM, Q_TASK, params)
    ctx = rvg.CreateDefaultContext()
    rvg.GetInputPort("arm_state").FixValue(ctx, np.concatenate([q_meas, np.zeros(7)]))
    return rvg, ctx


def tick(rvg, ctx):
    nxt = rvg.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(nxt)


def test_period_and_initial_target_is_the_task_pose():
    rvg, ctx = make()
    assert rvg.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == pytest.approx(0.12)
    R, p = ARM.tip_pose_matrix(Q_TASK)
    np.testing.assert_array_equal(
        rvg.GetOutputPort("pose_target").Eval(ctx), pack_pose(p, R, ARM.arm_angle(Q_TASK))
    )


def test_one_tick_reproduces_the_reaction_function_exactly():
    q_meas = Q_TASK + 0.01  # the measured arm, slightly off the task
    rvg, ctx = make(q_meas=q_meas)
    O = ARM.points(q_meas)["W"] + np.array([0.1, 0.15, 0.0])
    rvg.GetInputPort("obstacle_points").FixValue(ctx, O)
    rvg.GetInputPort("obstacle_found").FixValue(ctx, [1.0])
    tick(rvg, ctx)
    pts = ARM.points(q_meas)
    R_meas, _ = ARM.tip_pose_matrix(q_meas)
    r = reaction(pts, R_meas, O, RvgParams(), RvgState())
    out = rvg.GetOutputPort("reaction").Eval(ctx)
    np.testing.assert_array_equal(out, [*r.dp_WT, r.omega, *r.axis, r.dpsi])
    R, p = ARM.tip_pose_matrix(Q_TASK)
    expected = update_target((p, R, ARM.arm_angle(Q_TASK)), r, (p, R, 0.0), 0.0)
    got = unpack_pose(rvg.GetOutputPort("pose_target").Eval(ctx))
    # The feasibility step left this moderate step unchanged.
    assert RvgStatus(*rvg.GetOutputPort("status").Eval(ctx)).feasibility_adjustments == 0
    np.testing.assert_array_equal(got[0], expected[0])
    np.testing.assert_array_equal(got[1], expected[1])
    assert got[2] == expected[2]
    nearest = rvg.GetOutputPort("nearest_point").Eval(ctx)
    np.testing.assert_array_equal(nearest[:3], r.p_WX)
    assert nearest[3] == ["P", "E", "A", "W"].index(r.nearest)
    assert list(rvg.GetOutputPort("active_modes").Eval(ctx)) == [1.0, 1.0, 1.0]


def test_no_obstacle_keeps_the_target_and_nan_points_are_counted_not_used():
    rvg, ctx = make()
    before = rvg.GetOutputPort("pose_target").Eval(ctx).copy()
    rvg.GetInputPort("obstacle_points").FixValue(ctx, [np.nan, 0.0, 1.0])
    rvg.GetInputPort("obstacle_found").FixValue(ctx, [1.0])
    tick(rvg, ctx)
    rvg.GetInputPort("obstacle_found").FixValue(ctx, [0.0])
    tick(rvg, ctx)
    np.testing.assert_array_equal(rvg.GetOutputPort("pose_target").Eval(ctx), before)
    status = RvgStatus(*rvg.GetOutputPort("status").Eval(ctx))
    assert status == RvgStatus(
        updates=2,
        updates_with_obstacle=0,
        rejected_points=1,
        feasibility_adjustments=0,
        event_updates=0,
        remembered_updates=0,
    )


def test_arm_only_mode_moves_only_the_arm_angle():
    rvg, ctx = make(RvgParams(modes=("arm",)))
    before = unpack_pose(rvg.GetOutputPort("pose_target").Eval(ctx))
    rvg.GetInputPort("obstacle_points").FixValue(ctx, ARM.points(Q_TASK)["E"] + [0, 0.15, 0])
    rvg.GetInputPort("obstacle_found").FixValue(ctx, [1.0])
    for _ in range(5):
        tick(rvg, ctx)
    after = unpack_pose(rvg.GetOutputPort("pose_target").Eval(ctx))
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])
    assert after[2] != before[2]


def test_two_points_and_bad_construction():
    rvg, ctx = make(RvgParams(weights=(1.0, 0.5), num_points=2), num_points=2)
    pts = ARM.points(Q_TASK)
    rvg.GetInputPort("obstacle_points").FixValue(
        ctx, np.concatenate([pts["T"] + [0.1, 0, 0], pts["E"] + [0, 0.1, 0]])
    )
    rvg.GetInputPort("obstacle_found").FixValue(ctx, [1.0, 1.0])
    tick(rvg, ctx)
    assert RvgStatus(*rvg.GetOutputPort("status").Eval(ctx)).updates_with_obstacle == 1
    with pytest.raises(ValueError, match="weights has 2 entries for 1"):
        ReactionVectorGenerator(ARM, Q_TASK, RvgParams(weights=(1.0, 0.5)))
    with pytest.raises(ValueError, match="period"):
        ReactionVectorGenerator(ARM, Q_TASK, RvgParams(period=0.0))


def _simulated(trigger="event", params=None):
    from pydrake.systems.analysis import Simulator

    rvg = ReactionVectorGenerator(ARM, Q_TASK, dc.replace(params or RvgParams(), trigger=trigger))
    sim = Simulator(rvg)
    ctx = sim.get_mutable_context()
    rvg.GetInputPort("arm_state").FixValue(ctx, np.concatenate([Q_TASK, np.zeros(7)]))
    return rvg, sim, ctx


def test_event_trigger_updates_only_while_the_threat_rises():
    params = RvgParams(modes=("tip",))
    rvg, sim, ctx = _simulated(params=params)
    T = ARM.points(Q_TASK)["T"]
    far = T + np.array([0.0, 0.30, 0.0])
    rvg.GetInputPort("obstacle_points").FixValue(ctx, far)
    rvg.GetInputPort("obstacle_found").FixValue(ctx, [1.0])
    sim.AdvanceTo(0.05)  # periodic update at 0; frames at 2 ms and 35.3 ms: same threat
    status = RvgStatus(*rvg.GetOutputPort("status").Eval(ctx))
    assert status.updates == 1 and status.event_updates == 0
    before = unpack_pose(rvg.GetOutputPort("pose_target").Eval(ctx))[0]
    near = T + np.array([0.0, 0.20, 0.0])
    rvg.GetInputPort("obstacle_points").FixValue(ctx, near)
    sim.AdvanceTo(0.07)  # the frame at 68.7 ms sees the nearer point
    status = RvgStatus(*rvg.GetOutputPort("status").Eval(ctx))
    assert status.updates == 2 and status.event_updates == 1
    # The event update applies the elapsed share of a period of the reaction.
    pts = ARM.points(Q_TASK)
    R_meas, _ = ARM.tip_pose_matrix(Q_TASK)
    r = reaction(pts, R_meas, near, params, RvgState())
    fraction = (2e-3 + 2 / 30) / 0.12
    after = unpack_pose(rvg.GetOutputPort("pose_target").Eval(ctx))[0]
    np.testing.assert_allclose(after - before, fraction * r.dp_WT, atol=1e-12)
    sim.AdvanceTo(0.11)  # the next frame (102 ms): the same point, no rise, no update
    assert RvgStatus(*rvg.GetOutputPort("status").Eval(ctx)).event_updates == 1


def test_periodic_trigger_ignores_frames():
    rvg, sim, ctx = _simulated(trigger="periodic")
    rvg.GetInputPort("obstacle_points").FixValue(ctx, ARM.points(Q_TASK)["T"] + [0, 0.2, 0])
    rvg.GetInputPort("obstacle_found").FixValue(ctx, [1.0])
    sim.AdvanceTo(0.25)
    status = RvgStatus(*rvg.GetOutputPort("status").Eval(ctx))
    assert status.updates == 3 and status.event_updates == 0  # at 0, 0.12, 0.24


def _with_moving_task(rows):
    """An RVG whose task_pose comes from TaskPoseSource(rows), no obstacle, the arm held
    at Q_TASK: (task source, rvg, simulator, rvg context)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from srs_drake.systems.task_pose_source import TaskPoseSource

    b = DiagramBuilder()
    task = b.AddSystem(TaskPoseSource(ARM, Q_TASK, rows))
    rvg = b.AddSystem(ReactionVectorGenerator(ARM, Q_TASK, RvgParams()))
    b.Connect(task.get_output_port(), rvg.GetInputPort("task_pose"))
    for name in ("arm_state", "obstacle_points", "obstacle_found"):
        b.ExportInput(rvg.GetInputPort(name), name)
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    d.get_input_port(0).FixValue(ctx, np.concatenate([Q_TASK, np.zeros(7)]))
    d.get_input_port(1).FixValue(ctx, np.zeros(3))
    d.get_input_port(2).FixValue(ctx, [0.0])
    return task, rvg, sim, rvg.GetMyContextFromRoot(ctx)


def test_the_target_follows_a_moving_task_without_an_obstacle():
    rows = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.05, -0.04, 0.03, 0.2]]
    task, rvg, sim, rctx = _with_moving_task(rows)
    sim.AdvanceTo(0.3)  # updates at 0, 0.12, 0.24; lambda = 0 (eq. (9) as printed)
    p, R, psi = unpack_pose(rvg.GetOutputPort("pose_target").Eval(rctx))
    p_task, R_task, psi_task = task.pose(0.24)
    np.testing.assert_allclose(p, p_task, atol=1e-12)
    np.testing.assert_allclose(R, R_task, atol=1e-12)
    assert abs(psi - psi_task) < 1e-12


def test_bad_trigger_is_refused():
    with pytest.raises(ValueError, match="trigger"):
        ReactionVectorGenerator(ARM, Q_TASK, RvgParams(trigger="sometimes"))


def test_a_task_moving_out_of_reach_does_not_carry_the_target_with_it():
    """The target follows the task only as far as it stays feasible (IK within the limits on
    the task's branch): a task that runs out of reach leaves the target at the edge."""
    R, p = ARM.tip_pose_matrix(Q_TASK)
    outward = 0.8 * np.array([p[0], p[1], 0.0]) / np.hypot(p[0], p[1])
    _, rvg, sim, rctx = _with_moving_task([[0.0, 0, 0, 0, 0], [1.0, *outward, 0.0]])
    q = Q_TASK
    moved = 0.0
    for k in range(1, 11):
        sim.AdvanceTo(0.12 * k + 1e-6)
        p_t, R_t, psi_t = unpack_pose(rvg.GetOutputPort("pose_target").Eval(rctx))
        q = ARM.ik_nearest((R_t, p_t), psi_t, q)
        assert ARM.within_limits(q) and ARM.branch(q) == ARM.branch(Q_TASK)
        moved = max(moved, float(np.linalg.norm(p_t - p)))
    assert 0.05 < moved < 0.8  # it followed the task outward, up to the reach limit
