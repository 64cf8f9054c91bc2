"""`srs-drake bench`: speed figures, each measured next to its peer in the same run.

Every figure is the median over repeats of a timed batch (so one noisy moment on a shared
machine moves one repeat, not the figure), and a ratio is only ever formed between two
figures of the same run. Sections are independent functions returning flat dicts whose
keys are the JSON keys of ARCHITECTURE.md section 4 (more keys are welcome).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import numpy as np


def _median_time_per_call(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over `repeats` of the mean time of `calls` calls of fn, in seconds."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def _random_targets(arm, n: int, seed: int):
    rng = np.random.default_rng(seed)
    qs = rng.uniform(arm.q_lower * 0.95, arm.q_upper * 0.95, (n, 7))
    poses = [arm.tip_pose_matrix(q) for q in qs]
    psis = np.array([arm.arm_angle(q) for q in qs])
    return rng, qs, poses, psis


def bench_ik(quick: bool = False) -> dict[str, float]:
    """Analytic IK (all solutions, nearest, batch) next to Drake's InverseKinematics
    warm-started from q + 0.05 rad noise, on the same targets."""
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.solvers import SnoptSolver

    from srs_drake.core.kinematics import SrsArm
    from srs_drake.plant.models import ARM, add_model_package, model_path

    n = 200 if quick else 500
    repeats = 5 if quick else 9
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    add_model_package(parser)
    (instance,) = parser.AddModels(str(model_path(ARM)))
    plant.Finalize()
    arm = SrsArm.from_plant(plant, instance)
    rng, qs, poses, psis = _random_targets(arm, n, seed=7)
    transforms = [RigidTransform(RotationMatrix(R), p) for R, p in poses]

    # Accuracy and success of the analytic IK on these targets.
    worst = 0.0
    for X, psi, q in zip(transforms, psis, qs):
        worst = max(worst, float(np.abs(arm.ik_nearest(X, psi, q) - q).max()))
    out: dict[str, float] = {"ik_targets": float(n), "ik_nearest_max_error_rad": worst}

    def run_all():
        for X, psi in zip(transforms, psis):
            arm.ik(X, psi)

    def run_nearest():
        for X, psi, q in zip(transforms, psis, qs):
            arm.ik_nearest(X, psi, q)

    out["ik_all_us"] = 1e6 * _median_time_per_call(run_all, 1, repeats) / n
    out["ik_nearest_us"] = 1e6 * _median_time_per_call(run_nearest, 1, repeats) / n
    P = np.tile(np.array([p for _, p in poses]), (20, 1))
    R = np.tile(np.array([r for r, _ in poses]), (20, 1, 1))
    psi_b = np.tile(psis, 20)
    out["ik_batch_us"] = (
        1e6 * _median_time_per_call(lambda: arm.ik_batch(P, R, psi_b), 1, repeats) / len(psi_b)
    )
    out["ik_batch_one_branch_us"] = (
        1e6
        * _median_time_per_call(lambda: arm.ik_batch(P, R, psi_b, branch=(1, -1, 1)), 1, repeats)
        / len(psi_b)
    )

    # Drake: tip position, two extra tip points for the orientation, the elbow point for
    # psi; SNOPT; the program is built once and its bounds updated per target.
    context = plant.CreateDefaultContext()
    ik = InverseKinematics(plant, context)
    tip = plant.GetFrameByName("tip", instance)
    elbow = plant.GetFrameByName("link_4", instance)  # its origin is the elbow point E
    offsets = [np.zeros(3), np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.1, 0.0])]
    world = plant.world_frame()
    tip_constraints = [
        ik.AddPositionConstraint(tip, o, world, np.zeros(3), np.zeros(3)).evaluator()
        for o in offsets
    ]
    elbow_constraint = ik.AddPositionConstraint(
        elbow, np.zeros(3), world, np.zeros(3), np.zeros(3)
    ).evaluator()
    prog, q_var = ik.prog(), ik.q()
    solver = SnoptSolver()
    times, errors, ok = [], [], 0
    n_drake = n if not quick else 100
    for (Rm, p), q in zip(poses[:n_drake], qs[:n_drake]):
        for c, o in zip(tip_constraints, offsets):
            target = p + Rm @ o
            c.UpdateLowerBound(target)
            c.UpdateUpperBound(target)
        E = arm.points(q)["E"]
        elbow_constraint.UpdateLowerBound(E)
        elbow_constraint.UpdateUpperBound(E)
        q0 = q + rng.normal(0.0, 0.05, 7)
        t0 = time.perf_counter()
        result = solver.Solve(prog, q0, None)
        times.append(time.perf_counter() - t0)
        if result.is_success():
            ok += 1
            errors.append(float(np.abs(result.GetSolution(q_var) - q).max()))
    out["drake_ik_us"] = 1e6 * statistics.median(times)
    out["drake_ik_success_rate"] = ok / n_drake
    out["drake_ik_median_error_rad"] = statistics.median(errors) if errors else math.nan
    out["ik_nearest_speedup_vs_drake"] = out["drake_ik_us"] / out["ik_nearest_us"]
    out["ik_all_speedup_vs_drake"] = out["drake_ik_us"] / out["ik_all_us"]
    return out


def ruckig_rest_to_rest(e, a_max, dt, box: bool):
    """Ruckig (second order, phase synchronised) from rest at 0 to rest at e, with
    per-axis limits a_max |e_i| / |e| (projected: the same straight-line problem) or
    a_max / sqrt(n) (box limits feasible for the vOTG's norm ball).
    Returns (duration ticks, positions (ticks, n))."""
    from ruckig import InputParameter, OutputParameter, Result, Ruckig, Synchronization

    n = len(e)
    inp = InputParameter(n)
    inp.current_position = [0.0] * n
    inp.target_position = list(e)
    norm = float(np.linalg.norm(e))
    if box:
        inp.max_acceleration = [a_max / math.sqrt(n)] * n
        inp.synchronization = Synchronization.Time
    else:
        inp.max_acceleration = [max(a_max * abs(x) / norm, 1e-12) for x in e]
        inp.synchronization = Synchronization.Phase
    inp.max_velocity = [1e6] * n
    inp.max_jerk = [math.inf] * n
    otg, out = Ruckig(n, dt), OutputParameter(n)
    path = []
    while otg.update(inp, out) == Result.Working:
        out.pass_to_input(inp)
        path.append(list(out.new_position))
    path.append(list(out.new_position))
    return len(path) - 1, np.array(path)


def straightness(path, e) -> float:
    """Largest distance of the path from the segment 0 -> e, relative to |e|."""
    u = np.asarray(e) / np.linalg.norm(e)
    rel = np.asarray(path)
    perp = rel - np.outer(rel @ u, u)
    return float(np.linalg.norm(perp, axis=1).max() / np.linalg.norm(e))


def bench_votg(quick: bool = False) -> dict[str, float]:
    """vOTG per-tick cost next to Ruckig's 7-DoF update, and rest-to-rest time and
    straightness next to Ruckig on the same start, target and limits."""
    from ruckig import InputParameter, OutputParameter, Ruckig

    from srs_drake.core.votg import LinearGroup, PoseOtg, votg_step

    repeats = 5 if quick else 9
    ticks = 2000 if quick else 5000
    rng = np.random.default_rng(3)
    dt = 1e-3
    out: dict[str, float] = {}

    # votg_step (SI arguments, validated on every call) on a 3-vector.
    targets = rng.uniform(-0.3, 0.3, (ticks, 3)).tolist()

    def run_votg_step():
        p, v = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for t in targets:  # a new target every tick: never the cheap stopped case
            p, v, _ = votg_step(t, p, v, 2.0, dt, 0.5)

    out["votg_step_us"] = 1e6 * _median_time_per_call(run_votg_step, 1, repeats) / ticks

    def run_group():
        g = LinearGroup([0.0, 0.0, 0.0], 2.0, dt, 0.5)
        for t in targets:
            g.set_target(t)
            g.step()

    out["votg_group3_step_us"] = 1e6 * _median_time_per_call(run_group, 1, repeats) / ticks
    poses = []
    for t in targets:
        w = rng.normal(0.0, 0.3, 3)
        th = float(np.linalg.norm(w))
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / max(th, 1e-12)
        R = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K
        poses.append((t, R, float(rng.normal(0.0, 0.5))))

    def run_pose():
        otg = PoseOtg([0.0, 0.0, 0.0], np.eye(3), 0.0)
        for p, R, psi in poses:
            otg.set_target(p, R, psi)
            otg.step()

    out["votg_pose_step_us"] = 1e6 * _median_time_per_call(run_pose, 1, repeats) / ticks

    # Ruckig 7 DoF, a new target every cycle: jerk-limited (its default) and second order.
    targets7 = rng.uniform(-1.0, 1.0, (ticks, 7)).tolist()

    def make_ruckig(jerk):
        def run():
            otg, inp, res = Ruckig(7, dt), InputParameter(7), OutputParameter(7)
            inp.max_velocity = [1.0] * 7
            inp.max_acceleration = [2.0] * 7
            inp.max_jerk = [jerk] * 7
            for t in targets7:
                inp.target_position = t
                otg.update(inp, res)
                res.pass_to_input(inp)

        return run

    out["ruckig_update_us"] = 1e6 * _median_time_per_call(make_ruckig(50.0), 1, repeats) / ticks
    out["ruckig_update_second_order_us"] = (
        1e6 * _median_time_per_call(make_ruckig(math.inf), 1, repeats) / ticks
    )
    out["votg_step_vs_ruckig"] = out["votg_step_us"] / out["ruckig_update_us"]
    out["votg_pose_step_vs_ruckig"] = out["votg_pose_step_us"] / out["ruckig_update_us"]

    # Rest to rest, same start, target and limits.
    cases = 40 if quick else 150
    diffs, ratios_box, straight_votg, straight_box = [], [], [], []
    for _ in range(cases):
        e = rng.normal(0.0, 1.0, 3) * rng.uniform(0.02, 0.4)
        a_max = float(rng.uniform(1.0, 4.0))
        g = LinearGroup([0.0, 0.0, 0.0], a_max, dt)
        g.set_target(e.tolist())
        path = [[0.0, 0.0, 0.0]]
        while g.step()[2]:
            path.append(list(g.P))
        arrival = next(k for k, p in enumerate(path) if p == list(e))
        ticks_proj, _ = ruckig_rest_to_rest(e, a_max, dt, box=False)
        ticks_box, path_box = ruckig_rest_to_rest(e, a_max, dt, box=True)
        diffs.append(arrival - ticks_proj)
        ratios_box.append(arrival / ticks_box)
        straight_votg.append(straightness(path, e))
        straight_box.append(straightness(path_box, e))
    out["votg_arrival_minus_ruckig_projected_ticks_max"] = float(max(diffs))
    out["votg_arrival_minus_ruckig_projected_ticks_min"] = float(min(diffs))
    out["votg_time_vs_ruckig_box_mean"] = float(np.mean(ratios_box))
    out["votg_straightness_max"] = float(max(straight_votg))
    out["ruckig_box_straightness_max"] = float(max(straight_box))
    return out


def bench_rvg(quick: bool = False) -> dict[str, float]:
    """One RVG update (points, reaction, eq. (9), feasibility step) through the system's
    discrete update, with an obstacle 12 cm from the elbow; and without an obstacle."""
    from srs_drake.core.kinematics import SrsArm
    from srs_drake.core.reaction import RvgParams
    from srs_drake.systems.reaction_vector_generator import ReactionVectorGenerator

    arm = SrsArm()
    q = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])
    rvg = ReactionVectorGenerator(arm, q, RvgParams())
    ctx = rvg.CreateDefaultContext()
    rvg.GetInputPort("arm_state").FixValue(ctx, np.concatenate([q, np.zeros(7)]))
    rvg.GetInputPort("obstacle_points").FixValue(ctx, arm.points(q)["E"] + [0.0, 0.12, 0.0])
    found = rvg.GetInputPort("obstacle_found")
    repeats, calls = (5, 20) if quick else (9, 50)
    # Call the update callback itself: EvalUniquePeriodicDiscreteUpdate is cached.
    xd = rvg.AllocateDiscreteVariables()
    found.FixValue(ctx, [1.0])
    t_obstacle = _median_time_per_call(lambda: rvg._update(ctx, xd), calls, repeats)
    found.FixValue(ctx, [0.0])
    t_free = _median_time_per_call(lambda: rvg._update(ctx, xd), calls, repeats)
    return {"rvg_update_us": 1e6 * t_obstacle, "rvg_update_no_obstacle_us": 1e6 * t_free}


def bench_control(quick: bool = False) -> dict[str, float]:
    """The impedance controller step next to Drake's InverseDynamicsController step, the
    AnalyticIk step, and the 1 kHz loop (vOTG + IK + controller + plant) per simulated
    millisecond next to the plant with Drake's controller alone."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.controllers import InverseDynamicsController
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from srs_drake.core.kinematics import SrsArm
    from srs_drake.core.pose import pack_pose
    from srs_drake.plant.arm_plant import add_arm_plant, make_controller_plant
    from srs_drake.plant.models import ARM, model_path
    from srs_drake.systems.analytic_ik import AnalyticIk
    from srs_drake.systems.impedance_controller import ImpedanceController, impedance_gains
    from srs_drake.systems.vector_otg import VectorOtg

    repeats, calls = (5, 200) if quick else (9, 1000)
    arm = SrsArm.from_model_file(model_path(ARM))
    q0 = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])
    robot = make_controller_plant()
    K, D = impedance_gains(np.full(7, 400.0), 1.0)
    rng = np.random.default_rng(5)
    states = [np.r_[q0 + rng.normal(0, 0.1, 7), rng.normal(0, 0.5, 7)] for _ in range(calls)]
    xd = np.r_[q0, np.zeros(7)]

    def time_controller(system, x_port, xd_port, a_port, out_port):
        ctx = system.CreateDefaultContext()
        xd_port.FixValue(ctx, xd)
        a_port.FixValue(ctx, np.zeros(7))
        fixed = x_port.FixValue(ctx, states[0])

        def run():
            for x in states:  # a new measured state every call, as in the loop
                fixed.GetMutableData().set_value(x)
                out_port.Eval(ctx)

        return _median_time_per_call(run, 1, repeats) / calls

    ours = ImpedanceController(robot, 400.0, 1.0)
    idc = InverseDynamicsController(robot, K, np.zeros(7), D, True)
    out = {
        "controller_step_us": 1e6
        * time_controller(
            ours,
            ours.GetInputPort("estimated_state"),
            ours.GetInputPort("desired_state"),
            ours.GetInputPort("desired_acceleration"),
            ours.GetOutputPort("actuation"),
        ),
        "drake_idc_step_us": 1e6
        * time_controller(
            idc,
            idc.get_input_port_estimated_state(),
            idc.get_input_port_desired_state(),
            idc.get_input_port_desired_acceleration(),
            idc.get_output_port_control(),
        ),
    }
    out["controller_vs_drake_idc"] = out["controller_step_us"] / out["drake_idc_step_us"]
    ik = AnalyticIk(arm, q0)
    ctx = ik.CreateDefaultContext()
    R, p = arm.tip_pose_matrix(q0)
    psi0 = arm.arm_angle(q0)
    commands = [pack_pose(p, R, psi0 + 1e-4 * k) for k in range(calls)]
    fixed = ik.GetInputPort("pose_command").FixValue(ctx, commands[0])

    def run_ik():
        for c in commands:
            fixed.GetMutableData().set_value(c)
            ik.GetOutputPort("desired_state").Eval(ctx)

    out["ik_step_us"] = 1e6 * _median_time_per_call(run_ik, 1, repeats) / calls

    def loop(python: bool) -> float:
        builder = DiagramBuilder()
        plant, _, inst = add_arm_plant(builder, q0=q0)
        if python:
            otg = builder.AddSystem(VectorOtg.from_configuration(arm, q0))
            aik = builder.AddSystem(AnalyticIk(arm, q0))
            ctrl = builder.AddSystem(ImpedanceController(robot, 400.0, 1.0))
            src = builder.AddSystem(ConstantVectorSource(pack_pose(p, R, psi0 + 0.8)))
            builder.Connect(src.get_output_port(), otg.GetInputPort("pose_target"))
            builder.Connect(otg.GetOutputPort("pose_command"), aik.GetInputPort("pose_command"))
            builder.Connect(aik.GetOutputPort("speed_scale"), otg.GetInputPort("speed_scale"))
            builder.Connect(aik.GetOutputPort("desired_state"), ctrl.GetInputPort("desired_state"))
            builder.Connect(
                aik.GetOutputPort("desired_acceleration"), ctrl.GetInputPort("desired_acceleration")
            )
            builder.Connect(plant.get_state_output_port(inst), ctrl.GetInputPort("estimated_state"))
            builder.Connect(ctrl.GetOutputPort("actuation"), plant.get_actuation_input_port(inst))
        else:
            ctrl = builder.AddSystem(InverseDynamicsController(robot, K, np.zeros(7), D, False))
            src = builder.AddSystem(ConstantVectorSource(xd))
            builder.Connect(src.get_output_port(), ctrl.get_input_port_desired_state())
            builder.Connect(
                plant.get_state_output_port(inst), ctrl.get_input_port_estimated_state()
            )
            builder.Connect(ctrl.get_output_port_control(), plant.get_actuation_input_port(inst))
        sim = Simulator(builder.Build())
        sim.Initialize()
        duration = 1.0 if quick else 2.0
        t0 = time.perf_counter()
        sim.AdvanceTo(duration)
        return (time.perf_counter() - t0) / (duration * 1e3)

    out["loop_us_per_ms"] = 1e6 * statistics.median(loop(True) for _ in range(3))
    out["drake_idc_loop_us_per_ms"] = 1e6 * statistics.median(loop(False) for _ in range(3))
    return out


