"""The arm as a Drake MultibodyPlant: the 1 ms discrete plant of the diagram, and the
arm-only plant a controller uses for its inverse dynamics."""

from __future__ import annotations

from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig

from srs_drake.plant.arm_description import PreparedArm, as_description
from srs_drake.plant.arm_preparation import prepare_arm
from srs_drake.plant.models import ARM


def add_arm_plant(
    builder, time_step: float = 1e-3, model: str = ARM, q0=None, floor: bool = False, boxes=()
):
    """Adds the arm (discrete, gravity on, no contact needed) with a SceneGraph.

    Sampled output ports are off so that the closed loop is a difference equation
    (Linearize needs it), and the arm's self-collisions are filtered (AutoDiffXd has no
    cylinder-cylinder queries, and an S-R-S arm's links touch only through their joints).
    floor adds a floor for the camera to see (visual only), boxes the scenario's static
    boxes (core.obstacle_path.BoxSpec, visual only: their clearance is measured from the
    logs, as the floor's). Returns (plant, scene_graph, instance).
    """
    config = MultibodyPlantConfig(
        time_step=time_step, discrete_contact_approximation="sap", use_sampled_output_ports=False
    )
    plant, scene_graph = AddMultibodyPlant(config, builder)
    instance = add_arm_model(plant, model)
    if floor:
        from srs_drake.plant.scene import add_floor

        add_floor(plant)
    if boxes:
        from srs_drake.plant.scene import add_boxes

        add_boxes(plant, boxes)
    plant.Finalize()
    if q0 is not None:
        plant.SetDefaultPositions(instance, q0)
    inspector = scene_graph.model_inspector()
    ids = [
        g
        for b in plant.GetBodyIndices(instance)
        for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(b), Role.kProximity)
    ]
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(GeometrySet(ids))
    )
    return plant, scene_graph, instance


def make_controller_plant(model: str = ARM) -> MultibodyPlant:
    """A finalized continuous plant of the arm alone (no SceneGraph): the model a
    controller inverts."""
    plant = MultibodyPlant(0.0)
    add_arm_model(plant, model)
    plant.Finalize()
    return plant


def plant_from_model_file(path):
    """A finalized continuous plant holding the model at `path` (its base welded at the
    origin unless the file welds it) and its model instance."""
    plant = MultibodyPlant(0.0)
    instance = add_arm_model(plant, path)
    plant.Finalize()
    return plant, instance


def add_arm_model(plant, model) -> object:
    """Parses one arm into a plant (before Finalize) and returns its instance.

    `model`: a shipped model's name, a path to an SDF/URDF file, an ArmDescription or a
    PreparedArm (plant.arm_description: packages, meshes, inertia, actuators, limits,
    base weld and tip frame). package://srs_drake resolves offline.
    """
    if not isinstance(model, PreparedArm):
        model = prepare_arm(as_description(model))
    return model.add_to(plant)
