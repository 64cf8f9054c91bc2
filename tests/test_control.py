"""ImpedanceController with the 1 ms plant, and AnalyticIk with VectorOtg."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder, InputPortSelection, OutputPortSelection
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Linearize,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from srs_drake.core.pose import pack_pose
from srs_drake.core.pose_otg import VotgConfig
from srs_drake.core.so3 import rotation_angle_between
from srs_drake.kinematics import srs_arm_from_model_file
from srs_drake.plant.arm_plant import add_arm_plant, make_controller_plant
from srs_drake.plant.models import ARM, model_path
from srs_drake.systems.analytic_ik import (
    HOLD_BAD_INPUT,
    HOLD_LIMITS,
    HOLD_NO_SOLUTION,
    AnalyticIk,
    AnalyticIkStatus,
)
from srs_drake.systems.impedance_controller import ImpedanceController, impedance_gains
from srs_drake.systems.vector_otg import VectorOtg

Q_TASK = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])
STIFFNESS, ZETA = 400.0, 1.0
BUDGET = srs_arm_from_model_file(model_path(ARM))  # the model's limits (SrsArm() has none)
# The same arm without its acceleration budget: the IK's exactness and the speed governor
# are tested on it (the budget's own tests use BUDGET).
IIWA = srs_arm_from_model_file(model_path(ARM))
IIWA.acceleration_limits = np.full(7, np.inf)


def closed_loop(desired_source, accel_source=None, q0=Q_TASK):
    builder = DiagramBuilder()
    plant, _, inst = add_arm_plant(builder, q0=q0)
    ctrl = builder.AddNamedSystem(
        "controller",
        ImpedanceController(
            make_controller_plant(),
            STIFFNESS,
            ZETA,
            has_reference_acceleration=accel_source is not None,
        ),
    )
    src = builder.AddSystem(desired_source)
    builder.Connect(plant.get_state_output_port(inst), ctrl.GetInputPort("estimated_state"))
    builder.Connect(src.get_output_port(), ctrl.GetInputPort("desired_state"))
    if accel_source is not None:
        acc = builder.AddSystem(accel_source)
        builder.Connect(acc.get_output_port(), ctrl.GetInputPort("desired_acceleration"))
    builder.Connect(ctrl.GetOutputPort("actuation"), plant.get_actuation_input_port(inst))
    log = LogVectorOutput(plant.get_state_output_port(inst), builder, publish_period=1e-3)
    return builder.Build(), plant, inst, log


def test_holds_the_task_pose_under_gravity():
    diagram, plant, inst, _ = closed_loop(ConstantVectorSource(np.r_[Q_TASK, np.zeros(7)]))
    sim = Simulator(diagram)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetPositions(ctx, inst, Q_TASK + 0.02)  # start off the pose
    sim.AdvanceTo(2.0)
    q = plant.GetPositions(plant.GetMyContextFromRoot(sim.get_context()), inst)
    assert np.abs(q - Q_TASK).max() < 1e-4


def test_tracks_a_smooth_joint_trajectory():
    t = np.linspace(0.0, 4.0, 201)
    amp = np.array([0.3, 0.2, 0.3, 0.25, 0.4, 0.3, 0.5])
    w = 2 * np.pi * 0.5
    q = Q_TASK[:, None] + amp[:, None] * np.sin(w * t)[None, :]
    traj = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        t, q, (amp * w)[:, None], (amp * w * np.cos(w * 4.0))[:, None]
    )
    qd = traj.derivative(1)
    diagram, plant, inst, log = closed_loop(
        TrajectorySource(traj, output_derivative_order=1),
        TrajectorySource(traj.derivative(2)),
        q0=q[:, 0],
    )
    sim = Simulator(diagram)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetVelocities(ctx, inst, qd.value(0.0).ravel())
    sim.AdvanceTo(4.0)
    data = log.FindLog(sim.get_context())
    ts = data.sample_times()
    err = data.data()[:7] - traj.vector_values(ts)
    rms, worst = float(np.sqrt(np.mean(err**2))), float(np.abs(err).max())
    print(f"tracking error: RMS {rms:.2e} rad, max {worst:.2e} rad")
    assert worst < 2e-3 and rms < 5e-4


def test_linearized_closed_loop_matches_the_gains():
    """Discrete eigenvalues inside the unit circle, equal to the roots of the
    semi-implicit-Euler error dynamics z^2 - (2 - D h - K h^2) z + (1 - D h) (the exact
    inverse dynamics decouple the joints), and the natural frequency and damping they
    imply equal sqrt(K) and zeta to within the discretisation (2 %)."""
    diagram, plant, inst, _ = closed_loop(ConstantVectorSource(np.r_[Q_TASK, np.zeros(7)]))
    assert diagram.IsDifferenceEquationSystem() == (True, 1e-3)
    ctx = diagram.CreateDefaultContext()
    lin = Linearize(
        diagram,
        ctx,
        input_port_index=InputPortSelection.kNoInput,
        output_port_index=OutputPortSelection.kNoOutput,
        equilibrium_check_tolerance=1e-6,
    )
    ev = np.linalg.eigvals(lin.A())
    assert np.abs(ev).max() < 1.0
    K, D = impedance_gains(np.full(7, STIFFNESS), ZETA)
    h = 1e-3
    roots = np.roots([1.0, -(2 - D[0] * h - K[0] * h * h), 1 - D[0] * h])
    expected = np.sort(np.tile(roots, 7).real)
    np.testing.assert_allclose(np.sort(ev.real), expected, atol=1e-6)
    s = np.log(roots.astype(complex)) / h
    omega = math.sqrt((s[0] * s[1]).real)
    zeta = -(s[0] + s[1]).real / (2 * omega)
    assert omega == pytest.approx(math.sqrt(STIFFNESS), rel=0.02)
    assert zeta == pytest.approx(ZETA, rel=0.02)


def test_same_torques_as_drakes_inverse_dynamics_controller():
    robot = make_controller_plant()
    K, D = impedance_gains(np.full(7, STIFFNESS), ZETA)
    idc = InverseDynamicsController(robot, K, np.zeros(7), D, True)
    ours = ImpedanceController(robot, STIFFNESS, ZETA, clamp=False)
    ci, co = idc.CreateDefaultContext(), ours.CreateDefaultContext()
    rng = np.random.default_rng(1)
    arm = IIWA
    for _ in range(200):
        x = np.r_[rng.uniform(arm.q_lower, arm.q_upper), rng.normal(0, 1, 7)]
        xd = np.r_[rng.uniform(arm.q_lower, arm.q_upper), rng.normal(0, 1, 7)]
        ad = rng.normal(0, 2, 7)
        idc.get_input_port_estimated_state().FixValue(ci, x)
        idc.get_input_port_desired_state().FixValue(ci, xd)
        idc.get_input_port_desired_acceleration().FixValue(ci, ad)
        ours.GetInputPort("estimated_state").FixValue(co, x)
        ours.GetInputPort("desired_state").FixValue(co, xd)
        ours.GetInputPort("desired_acceleration").FixValue(co, ad)
        a = idc.get_output_port_control().Eval(ci)
        b = ours.GetOutputPort("actuation").Eval(co)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


def test_without_reference_acceleration_there_is_no_port_and_a_d_is_zero():
    robot = make_controller_plant()
    K, D = impedance_gains(np.full(7, STIFFNESS), ZETA)
    idc = InverseDynamicsController(robot, K, np.zeros(7), D, False)
    ours = ImpedanceController(
        robot, STIFFNESS, ZETA, clamp=False, has_reference_acceleration=False
    )
    assert not ours.HasInputPort("desired_acceleration")
    assert ours.CreateDefaultContext().num_total_states() == 0  # no PID integral state
    ci, co = idc.CreateDefaultContext(), ours.CreateDefaultContext()
    rng = np.random.default_rng(2)
    for _ in range(100):
        x = np.r_[rng.uniform(-2, 2, 7), rng.normal(0, 1, 7)]
        xd = np.r_[rng.uniform(-2, 2, 7), rng.normal(0, 1, 7)]
        idc.get_input_port_estimated_state().FixValue(ci, x)
        idc.get_input_port_desired_state().FixValue(ci, xd)
        ours.GetInputPort("estimated_state").FixValue(co, x)
        ours.GetInputPort("desired_state").FixValue(co, xd)
        a = idc.get_output_port_control().Eval(ci)
        np.testing.assert_allclose(ours.GetOutputPort("actuation").Eval(co), a, rtol=0, atol=1e-9)


def test_torque_is_clamped_and_saturation_flagged():
    ctrl = ImpedanceController(make_controller_plant(), STIFFNESS, ZETA)
    ctx = ctrl.CreateDefaultContext()
    ctrl.GetInputPort("estimated_state").FixValue(ctx, np.r_[Q_TASK, np.zeros(7)])
    ctrl.GetInputPort("desired_state").FixValue(ctx, np.r_[Q_TASK + 2.0, np.zeros(7)])
    ctrl.GetInputPort("desired_acceleration").FixValue(ctx, np.zeros(7))
    tau = ctrl.GetOutputPort("actuation").Eval(ctx)
    limits = np.array([320, 320, 176, 176, 110, 40, 40])
    assert np.all(np.abs(tau) <= limits + 1e-12)
    assert ctrl.GetOutputPort("saturation").Eval(ctx).sum() >= 1


# ---------------------------------------------------------------- AnalyticIk


def ik_context(arm, q0, command):
    ik = AnalyticIk(arm, q0)
    ctx = ik.CreateDefaultContext()
    ik.GetInputPort("pose_command").FixValue(ctx, command)
    return ik, ctx


def step(system, ctx):
    nxt = system.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(nxt)


def test_psi_sweep_keeps_the_tip_pose_in_drakes_fk():
    arm = IIWA
    plant = MultibodyPlant(0.0)
    from pydrake.multibody.parsing import Parser

    Parser(plant).AddModels(str(model_path(ARM)))
    plant.Finalize()
    pctx = plant.CreateDefaultContext()
    tip = plant.GetFrameByName("tip")
    R, p = arm.tip_pose_matrix(Q_TASK)
    psi0 = arm.arm_angle(Q_TASK)
    ik, ctx = ik_context(arm, Q_TASK, pack_pose(p, R, psi0))
    for k in range(400):
        ik.GetInputPort("pose_command").FixValue(ctx, pack_pose(p, R, psi0 + 0.001 * k))
        step(ik, ctx)
        q = ik.GetOutputPort("desired_state").Eval(ctx)[:7]
        plant.SetPositions(pctx, q)
        X = tip.CalcPoseInWorld(pctx)
        assert np.abs(X.translation() - p).max() < 1e-9
        assert rotation_angle_between(X.rotation().matrix(), R) < 1e-9
    assert AnalyticIkStatus(*ik.GetOutputPort("status").Eval(ctx)).failures == 0


def test_unreachable_or_beyond_limits_holds_the_last_safe_command():
    arm = IIWA
    R, p = arm.tip_pose_matrix(Q_TASK)
    ik, ctx = ik_context(arm, Q_TASK, pack_pose(p, R, arm.arm_angle(Q_TASK)))
    step(ik, ctx)
    safe = ik.GetOutputPort("desired_state").Eval(ctx)[:7].copy()
    cases = [
        (pack_pose(p + [2.0, 0, 0], R, 0.0), HOLD_NO_SOLUTION),  # out of reach
        (pack_pose(p, R, arm.arm_angle(Q_TASK) + 3.0), None),  # a big jump or limits
        (np.full(13, np.nan), 1),  # NaN
        (pack_pose(p, R * 1.3, 0.0), 1),  # not a rotation
    ]
    for k, (command, code) in enumerate(cases, start=1):
        ik.GetInputPort("pose_command").FixValue(ctx, command)
        xd = ik.GetOutputPort("desired_state").Eval(ctx)
        np.testing.assert_array_equal(xd[:7], safe)
        assert not xd[7:].any() and np.all(np.isfinite(xd))
        status = AnalyticIkStatus(*ik.GetOutputPort("status").Eval(ctx))
        assert status.failures == k and (code is None or status.code == code)
        assert ik.GetOutputPort("speed_scale").Eval(ctx)[0] == 0.0
        step(ik, ctx)  # the periodic update stores the held command
    # A reachable target whose solution breaks a joint limit.
    q_lim = Q_TASK.copy()
    q_lim[0] = arm.q_upper[0] + 0.05
    R2, p2 = arm.tip_pose_matrix(q_lim)
    q_near = Q_TASK.copy()
    q_near[0] = arm.q_upper[0] - 0.1
    ik, ctx = ik_context(arm, q_near, pack_pose(p2, R2, arm.arm_angle(q_lim)))
    assert AnalyticIkStatus(*ik.GetOutputPort("status").Eval(ctx)).code == HOLD_LIMITS


def test_bad_construction():
    arm = IIWA
    with pytest.raises(ValueError, match="q0"):
        AnalyticIk(arm, np.zeros(6))
    with pytest.raises(ValueError, match="q0"):
        AnalyticIk(arm, [np.nan] * 7)
    with pytest.raises(ValueError, match="limits"):
        AnalyticIk(arm, np.full(7, 3.1))


def _governed_loop(arm, q0, target, limits, governed=True):
    """VectorOtg -> AnalyticIk with the speed scale fed back (or not); logs q_d."""
    builder = DiagramBuilder()
    otg = builder.AddSystem(VectorOtg.from_configuration(arm, q0, limits))
    ik = builder.AddSystem(AnalyticIk(arm, q0))
    src = builder.AddSystem(ConstantVectorSource(target))
    builder.Connect(src.get_output_port(), otg.GetInputPort("pose_target"))
    builder.Connect(otg.GetOutputPort("pose_command"), ik.GetInputPort("pose_command"))
    if governed:
        builder.Connect(ik.GetOutputPort("speed_scale"), otg.GetInputPort("speed_scale"))
    log = LogVectorOutput(ik.GetOutputPort("desired_state"), builder, publish_period=1e-3)
    status = LogVectorOutput(ik.GetOutputPort("status"), builder, publish_period=1e-3)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(3.0)
    return log.FindLog(sim.get_context()).data(), status.FindLog(sim.get_context()).data()


@pytest.mark.parametrize("case", ["psi", "orientation"])
def test_governor_keeps_joint_speeds_within_limits(case):
    """A fast arm-angle sweep and a fast tool turn (10x the default accelerations):
    without the feedback a joint exceeds its speed limit; with it, every joint speed stays
    within its limit (1 + 1e-9) on every tick, the first governed one included."""
    arm = IIWA
    q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.6, 0.0])
    R, p = arm.tip_pose_matrix(q0)
    psi = arm.arm_angle(q0)
    fast = VotgConfig(2.0, 0.5, 40.0, 6.0, 40.0, 6.0)
    if case == "psi":
        target = pack_pose(p, R, psi + 1.2)
    else:
        from srs_drake.core.so3 import rotation_exp

        target = pack_pose(p, np.array(rotation_exp([0.0, 0.9, 0.4])).reshape(3, 3) @ R, psi)
    free, _ = _governed_loop(arm, q0, target, fast, governed=False)
    assert (np.abs(free[7:]) / arm.velocity_limits[:, None]).max() > 1.2
    data, status = _governed_loop(arm, q0, target, fast)
    ratio = np.abs(data[7:]) / arm.velocity_limits[:, None]
    status = AnalyticIkStatus(*status)
    assert status.governed_ticks.max() > 0, "the governor never acted: the test is too gentle"
    assert ratio.max() <= 1 + 1e-9, ratio.max()
    assert status.failures.max() == 0  # no IK failure
    np.testing.assert_allclose(data[:7, -1], free[:7, -1], atol=1e-9)  # the same end


def test_compiled_ik_tick_equals_its_source_run_by_the_interpreter():
    """core.ik_stream.ik_tick compiled against the same function run by the interpreter
    (py_func; it calls the compiled IK kernel), bit for bit, along 3000 ticks of a pose
    command that wanders, jumps, leaves the reach and turns NaN."""
    from srs_drake.core import ik_stream
    from srs_drake.core.ik_common import BRANCHES

    arm = IIWA
    R0, p0 = arm.tip_pose_matrix(Q_TASK)
    settings = ik_stream.settings(arm, Q_TASK, 1e-3, 0.25, 0.98, BRANCHES.index(arm.branch(Q_TASK)))
    rng = np.random.default_rng(43)
    last = [np.zeros(ik_stream.STEP_SIZE), np.zeros(ik_stream.STEP_SIZE)]
    p, psi = p0.copy(), arm.arm_angle(Q_TASK)
    codes = set()
    for k in range(3000):
        p = p + rng.normal(0.0, 5e-4, 3)
        psi += rng.normal(0.0, 2e-3)
        command = pack_pose(p, R0, psi)
        if k % 500 == 250:
            command = pack_pose(p + [2.0, 0.0, 0.0], R0, psi)  # out of reach
        if k % 700 == 350:
            command[4] = np.nan
        if k % 900 == 450:
            psi += 1.0  # a jump
        outs = []
        for fn, prev in zip((ik_stream.ik_tick, ik_stream.ik_tick.py_func), last):
            out = np.empty(ik_stream.STEP_SIZE)
            codes.add(fn(arm.ik_kernel_constants, settings, command, prev, out, np.empty((8, 8))))
            outs.append(out)
        assert np.array_equal(outs[0], outs[1]), k
        last = outs
    assert {ik_stream.OK, ik_stream.HOLD_BAD_INPUT, ik_stream.HOLD_NO_SOLUTION} <= codes


def test_an_unconnected_pose_command_holds_the_initial_configuration():
    ik = AnalyticIk(IIWA, Q_TASK)
    ctx = ik.CreateDefaultContext()
    for _ in range(3):
        status = AnalyticIkStatus(*ik.GetOutputPort("status").Eval(ctx))
        assert status.code == HOLD_BAD_INPUT
        np.testing.assert_array_equal(ik.GetOutputPort("desired_state").Eval(ctx)[:7], Q_TASK)
        assert ik.GetOutputPort("speed_scale").Eval(ctx)[0] == 0.0
        step(ik, ctx)
    assert status.failures == 3


def command_chain_logs(fused: bool, config, times, targets, distances=None, arm=IIWA):
    """Every output of VectorOtg -> AnalyticIk (or of CommandStream) logged each tick.
    distances: (times, d) of an obstacle's distance for the stop-only baseline's
    ProximitySpeedScale between the IK's speed scale and the vOTG's."""
    from pydrake.systems.primitives import ConstantVectorSource

    from srs_drake.systems.command_stream import CommandStream
    from srs_drake.systems.proximity_speed_scale import ProximitySpeedScale

    builder = DiagramBuilder()
    src = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, np.array(targets).T))
    )
    scale = None
    if distances is not None:
        scale = builder.AddSystem(ProximitySpeedScale())
        d = builder.AddSystem(
            TrajectorySource(PiecewisePolynomial.ZeroOrderHold(distances[0], [distances[1]]))
        )
        builder.Connect(d.get_output_port(), scale.GetInputPort("obstacle_distance"))
        found = builder.AddSystem(ConstantVectorSource([1.0]))
        builder.Connect(found.get_output_port(), scale.GetInputPort("obstacle_found"))
    if fused:
        chain = builder.AddSystem(
            CommandStream(arm, Q_TASK, config, speed_scale_input=scale is not None)
        )
        target_in = chain.GetInputPort("pose_target")
        names = ["pose_command", "desired_state", "desired_acceleration", "speed_scale"]
        ports = {n: chain.GetOutputPort(n) for n in names + ["ik_status", "votg_status"]}
        if scale is not None:
            builder.Connect(chain.GetOutputPort("speed_scale"), scale.get_input_port(0))
            builder.Connect(scale.get_output_port(), chain.GetInputPort("speed_scale"))
    else:
        otg = builder.AddSystem(VectorOtg.from_configuration(arm, Q_TASK, config))
        ik = builder.AddSystem(AnalyticIk(arm, Q_TASK, period=config.period))
        builder.Connect(otg.GetOutputPort("pose_command"), ik.GetInputPort("pose_command"))
        if scale is not None:
            builder.Connect(ik.GetOutputPort("speed_scale"), scale.get_input_port(0))
            builder.Connect(scale.get_output_port(), otg.GetInputPort("speed_scale"))
        else:
            builder.Connect(ik.GetOutputPort("speed_scale"), otg.GetInputPort("speed_scale"))
        target_in = otg.GetInputPort("pose_target")
        names = ["desired_state", "desired_acceleration", "speed_scale"]
        ports = {n: ik.GetOutputPort(n) for n in names}
        ports["ik_status"] = ik.GetOutputPort("status")
        ports["pose_command"] = otg.GetOutputPort("pose_command")
        ports["votg_status"] = otg.GetOutputPort("status")
    builder.Connect(src.get_output_port(), target_in)
    loggers = {n: LogVectorOutput(p, builder, publish_period=1e-3) for n, p in ports.items()}
    sim = Simulator(builder.Build())
    sim.AdvanceTo(times[-1] + 0.25)
    return {n: lg.FindLog(sim.get_context()).data() for n, lg in loggers.items()}


def test_command_stream_equals_the_vector_otg_and_analytic_ik_bit_for_bit():
    """The fused system against VectorOtg -> AnalyticIk, fed the same stepped targets
    (one NaN, one out of reach) for 3 s, in both vOTG modes (fast limits, so that the
    command gets to each target): every output of every tick
    identical."""
    from srs_drake.core.pose_otg import VotgConfig

    R0, p0 = IIWA.tip_pose_matrix(Q_TASK)
    psi0 = IIWA.arm_angle(Q_TASK)
    rng = np.random.default_rng(47)
    times, targets = [0.0], [pack_pose(p0, R0, psi0)]
    for k in range(1, 12):
        x = pack_pose(p0 + rng.normal(0.0, 0.05, 3), R0, psi0 + rng.normal(0.0, 0.6))
        if k == 4:
            x[3] = np.nan  # refused and counted
        if k >= 8:
            x[0] += 2.0  # out of reach: the IK holds
        times.append(0.25 * k)
        targets.append(x)
    for sync, arm in ((False, IIWA), (True, IIWA), (False, BUDGET)):
        config = VotgConfig(20.0, 4.0, 40.0, 6.0, 40.0, 6.0, synchronized=sync)
        separate = command_chain_logs(False, config, times, targets, arm=arm)
        fused = command_chain_logs(True, config, times, targets, arm=arm)
        for name, data in separate.items():
            np.testing.assert_array_equal(fused[name], data, err_msg=name)
        status = AnalyticIkStatus(*fused["ik_status"][:, -1])
        assert status.governed_ticks > 0  # governed ticks
        assert status.failures > 0 or arm is BUDGET  # holds (the budget slows the command)
        assert (status.accel_limited_ticks > 0) == (arm is BUDGET)
        assert fused["votg_status"][-1, -1] == 250  # the NaN target, refused on each tick


def test_command_stream_with_the_stop_only_speed_scale_equals_the_separate_systems():
    """ProximitySpeedScale between the IK's speed scale and the vOTG's, on CommandStream's
    speed_scale ports and between VectorOtg and AnalyticIk: every output of every tick
    identical while an obstacle's distance slows, stops and releases the arm."""
    from srs_drake.core.pose_otg import VotgConfig

    R0, p0 = IIWA.tip_pose_matrix(Q_TASK)
    psi0 = IIWA.arm_angle(Q_TASK)
    rng = np.random.default_rng(48)
    times = [0.25 * k for k in range(12)]
    targets = [pack_pose(p0 + rng.normal(0.0, 0.05, 3), R0, psi0) for _ in times]
    distances = ([0.0, 0.4, 0.8, 1.2, 1.6, 2.0], [1.0, 0.2, 0.05, 0.0, 0.15, 1.0])
    config = VotgConfig(20.0, 4.0, 40.0, 6.0, 40.0, 6.0)
    separate = command_chain_logs(False, config, times, targets, distances)
    fused = command_chain_logs(True, config, times, targets, distances)
    for name, data in separate.items():
        np.testing.assert_array_equal(fused[name], data, err_msg=name)
    command = fused["pose_command"]
    moved = np.abs(np.diff(command[:3], axis=1)).max(axis=0)
    t = np.arange(command.shape[1]) * 1e-3
    assert moved[(t[1:] > 1.21) & (t[1:] < 1.6)].max() == 0.0  # d = 0: stopped
    assert moved[t[1:] > 2.0].max() > 0.0  # released