def bench_perception(quick: bool = False) -> dict[str, float]:
    """Obstacle extraction per 640x480 frame next to the depth render per frame (Drake's
    RenderEngineVtk), on the same scene: the arm, a floor and a 5 cm sphere."""
    from pydrake.systems.framework import DiagramBuilder

    from srs_drake.core.kinematics import SrsArm
    from srs_drake.plant.arm_plant import add_arm_plant
    from srs_drake.plant.models import ARM, model_path
    from srs_drake.plant.scene import add_depth_camera
    from srs_drake.systems.obstacle_extractor import ObstacleExtractor
    from srs_drake.systems.scripted_obstacle import ObstacleSpec, ScriptedObstacle

    arm = SrsArm.from_model_file(model_path(ARM))
    q = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])
    O = arm.points(q)["E"] + [0.0, 0.25, 0.0]
    builder = DiagramBuilder()
    plant, sg, inst = add_arm_plant(builder, q0=q, floor=True)
    obstacle = builder.AddSystem(ScriptedObstacle(sg, [ObstacleSpec(((0.0, *O),))]))
    builder.Connect(
        obstacle.GetOutputPort("geometry_pose"), sg.get_source_pose_port(obstacle.source_id)
    )
    camera, intr, R_WC, p_WC = add_depth_camera(builder, sg)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    cam_ctx = camera.GetMyContextFromRoot(ctx)
    plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
    repeats, calls = (5, 10) if quick else (9, 20)
    qs = [q + 0.01 * k for k in range(calls)]

    def render():
        for qk in qs:  # a new arm pose per frame, so nothing is cached
            plant.SetPositions(plant_ctx, inst, qk)
            camera.depth_image_32F_output_port().Eval(cam_ctx)

    t_render = _median_time_per_call(render, 1, repeats) / calls
    depth = np.asarray(camera.depth_image_32F_output_port().Eval(cam_ctx).data)[:, :, 0].copy()
    depth[(depth < 0.8) | (depth > 4.0)] = 0.0
    extractor = ObstacleExtractor(arm, intr, R_WC, p_WC)
    t_extract = _median_time_per_call(lambda: extractor.extract(depth, q), calls, repeats)
    return {
        "render_depth_frame_ms": 1e3 * t_render,
        "extractor_frame_ms": 1e3 * t_extract,
        "extractor_vs_render": t_extract / t_render,
    }


