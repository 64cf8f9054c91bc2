"""A real public description: the KUKA LBR iiwa 14 R820 URDF that the pybullet package
ships (STL collision meshes, OBJ visuals, a massless base, no transmissions), read and
run as a user would, through srs_drake/scenarios/iiwa.yaml."""

import json

import numpy as np
import pytest

from srs_drake.assembly.scenario import load_scenarios, resolve_scenarios_path
from srs_drake.kinematics import srs_arm_from_model_file
from srs_drake.plant.models import model_path

from .arm_files import assert_only_known_contacts, run_in_processes

IIWA = "package://pybullet_data/kuka_iiwa/model.urdf"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SRS_DRAKE_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


def test_the_iiwa_urdf_is_the_shipped_arms_kinematics():
    arm = srs_arm_from_model_file(IIWA, tip_frame="lbr_iiwa_link_7", tip_offset=(0, 0, 0.045))
    shipped = srs_arm_from_model_file(model_path("srs_arm.sdf"))
    for name in ("d_bs", "d_se", "d_ew", "d_wt"):
        assert getattr(arm, name) == pytest.approx(getattr(shipped, name), abs=1e-9)
    assert arm.srs_offset[1] < 1e-9  # exactly S-R-S: no warning
    q = np.array([0.3, 0.6, -0.2, -1.6, 0.4, 0.9, 0.1])
    R, p = arm.tip_pose_matrix(q)
    R0, p0 = shipped.tip_pose_matrix(q)
    assert np.allclose(p, p0, atol=1e-9) and np.allclose(R @ R0.T, np.eye(3), atol=1e-9)


@pytest.mark.slow
def test_the_paper_experiments_on_the_iiwa_meshes(tmp_path):
    """Each experiment gains >= 3 cm of clearance over its baseline, none collides, no
    joint-limit violation; minor-risk moves the tip < 2 mm and 2 mrad. Two processes,
    two experiments each."""
    names = list(load_scenarios(resolve_scenarios_path("iiwa")))
    assert names == ["tip", "wrist", "elbow", "minor-risk"]
    run_in_processes(
        [("iiwa", tmp_path / f"p{k}", pair) for k, pair in enumerate((names[:2], names[2:]))]
    )
    for k, name in enumerate(names):
        m = json.loads((tmp_path / f"p{k // 2}" / name / "metrics.json").read_text())
        assert_only_known_contacts(name, m)
        assert m["joint_limit_violations"] == 0, (name, m)
        assert m["min_clearance_m"] - m["min_clearance_baseline_m"] >= 0.03, (name, m)
        if name == "minor-risk":
            assert m["max_tip_position_deviation_m"] < 2e-3
            assert m["max_tip_orientation_deviation_rad"] < 2e-3


def _tracking_error(plant_time_step: float) -> float:
    """Largest joint error (rad) of the iiwa (joint damping 0.5 N m s/rad in its URDF)
    following q(t) = q0 + 0.2 (1 - cos(2 pi t)) on every joint for 1 s (from rest)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from srs_drake.plant.arm_description import ArmDescription
    from srs_drake.plant.arm_plant import add_arm_plant, make_controller_plant
    from srs_drake.systems.impedance_controller import ImpedanceController

    model = ArmDescription(model=IIWA, tip_frame="lbr_iiwa_link_7")
    q0 = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0])
    t = np.linspace(0.0, 1.0, 201)
    q = q0[:, None] + 0.2 * (1.0 - np.cos(2 * np.pi * t))[None, :]
    traj = PiecewisePolynomial.CubicShapePreserving(t, q, zero_end_point_derivatives=False)
    builder = DiagramBuilder()
    plant, _, inst = add_arm_plant(builder, model=model, q0=q0)
    ctrl = builder.AddSystem(
        ImpedanceController(
            make_controller_plant(model), 400.0, 1.0, plant_time_step=plant_time_step
        )
    )
    x_d = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
    a_d = builder.AddSystem(TrajectorySource(traj.derivative(2)))
    builder.Connect(plant.get_state_output_port(inst), ctrl.GetInputPort("estimated_state"))
    builder.Connect(x_d.get_output_port(), ctrl.GetInputPort("desired_state"))
    builder.Connect(a_d.get_output_port(), ctrl.GetInputPort("desired_acceleration"))
    builder.Connect(ctrl.GetOutputPort("actuation"), plant.get_actuation_input_port(inst))
    log = LogVectorOutput(plant.get_state_output_port(inst), builder, publish_period=1e-3)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(1.0)
    data = log.FindLog(sim.get_context())
    return float(np.abs(data.data()[:7] - traj.vector_values(data.sample_times())).max())


def test_the_controller_compensates_the_discrete_plants_implicit_damping():
    """Drake's discrete plant applies joint damping at the end-of-step velocity; with the
    plant's time step the controller compensates it there, and tracks far better on the
    iiwa's light distal links."""
    explicit, implicit = _tracking_error(0.0), _tracking_error(1e-3)
    assert implicit < 0.2 * explicit and implicit < 2e-3, (explicit, implicit)