def _budget_run(arm, commands, q0=Q_TASK):
    """AnalyticIk from q0 fed one command per tick: the (q_d, v_d, a_d) emitted on each
    tick, as three (ticks, 7) arrays."""
    ik, ctx = ik_context(arm, q0, commands[0])
    out = []
    for c in commands:  # the step emitted for this tick's command, then the tick
        ik.GetInputPort("pose_command").FixValue(ctx, c)
        x = ik.GetOutputPort("desired_state").Eval(ctx)
        a = ik.GetOutputPort("desired_acceleration").Eval(ctx)
        out.append(np.concatenate([x, a]))
        step(ik, ctx)
    out = np.array(out)
    return out[:, :7], out[:, 7:14], out[:, 14:]


def test_the_acceleration_budget_holds_and_the_joints_catch_up_without_overshoot():
    """Random arm-angle and tip steps (fixed seed, 60 cases): with the budget every
    tick's joint acceleration is within the limit and its speed within the limit, the
    joints end on the IK solution of the final command, and no joint passes it on the
    way (the error keeps its sign); without the budget the same commands are followed
    exactly, and a command within the budget is followed exactly with it too."""
    rng = np.random.default_rng(61)
    R0, p0 = BUDGET.tip_pose_matrix(Q_TASK)
    psi0 = BUDGET.arm_angle(Q_TASK)
    a_lim, v_lim = BUDGET.acceleration_limits, BUDGET.velocity_limits
    limited = 0
    for _ in range(60):
        p1 = p0 + rng.uniform(-0.01, 0.01, 3)
        psi1 = psi0 + rng.uniform(-0.12, 0.12)
        commands = [pack_pose(p1, R0, psi1)] * 1500  # a step: far beyond the budget
        q, v, a = _budget_run(BUDGET, commands)
        assert np.all(np.abs(a) <= a_lim * (1 + 1e-6) + 1e-9)
        assert np.all(np.abs(v) <= v_lim * (1 + 1e-9))
        X1 = RigidTransform(RotationMatrix(R0), p1)
        q_final = BUDGET.ik_nearest(X1, psi1, Q_TASK)
        assert np.abs(q[-1] - q_final).max() < 1e-9
        error = q_final[None, :] - q
        sign = np.sign(error[0])
        assert np.all(error * sign[None, :] >= -1e-9)  # never beyond the target
        limited += 1
        exact = _budget_run(IIWA, commands[:5])[0]
        assert np.allclose(exact[0], q_final, atol=1e-9)
    assert limited == 60
    # Within the budget: a slow ramp of the arm angle is followed exactly.
    ramp = [pack_pose(p0, R0, psi0 + 1e-6 * k * k) for k in range(200)]
    np.testing.assert_array_equal(_budget_run(BUDGET, ramp)[0], _budget_run(IIWA, ramp)[0])


