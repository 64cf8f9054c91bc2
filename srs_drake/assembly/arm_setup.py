"""The arm of a scenario in a plant, read and checked once: its S-R-S kinematics, its
collision geometry, q_task within the limits. Every diagram (the run, the oracle's, the
real-arm processes') sets its arm up here, so a bad model is refused the same way
everywhere: ModelError naming the key and the file (ScenarioError from check_arm)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from srs_drake.assembly.scenario import Scenario, ScenarioError
from srs_drake.core.kinematics import SrsArm
from srs_drake.plant.arm_description import ModelError
from srs_drake.plant.arm_geometry import ArmGeometry
from srs_drake.plant.arm_plant import add_arm_plant
from srs_drake.plant.arm_preparation import prepare_arm
from srs_drake.plant.arm_reader import read_prepared_arm


@dataclass
class ArmSetup:
    """What a diagram needs of its arm: the prepared description, the plant and scene
    graph it was added to, its model instance, the SrsArm and its geometry."""

    model: object  # plant.arm_description.PreparedArm
    plant: object
    scene_graph: object
    instance: object
    arm: SrsArm
    geometry: ArmGeometry


def set_up_arm(s: Scenario, builder) -> ArmSetup:
    """The scenario's arm (with the floor and its static boxes) added to builder, read as
    an S-R-S arm, its default positions q_task; ModelError if it cannot be used."""
    model = prepare_arm(s.arm)
    plant, scene_graph, instance = add_arm_plant(
        builder, time_step=s.arm.time_step, model=model, q0=None, floor=True, boxes=s.boxes
    )
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    arm, tip = read_prepared_arm(plant, instance, model)
    q_task = np.asarray(s.arm.q_task, float)
    if not arm.within_limits(q_task):
        limits = ", ".join(f"{a:.3g}..{b:.3g}" for a, b in zip(arm.q_lower, arm.q_upper))
        raise ModelError(
            "arm.q_task", f"{model.source}: {list(q_task)} is outside the joint limits [{limits}]"
        )
    plant.SetDefaultPositions(instance, q_task)
    geometry = ArmGeometry(plant, scene_graph, instance, arm, tip)
    return ArmSetup(model, plant, scene_graph, instance, arm, geometry)


def check_arm(scenario: Scenario) -> None:
    """Reads the scenario's arm as build_diagram would (description, S-R-S structure,
    q_task within the limits) so that a run can refuse a bad model before it writes
    anything; ScenarioError naming the scenario, the key and the file."""
    from pydrake.systems.framework import DiagramBuilder

    try:
        set_up_arm(scenario, DiagramBuilder())
    except ModelError as e:
        where = f"{scenario.source}: scenario '{scenario.name}'"
        raise ScenarioError(f"{where}: {e}") from None
