"""The RVG update, the impedance controller next to Drake's InverseDynamicsController, the
IK step, and the 1 kHz loop."""

from __future__ import annotations

import statistics
import time

import numpy as np

from srs_drake.tools.bench.timing import median_time_per_call


def bench_rvg(quick: bool = False) -> dict[str, float]:
    """One RVG update (points, reaction, eq. (9), feasibility step) through the system's
    discrete update, with an obstacle 12 cm from the elbow; and without an obstacle; the
    same update of rvg-plus (all four fixes; memory and velocities included); and
    one QP solve of the qp peer with the same obstacle point (it runs every 10 ms, the
    RVG every 120 ms)."""
    from srs_drake.core.kinematics import SrsArm
    from srs_drake.core.perception import SHIPPED_CAPSULE_RADII
    from srs_drake.core.reaction import RvgParams, RvgPlusParams
    from srs_drake.systems.reaction_vector_generator import ReactionVectorGenerator

    arm = SrsArm()
    q = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])
    repeats, calls = (5, 20) if quick else (9, 50)

    def timer(plus=None):
        rvg = ReactionVectorGenerator(arm, q, RvgParams(), plus=plus, radii=SHIPPED_CAPSULE_RADII)
        ctx = rvg.CreateDefaultContext()
        rvg.GetInputPort("arm_state").FixValue(ctx, np.concatenate([q, np.zeros(7)]))
        rvg.GetInputPort("obstacle_points").FixValue(ctx, arm.points(q)["E"] + [0.0, 0.12, 0.0])
        found = rvg.GetInputPort("obstacle_found")

        # EvalUniquePeriodicDiscreteUpdate is cached: fixing the input again invalidates
        # it (a few microseconds, against hundreds for the update).
        def update(value):
            found.FixValue(ctx, value)
            rvg.EvalUniquePeriodicDiscreteUpdate(ctx)

        return lambda value: median_time_per_call(lambda: update(value), calls, repeats)

    paper, plus = timer(), timer(RvgPlusParams())
    t_obstacle, t_free = paper([1.0]), paper([0.0])
    t_plus = plus([1.0])
    t_qp = _qp_solve_time(q, arm.points(q)["E"] + [0.0, 0.12, 0.0], calls, repeats)
    return {
        "rvg_update_us": 1e6 * t_obstacle,
        "rvg_update_no_obstacle_us": 1e6 * t_free,
        "rvg_plus_update_us": 1e6 * t_plus,
        "rvg_plus_update_vs_rvg_update": t_plus / t_obstacle,
        "qp_solve_us": 1e6 * t_qp,
        "qp_solve_vs_rvg_update": t_qp / t_obstacle,
    }


def _qp_solve_time(q, obstacle, calls: int, repeats: int) -> float:
    """One QP of the qp peer (Jacobians, dampers, OSQP) with the same obstacle point."""
    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.core.pose import pack_pose

    built = build_diagram(load_scenario("elbow"), method="qp")
    qp = built.systems["qp_velocity_damper"].qp
    arm = built.arm
    R, p = arm.tip_pose_matrix(q)
    task = pack_pose(p, R, arm.arm_angle(q))
    points, found = np.array([obstacle]), np.array([True])
    return median_time_per_call(
        lambda: qp.solve(q, np.zeros(7), task, points, found), calls, repeats
    )


def bench_control(quick: bool = False) -> dict[str, float]:
    """The impedance controller step next to Drake's InverseDynamicsController step, the
    AnalyticIk step, and the 1 kHz loop per simulated millisecond (CommandStream, the route
    build_diagram assembles, + controller + plant; and with the standalone VectorOtg and
    AnalyticIk in its place) next to the plant with Drake's controller alone."""
    from pydrake.systems.controllers import InverseDynamicsController

    from srs_drake.plant.arm_plant import make_controller_plant
    from srs_drake.plant.arm_reader import load_srs_arm
    from srs_drake.plant.models import ARM
    from srs_drake.systems.impedance_controller import ImpedanceController, impedance_gains

    repeats, calls = (5, 200) if quick else (9, 1000)
    arm = load_srs_arm(ARM)
    robot = make_controller_plant()
    K, D = impedance_gains(np.full(7, 400.0), 1.0)
    rng = np.random.default_rng(5)
    states = [np.r_[Q0 + rng.normal(0, 0.1, 7), rng.normal(0, 0.5, 7)] for _ in range(calls)]
    xd = np.r_[Q0, np.zeros(7)]
    ours = ImpedanceController(robot, 400.0, 1.0)
    idc = InverseDynamicsController(robot, K, np.zeros(7), D, True)
    ours_ports = [ours.GetInputPort(n) for n in ("estimated_state", "desired_state")]
    ours_ports += [ours.GetInputPort("desired_acceleration"), ours.GetOutputPort("actuation")]
    idc_ports = [idc.get_input_port_estimated_state(), idc.get_input_port_desired_state()]
    idc_ports += [idc.get_input_port_desired_acceleration(), idc.get_output_port_control()]
    out = {
        "controller_step_us": 1e6 * _controller_step_s(ours, ours_ports, states, xd, repeats),
        "drake_idc_step_us": 1e6 * _controller_step_s(idc, idc_ports, states, xd, repeats),
    }
    out["controller_vs_drake_idc"] = out["controller_step_us"] / out["drake_idc_step_us"]
    out["ik_step_us"] = 1e6 * _ik_step_s(arm, calls, repeats)
    duration = 1.0 if quick else 2.0
    loop, separate, peer = [], [], []
    for _ in range(3):  # interleaved, so that a slow moment hits all three alike
        loop.append(_loop_s_per_ms(arm, robot, duration))
        separate.append(_loop_s_per_ms(arm, robot, duration, separate=True))
        peer.append(_loop_s_per_ms(arm, robot, duration, (K, D)))
    out["loop_us_per_ms"] = 1e6 * statistics.median(loop)
    out["loop_separate_us_per_ms"] = 1e6 * statistics.median(separate)
    out["drake_idc_loop_us_per_ms"] = 1e6 * statistics.median(peer)
    out["loop_vs_drake_idc"] = out["loop_us_per_ms"] / out["drake_idc_loop_us_per_ms"]
    out["loop_separate_vs_drake_idc"] = (
        out["loop_separate_us_per_ms"] / out["drake_idc_loop_us_per_ms"]
    )
    return out