def _budget_loop(reference_period: float, psi_step: float = 0.1, seconds: float = 0.6):
    """AnalyticIk on BUDGET fed one stepped arm-angle command (far beyond the budget:
    its joints run bang-bang at their acceleration limits) -> ImpedanceController ->
    the 1 ms plant. Returns the plant's velocities and the commanded accelerations
    (one column per millisecond)."""
    builder = DiagramBuilder()
    plant, _, inst = add_arm_plant(builder, q0=Q_TASK)
    R, p = BUDGET.tip_pose_matrix(Q_TASK)
    command = pack_pose(p, R, BUDGET.arm_angle(Q_TASK) + psi_step)
    source = builder.AddSystem(ConstantVectorSource(command))
    ik = builder.AddSystem(AnalyticIk(BUDGET, Q_TASK))
    ctrl = builder.AddSystem(
        ImpedanceController(
            make_controller_plant(),
            STIFFNESS,
            ZETA,
            plant_time_step=1e-3,
            reference_period=reference_period,
        )
    )
    builder.Connect(source.get_output_port(), ik.GetInputPort("pose_command"))
    for name in ("desired_state", "desired_acceleration"):
        builder.Connect(ik.GetOutputPort(name), ctrl.GetInputPort(name))
    builder.Connect(plant.get_state_output_port(inst), ctrl.GetInputPort("estimated_state"))
    builder.Connect(ctrl.GetOutputPort("actuation"), plant.get_actuation_input_port(inst))
    x_log = LogVectorOutput(plant.get_state_output_port(inst), builder, publish_period=1e-3)
    a_log = LogVectorOutput(ik.GetOutputPort("desired_acceleration"), builder, 1e-3)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(seconds)
    ctx = sim.get_context()
    x = x_log.FindLog(ctx).data()
    a = a_log.FindLog(ctx).data()
    return x[7:], a


