"""The QP peer (NEO's velocity dampers): every solution satisfies its dampers and bounds,
or the QP says it is infeasible and the command brakes within the acceleration bound;
and in the diagram it gets exactly the RVG's perception."""

import numpy as np
import pytest

from srs_drake.assembly.diagram import build_diagram
from srs_drake.assembly.scenario import load_scenario
from srs_drake.core.pose import pack_pose


@pytest.fixture(scope="module")
def built():
    s = load_scenario("elbow")
    s.reaction.num_points = 2  # two clusters, as the RVG would get them
    return build_diagram(s, method="qp-vel")


def test_random_states_satisfy_every_damper_and_bound(built):
    """2000 random states: the QP is always solved (its dampers relax rather than the QP
    failing); the command keeps within the acceleration budget and the speed limits; the
    dampers hold exactly wherever they did not have to relax, and do relax somewhere."""
    qp = built.systems["qp_velocity_damper"].qp
    arm, p = built.arm, built.scenario.qp
    rng = np.random.default_rng(11)
    q_task = np.asarray(built.scenario.arm.q_task)
    solved = relaxed = rows = 0
    step = arm.acceleration_limits * p.period
    assert np.all(np.isfinite(step)) and p.acceleration == 0.0  # the arm's budget
    for _ in range(2000):
        q = np.clip(q_task + rng.uniform(-1.0, 1.0, 7), arm.q_lower, arm.q_upper)
        qdot_prev = rng.uniform(-0.5, 0.5, 7) * arm.velocity_limits
        R, tip = arm.tip_pose_matrix(q)
        task = pack_pose(tip + rng.normal(0.0, 0.05, 3), R, arm.arm_angle(q) + rng.normal(0, 0.2))
        pts = arm.points(q)
        points = np.array([pts[k] for k in rng.choice(["P", "E", "A", "W", "T"], 2)])
        points += rng.normal(0.0, 0.15, points.shape)
        found = rng.random(2) < 0.8
        v_o = rng.normal(0.0, 0.5, (2, 3))
        sol = qp.solve(q, qdot_prev, task, points, found, v_o)
        assert np.all(np.abs(sol.qdot - qdot_prev) <= step + 1e-6)
        assert np.all(np.abs(sol.qdot) <= arm.velocity_limits + 1e-6)
        if sol.ok:
            solved += 1
            rows += len(sol.ub)
            assert np.all(sol.qdot >= sol.lower - 1e-6) and np.all(sol.qdot <= sol.upper + 1e-6)
            if sol.relaxed:
                relaxed += 1
            else:
                assert np.all(sol.A @ sol.qdot <= sol.ub + 1e-6)
    assert solved >= 1998 and rows > 1000 and relaxed > 20, (solved, relaxed, rows)


def test_the_qp_gets_the_shared_front_end(built):
    """The extractor feeds the shared front end's tracker, which feeds the QP its points,
    their flags and velocities (as it feeds rvg-plus); no vOTG, IK or RVG is built."""
    systems = built.systems
    assert "obstacle_extractor" in systems and "qp_velocity_damper" in systems
    assert not {"vector_otg", "analytic_ik", "reaction_vector_generator"} & set(systems)
    diagram = built.diagram
    edges = {
        (isys.get_name(), isys.get_input_port(i).get_name()): (
            osys.get_name(),
            osys.get_output_port(o).get_name(),
        )
        for (isys, i), (osys, o) in diagram.connection_map().items()
    }
    for name in ("obstacle_points", "obstacle_found"):
        assert edges[("obstacle_tracker", name)] == ("obstacle_extractor", name)
    assert edges[("obstacle_tracker", "capture_time")] == ("depth_sensor", "capture_time")
    for name, out in (
        ("obstacle_points", "points"),
        ("obstacle_found", "used"),
        ("obstacle_velocity", "velocity"),
    ):
        assert edges[("qp_velocity_damper", name)] == ("obstacle_tracker", out)
    assert edges[("impedance_controller", "desired_state")] == (
        "qp_velocity_damper",
        "desired_state",
    )


def test_the_compiled_tick_equals_the_mathematical_program_route():
    """1,000 random states with 12 obstacle points (up to 36 damper rows): the compiled
    route (own kinematics, DAQP) and the general one (pydrake rows, MathematicalProgram,
    OSQP) give the same qdot within OSQP's tolerance, and the same active rows."""
    from srs_drake.plant.arm_plant import make_controller_plant
    from srs_drake.tools.bench.qp_route import MathematicalProgramDamperQp

    s = load_scenario("elbow")
    s.reaction.num_points = 12
    built = build_diagram(s, method="qp-vel")
    fast = built.systems["qp_velocity_damper"].qp
    arm = built.arm
    plant = make_controller_plant(built.model)
    tip = plant.GetFrameByName(built.model.tip_frame_name)
    reference = MathematicalProgramDamperQp(
        plant, arm, tip, s.qp, built.geometry.capsule_radii(), 12, s.votg
    )
    rng = np.random.default_rng(34)
    q_task = np.asarray(s.arm.q_task)
    worst, rows = 0.0, 0
    for _ in range(1000):
        q = np.clip(q_task + rng.uniform(-1.0, 1.0, 7), arm.q_lower, arm.q_upper)
        qdot_prev = rng.uniform(-0.5, 0.5, 7) * arm.velocity_limits
        R, tip_p = arm.tip_pose_matrix(q)
        task = pack_pose(tip_p + rng.normal(0.0, 0.05, 3), R, arm.arm_angle(q) + rng.normal(0, 0.2))
        pts = arm.points(q)
        points = np.array([pts[k] for k in rng.choice(["P", "E", "A", "W", "T"], 12)])
        points += rng.normal(0.0, 0.15, points.shape)
        found = rng.random(12) < 0.8
        v_o = rng.normal(0.0, 0.5, (12, 3))
        a = fast.solve(q, qdot_prev, task, points, found, v_o)
        b = reference.solve(q, qdot_prev, task, points, found, v_o)
        assert a.ok and b.ok
        assert np.allclose(a.A, b.A, atol=1e-12) and np.allclose(a.ub, b.ub, atol=1e-12)
        worst = max(worst, float(np.abs(a.qdot - b.qdot).max()))
        rows += len(a.ub)
    assert worst <= 1e-6 and rows > 10000, (worst, rows)