def bench_loop(quick: bool = False) -> dict[str, float]:
    """Closed-loop real-time factors in one run: the whole diagram (camera 640x480 at
    30 Hz), the same without perception and reaction, and a camera-only diagram (plant,
    SceneGraph, RgbdSensor, DepthSensor: the render bound)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.plant.arm_plant import add_arm_plant
    from srs_drake.plant.scene import add_depth_camera
    from srs_drake.systems.depth_sensor import DepthSensor

    duration = 1.0 if quick else 3.0
    scenario = load_scenario("elbow")
    scenario.duration = duration

    def rtf(diagram) -> float:
        sim = Simulator(diagram)
        sim.Initialize()
        t0 = time.perf_counter()
        sim.AdvanceTo(duration)
        return duration / (time.perf_counter() - t0)

    def camera_only():
        builder = DiagramBuilder()
        plant, sg, inst = add_arm_plant(builder, q0=scenario.arm.q_task, floor=True)
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(7)))
        builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(inst))
        camera, intr, _, _ = add_depth_camera(builder, sg)
        sensor = builder.AddSystem(DepthSensor(intr.width, intr.height))
        builder.Connect(camera.depth_image_32F_output_port(), sensor.GetInputPort("depth_image_in"))
        return builder.Build()

    reps = 1 if quick else 3
    out = {
        "realtime_factor": statistics.median(
            rtf(build_diagram(scenario).diagram) for _ in range(reps)
        ),
        "realtime_factor_no_camera": statistics.median(
            rtf(build_diagram(scenario, method="none").diagram) for _ in range(reps)
        ),
        "realtime_factor_camera_only": statistics.median(rtf(camera_only()) for _ in range(reps)),
    }
    out["realtime_factor_vs_camera_only"] = (
        out["realtime_factor"] / out["realtime_factor_camera_only"]
    )
    return out


SECTIONS: dict[str, Callable[[bool], dict[str, float]]] = {
    "loop": bench_loop,
    "perception": bench_perception,
    "ik": bench_ik,
    "votg": bench_votg,
    "rvg": bench_rvg,
    "control": bench_control,
}


def run(quick: bool = False, sections=None, progress=print) -> dict[str, float]:
    results: dict[str, float] = {}
    for name, fn in SECTIONS.items():
        if sections and name not in sections:
            continue
        progress(f"bench: {name} ...")
        t0 = time.perf_counter()
        results.update(fn(quick))
        progress(f"bench: {name} done in {time.perf_counter() - t0:.1f} s")
    return results


def format_table(results: dict[str, float]) -> str:
    width = max(len(k) for k in results) if results else 10
    lines = [f"{'figure':<{width}}  value", f"{'-' * width}  ----------"]
    for k, v in results.items():
        lines.append(f"{k:<{width}}  {v:.4g}")
    return "\n".join(lines)