def test_the_plant_accelerates_as_commanded_when_the_reference_is_the_ticks_start():
    """With reference_period = the stream's tick, the plant's measured acceleration (its
    velocity differenced over each 1 ms step) equals the commanded one, including the
    switches of a bang-bang command at the budget; paired with the tick's own state, the
    stale feed-forward overshoots at every switch (the damping D times T |delta a|)."""
    a_lim = BUDGET.acceleration_limits[:, None]
    for psi_step in (0.1, -0.12):
        v, a = _budget_loop(1e-3, psi_step)
        measured = np.diff(v, axis=1) / 1e-3
        assert np.abs(a).max(axis=1).min() > 0.0 and np.any(np.abs(a) >= a_lim * 0.999)
        switches = np.count_nonzero(np.diff(np.sign(a), axis=1))
        assert switches > 0  # bang-bang: the test exercises a switch
        assert np.abs(measured - a[:, :-1]).max() <= 1e-6 * a_lim.max()
        assert np.all(np.abs(measured) <= a_lim * (1 + 1e-6))
    v, a = _budget_loop(0.0)
    stale = np.diff(v, axis=1) / 1e-3
    assert (np.abs(stale) / a_lim).max() > 1.03


def test_a_held_command_brakes_to_rest_within_the_budget():
    """Random ramps of the arm angle (fixed seed, 200 cases) then a run of bad commands
    (NaN), then the ramp's last command again: through the hold every joint slows within
    its acceleration budget to rest (no abrupt stop) and stays there, the position limits
    kept; on the way back the command catches up within the budget too."""
    rng = np.random.default_rng(71)
    R0, p0 = BUDGET.tip_pose_matrix(Q_TASK)
    psi0 = BUDGET.arm_angle(Q_TASK)
    a_lim, v_lim = BUDGET.acceleration_limits, BUDGET.velocity_limits
    lo, hi = BUDGET.q_lower, BUDGET.q_upper
    moving_at_hold = 0
    for _ in range(200):
        rate = rng.uniform(-1.2, 1.2)  # rad/s of arm angle
        ramp_ticks, hold_ticks = int(rng.integers(20, 200)), int(rng.integers(1, 300))
        ramp = [pack_pose(p0, R0, psi0 + rate * 1e-3 * k) for k in range(ramp_ticks)]
        commands = ramp + [np.full(13, np.nan)] * hold_ticks + [ramp[-1]] * 300
        q, v, a = _budget_run(BUDGET, commands)
        assert np.all(np.abs(a) <= a_lim * (1 + 1e-9) + 1e-9)
        assert np.all(np.abs(v) <= v_lim * (1 + 1e-9))
        assert np.all((q >= lo) & (q <= hi))
        held = v[ramp_ticks : ramp_ticks + hold_ticks]
        speed = np.abs(held)
        assert np.all(np.diff(speed, axis=0) <= 1e-9)  # slowing down, never speeding up
        ticks_to_stop = np.ceil(np.abs(v[ramp_ticks - 1]) / (a_lim * 1e-3) - 1e-9).max()
        if hold_ticks > ticks_to_stop:  # long enough to stop: at rest, where it stopped
            assert not held[-1].any()
            assert np.all(q[ramp_ticks + hold_ticks - 1] == q[ramp_ticks + int(ticks_to_stop)])
        moving_at_hold += bool(np.abs(v[ramp_ticks - 1]).max() > 0.05)
    assert moving_at_hold > 100  # most holds begin in motion


