"""VectorOtg as a Drake system: one tick alone, and in a diagram fed by stepped targets."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from srs_drake.core.pose import pack_pose, unpack_pose
from srs_drake.core.pose_otg import PoseOtg, VotgConfig
from srs_drake.core.so3 import rotation_exp, rotation_log
from srs_drake.systems.vector_otg import VectorOtg, VectorOtgStatus

P0, R0, PSI0 = np.array([0.5, 0.1, 0.8]), np.eye(3), 0.3


def random_target(rng):
    R = np.array(rotation_exp(rng.normal(0, 0.3, 3))).reshape(3, 3)
    return pack_pose(P0 + rng.normal(0, 0.05, 3), R, PSI0 + rng.normal(0, 0.3))


def test_one_tick_alone_matches_the_pose_generator():
    otg = VectorOtg(P0, R0, PSI0)
    ctx = otg.CreateDefaultContext()
    rng = np.random.default_rng(1)
    target = random_target(rng)
    otg.GetInputPort("pose_target").FixValue(ctx, target)
    otg.GetInputPort("speed_scale").FixValue(ctx, [0.7])
    assert otg.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == pytest.approx(1e-3)
    ref = PoseOtg(P0, R0, PSI0)
    ref.set_target(target[0:3], target[3:12], target[12])
    for _ in range(5):
        nxt = otg.EvalUniquePeriodicDiscreteUpdate(ctx)
        ctx.SetDiscreteState(nxt)
        p, R, psi = ref.step(0.7)
        x = otg.GetOutputPort("pose_command").Eval(ctx)
        np.testing.assert_array_equal(x, pack_pose(p, np.array(R).reshape(3, 3), psi))
    rates = otg.GetOutputPort("pose_rates").Eval(ctx)
    np.testing.assert_allclose(rates[0:3], ref.position.velocity, rtol=0, atol=1e-15)
    status = VectorOtgStatus(*otg.GetOutputPort("status").Eval(ctx))
    assert list(status[:3]) == [1.0, 1.0, 1.0]  # moving: position, orientation, arm angle
    assert status.scaled_ticks == 5 and status.rejected_targets == 0


def test_nan_and_non_rotation_targets_are_ignored_and_counted():
    otg = VectorOtg(P0, R0, PSI0)
    ctx = otg.CreateDefaultContext()
    bad = pack_pose(P0, R0, PSI0)
    bad[1] = np.nan
    otg.GetInputPort("pose_target").FixValue(ctx, bad)
    nxt = otg.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(nxt)
    skew = pack_pose(P0, R0 * 1.5, PSI0)
    otg.GetInputPort("pose_target").FixValue(ctx, skew)
    nxt = otg.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(nxt)
    assert VectorOtgStatus(*otg.GetOutputPort("status").Eval(ctx)).rejected_targets == 2
    np.testing.assert_array_equal(
        otg.GetOutputPort("pose_command").Eval(ctx), pack_pose(P0, R0, PSI0)
    )


def _simulate_stepped_targets(seed, duration=4.0):
    rng = np.random.default_rng(seed)
    times = np.arange(0.0, 2.4 + 1e-9, 0.12)
    targets = [random_target(rng) for _ in times]
    builder = DiagramBuilder()
    values = np.array(targets + [targets[-1]]).T  # the last knot holds the last target
    src = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(np.append(times, 2.52), values))
    )
    otg = builder.AddNamedSystem("vector_otg", VectorOtg(P0, R0, PSI0))
    builder.Connect(src.get_output_port(), otg.GetInputPort("pose_target"))
    log = LogVectorOutput(otg.GetOutputPort("pose_command"), builder, publish_period=1e-3)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(duration)
    data = log.FindLog(sim.get_context()).data()
    return data, targets[-1], otg, diagram.GetSubsystemContext(otg, sim.get_context())


def test_stepped_targets_in_a_diagram_keep_the_bound_and_end_on_the_last_target():
    lim = VotgConfig()
    dt = 1e-3
    for seed in range(3):
        x, last, otg, ctx = _simulate_stepped_targets(seed)
        # Position and arm angle: second difference of the logged command.
        d2p = np.linalg.norm(np.diff(x[0:3], 2, axis=1), axis=0)
        assert d2p.max() <= lim.position_a_max * dt * dt * (1 + 1e-9)
        d2psi = np.abs(np.diff(x[12], 2))
        assert d2psi.max() <= lim.arm_angle_a_max * dt * dt * (1 + 1e-9)
        # Orientation: second difference of the per-tick rotation vectors.
        R = x[3:12].T
        steps = np.array(
            [
                rotation_log(tuple((R[k + 1].reshape(3, 3) @ R[k].reshape(3, 3).T).ravel()))
                for k in range(len(R) - 1)
            ]
        )
        d2R = np.linalg.norm(np.diff(steps, axis=0), axis=1)
        assert d2R.max() <= lim.orientation_a_max * dt * dt * (1 + 1e-9)
        np.testing.assert_array_equal(x[:, -1], last)  # exactly on the last target
        assert list(otg.GetOutputPort("status").Eval(ctx)[:3]) == [0.0, 0.0, 0.0]


def test_the_same_target_resent_every_tick_is_a_no_op():
    rng = np.random.default_rng(4)
    target = random_target(rng)
    logs = []
    for _ in range(2):
        builder = DiagramBuilder()
        src = builder.AddSystem(ConstantVectorSource(target))
        otg = builder.AddSystem(VectorOtg(P0, R0, PSI0))
        builder.Connect(src.get_output_port(), otg.GetInputPort("pose_target"))
        log = LogVectorOutput(otg.GetOutputPort("pose_command"), builder, publish_period=1e-3)
        sim = Simulator(builder.Build())
        sim.AdvanceTo(1.5)
        logs.append(log.FindLog(sim.get_context()).data())
    np.testing.assert_array_equal(logs[0], logs[1])
    p, R, psi = unpack_pose(logs[0][:, -1])
    assert psi == target[12] and np.array_equal(p, target[0:3])


def test_from_configuration_starts_at_the_arms_tip_pose():
    from srs_drake.kinematics import SrsArm

    arm = SrsArm()
    q0 = np.array([0.2, 0.6, -0.1, -1.4, 0.3, 0.8, 0.0])
    otg = VectorOtg.from_configuration(arm, q0)
    x = otg.GetOutputPort("pose_command").Eval(otg.CreateDefaultContext())
    R, p = arm.tip_pose_matrix(q0)
    np.testing.assert_array_equal(x, pack_pose(p, R, arm.arm_angle(q0)))
    assert math.isfinite(x[12])


def _tick(otg, ctx, scale):
    """One VectorOtg tick at this speed scale; the pose command after it."""
    otg.GetInputPort("speed_scale").FixValue(ctx, [scale])
    ctx.SetDiscreteState(otg.EvalUniquePeriodicDiscreteUpdate(ctx))
    return np.array(otg.GetOutputPort("pose_command").Eval(ctx))


def test_a_hold_restarts_the_command_at_rest_from_the_last_one_the_ik_followed():
    """speed_scale 0 (the IK could not solve the command): the command goes back to the
    last one emitted with a scale > 0, at rest, and moves on to the target once the scale
    is back, arriving there; without this it would stop for good where the IK failed."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        otg = VectorOtg(P0, R0, PSI0)
        ctx = otg.CreateDefaultContext()
        target = random_target(rng)
        otg.GetInputPort("pose_target").FixValue(ctx, target)
        followed = None
        for _ in range(rng.integers(20, 60)):
            followed = np.array(otg.GetOutputPort("pose_command").Eval(ctx))
            _tick(otg, ctx, 1.0)  # the IK follows `followed` and the command moves on
        failed = np.array(otg.GetOutputPort("pose_command").Eval(ctx))
        assert not np.array_equal(failed, followed)
        np.testing.assert_array_equal(_tick(otg, ctx, 0.0), followed)
        np.testing.assert_array_equal(otg.GetOutputPort("pose_rates").Eval(ctx), np.zeros(7))
        np.testing.assert_array_equal(_tick(otg, ctx, 0.0), followed)  # still, at rest
        for _ in range(3000):
            last = _tick(otg, ctx, 1.0)
        np.testing.assert_allclose(last, target, atol=1e-9)