Q0 = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])


def _controller_step_s(system, ports, states, xd, repeats) -> float:
    """Seconds per output evaluation with a new measured state every call, as in the loop."""
    x_port, xd_port, a_port, out_port = ports
    ctx = system.CreateDefaultContext()
    xd_port.FixValue(ctx, xd)
    a_port.FixValue(ctx, np.zeros(7))
    fixed = x_port.FixValue(ctx, states[0])

    def run():
        for x in states:
            fixed.GetMutableData().set_value(x)
            out_port.Eval(ctx)

    return median_time_per_call(run, 1, repeats) / len(states)


def _ik_step_s(arm, calls: int, repeats: int) -> float:
    """Seconds per AnalyticIk output evaluation along a slowly turning arm angle."""
    from srs_drake.core.pose import pack_pose
    from srs_drake.systems.analytic_ik import AnalyticIk

    ik = AnalyticIk(arm, Q0)
    ctx = ik.CreateDefaultContext()
    R, p = arm.tip_pose_matrix(Q0)
    psi0 = arm.arm_angle(Q0)
    commands = [pack_pose(p, R, psi0 + 1e-4 * k) for k in range(calls)]
    fixed = ik.GetInputPort("pose_command").FixValue(ctx, commands[0])

    def run():
        for c in commands:
            fixed.GetMutableData().set_value(c)
            ik.GetOutputPort("desired_state").Eval(ctx)

    return median_time_per_call(run, 1, repeats) / calls


def _loop_s_per_ms(arm, robot, duration: float, drake_gains=None, separate=False) -> float:
    """Wall seconds per simulated millisecond of the plant with CommandStream +
    ImpedanceController (separate: VectorOtg + AnalyticIk in CommandStream's place), or
    (drake_gains = (K, D)) with Drake's controller alone."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.controllers import InverseDynamicsController
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from srs_drake.core.pose import pack_pose
    from srs_drake.plant.arm_plant import add_arm_plant
    from srs_drake.systems.analytic_ik import AnalyticIk
    from srs_drake.systems.impedance_controller import ImpedanceController
    from srs_drake.systems.vector_otg import VectorOtg

    builder = DiagramBuilder()
    plant, _, inst = add_arm_plant(builder, q0=Q0)
    state, actuation = plant.get_state_output_port(inst), plant.get_actuation_input_port(inst)
    if drake_gains is None and not separate:
        from srs_drake.systems.command_stream import CommandStream

        R, p = arm.tip_pose_matrix(Q0)
        chain = builder.AddSystem(CommandStream(arm, Q0))
        ctrl = builder.AddSystem(ImpedanceController(robot, 400.0, 1.0))
        src = builder.AddSystem(ConstantVectorSource(pack_pose(p, R, arm.arm_angle(Q0) + 0.8)))
        builder.Connect(src.get_output_port(), chain.GetInputPort("pose_target"))
        for name in ("desired_state", "desired_acceleration"):
            builder.Connect(chain.GetOutputPort(name), ctrl.GetInputPort(name))
        builder.Connect(state, ctrl.GetInputPort("estimated_state"))
        builder.Connect(ctrl.GetOutputPort("actuation"), actuation)
    elif drake_gains is None:
        R, p = arm.tip_pose_matrix(Q0)
        target = pack_pose(p, R, arm.arm_angle(Q0) + 0.8)
        otg = builder.AddSystem(VectorOtg.from_configuration(arm, Q0))
        aik = builder.AddSystem(AnalyticIk(arm, Q0))
        ctrl = builder.AddSystem(ImpedanceController(robot, 400.0, 1.0))
        src = builder.AddSystem(ConstantVectorSource(target))
        builder.Connect(src.get_output_port(), otg.GetInputPort("pose_target"))
        builder.Connect(otg.GetOutputPort("pose_command"), aik.GetInputPort("pose_command"))
        builder.Connect(aik.GetOutputPort("speed_scale"), otg.GetInputPort("speed_scale"))
        for name in ("desired_state", "desired_acceleration"):
            builder.Connect(aik.GetOutputPort(name), ctrl.GetInputPort(name))
        builder.Connect(state, ctrl.GetInputPort("estimated_state"))
        builder.Connect(ctrl.GetOutputPort("actuation"), actuation)
    else:
        K, D = drake_gains
        ctrl = builder.AddSystem(InverseDynamicsController(robot, K, np.zeros(7), D, False))
        src = builder.AddSystem(ConstantVectorSource(np.r_[Q0, np.zeros(7)]))
        builder.Connect(src.get_output_port(), ctrl.get_input_port_desired_state())
        builder.Connect(state, ctrl.get_input_port_estimated_state())
        builder.Connect(ctrl.get_output_port_control(), actuation)
    sim = Simulator(builder.Build())
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    return (time.perf_counter() - t0) / (duration * 1e3)