def test_no_joint_runs_into_its_limit_faster_than_it_can_stop():
    """Commands that sweep joint 1 across its upper limit at random speeds (fixed seed,
    40 cases): the emitted joint never passes the stream's limit (the arm's, 0.01 rad
    inside), brakes toward it within the acceleration budget, and the IK holds beyond it
    with no abrupt stop."""
    from srs_drake.core.ik_stream import LIMIT_MARGIN

    rng = np.random.default_rng(72)
    a_lim = BUDGET.acceleration_limits
    upper = BUDGET.q_upper[0] - LIMIT_MARGIN
    for _ in range(40):
        speed = rng.uniform(0.2, 1.2)  # rad/s of joint 1
        start = upper - rng.uniform(0.05, 0.3)
        ticks = int((upper - start) / (speed * 1e-3)) + 200  # past the limit, then beyond
        qs = [Q_TASK.copy() for _ in range(ticks)]
        for k, q in enumerate(qs):
            q[0] = start + speed * 1e-3 * k
        commands = []
        for q in qs:
            R, p = BUDGET.tip_pose_matrix(q)
            commands.append(pack_pose(p, R, BUDGET.arm_angle(q)))
        q, _, a = _budget_run(BUDGET, commands, q0=qs[0])
        q1 = q[:, 0]
        assert q1.max() <= upper + 1e-12
        assert np.all(np.abs(a) <= a_lim * (1 + 1e-9) + 1e-9)
        # It got as near as braking from the sweep's speed allows.
        assert upper - q1[-1] <= speed**2 / (2 * a_lim[0]) + 1e-3