def test_unconnected_inputs_keep_the_pose_and_mean_full_speed():
    """No pose_target: the initial pose is kept; no speed_scale: 1 (the command moves at
    full speed toward a fixed target, exactly as PoseOtg with scale 1)."""
    otg = VectorOtg(P0, R0, PSI0)
    ctx = otg.CreateDefaultContext()
    for _ in range(3):
        ctx.SetDiscreteState(otg.EvalUniquePeriodicDiscreteUpdate(ctx))
    np.testing.assert_array_equal(
        otg.GetOutputPort("pose_command").Eval(ctx), pack_pose(P0, R0, PSI0)
    )
    target = random_target(np.random.default_rng(3))
    otg.GetInputPort("pose_target").FixValue(ctx, target)
    ref = PoseOtg(P0, R0, PSI0)
    ref.set_target(target[0:3], target[3:12], target[12])
    for _ in range(50):
        ctx.SetDiscreteState(otg.EvalUniquePeriodicDiscreteUpdate(ctx))
        p, R, psi = ref.step(1.0)
    np.testing.assert_array_equal(
        otg.GetOutputPort("pose_command").Eval(ctx), pack_pose(p, np.array(R).reshape(3, 3), psi)
    )
    assert VectorOtgStatus(*otg.GetOutputPort("status").Eval(ctx)).scaled_ticks == 0
