"""A trajectory becomes a certificate only in re-simulation: the plant started from the
baseline's state at t0, the impedance controller tracking the planned spline, the same
obstacle path. The plan's constraints are sampled and its arm model is kinematic; the
re-simulation is judged at every 1 ms step by the same clearance series as the baseline
(obstacle, floor, the arm's own links and any declared box; a capsule obstacle's
clearance by the clearance monitor at its 10 ms samples, as the metrics take it), and
measures the speeds and accelerations the plant actually reached.
"""

from __future__ import annotations

import numpy as np

from srs_drake.tools.campaign.oracle.draw import Draw, contact_series


def certificate_diagram(scenario, trajectory):
    """The certificate diagram: the plant and the obstacle's path (no perception, no
    task, no reaction: the baseline method's plant), the impedance controller following
    `trajectory` (desired state from the spline, desired acceleration from its second
    derivative), and the arm's state logged at every step. The controller's reference
    period stays 0: the spline's state at each instant is the reference itself, not the
    start of a command tick (the CommandStream's backward differences)."""
    from pydrake.systems.primitives import TrajectorySource

    from srs_drake.assembly.diagram import DiagramAssembly
    from srs_drake.plant.arm_plant import make_controller_plant
    from srs_drake.systems.impedance_controller import ImpedanceController

    a = DiagramAssembly(scenario, "none", 1e-3)
    a.add_plant()
    a.add_obstacles()
    b = a.builder
    controller = a.add(
        "impedance_controller",
        ImpedanceController(
            make_controller_plant(a.model),
            scenario.arm.stiffness,
            scenario.arm.damping_ratio,
            plant_time_step=scenario.arm.time_step,
        ),
    )
    state = b.AddSystem(TrajectorySource(trajectory, 1, True))
    accel = b.AddSystem(TrajectorySource(trajectory.MakeDerivative(2), 0, True))
    b.Connect(state.get_output_port(), controller.GetInputPort("desired_state"))
    b.Connect(accel.get_output_port(), controller.GetInputPort("desired_acceleration"))
    b.Connect(a.state, controller.GetInputPort("estimated_state"))
    b.Connect(controller.GetOutputPort("actuation"), a.plant.get_actuation_input_port(a.instance))
    a.log("arm_state", a.state)
    if any(spec.shape != "sphere" for spec in a.obstacle.bodies):  # a capsule's clearance
        a.add_clearance_monitor()
        a.log("clearance", a.monitor.GetOutputPort("clearance"), 0.01)
    return a.build()


def certify(draw: Draw, t0: float, x0, trajectory) -> np.ndarray:
    """Re-simulates the trajectory through the plant (the certificate diagram from the
    plant state x0 at t0) until the draw ends; returns ((3, N) clearances to the
    obstacle, the floor and the arm itself, the peak measured joint speed and
    acceleration over the limits)."""
    from pydrake.systems.analysis import Simulator

    from srs_drake.assembly.metrics import (
        joint_speed_ratio,
        measured_acceleration_ratio,
        read_logs,
    )

    built = certificate_diagram(draw.scenario, trajectory)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    ctx.SetTime(t0)
    built.plant.SetPositionsAndVelocities(
        built.plant.GetMyMutableContextFromRoot(ctx), built.instance, np.asarray(x0, float)
    )
    sim.Initialize()
    sim.AdvanceTo(draw.duration)
    logs = read_logs(built, sim.get_context())
    t, x = logs["arm_state"]
    measured = {
        "speed": joint_speed_ratio(draw.arm, x[7:]),
        "acceleration": measured_acceleration_ratio(draw.arm, t, x[7:]),
    }
    return contact_series(draw, x[:7].T, t, logs.get("clearance")), measured
