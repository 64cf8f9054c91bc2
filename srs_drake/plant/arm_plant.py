"""The arm as a Drake MultibodyPlant: the 1 ms discrete plant of the diagram, and the
arm-only plant a controller uses for its inverse dynamics."""

from __future__ import annotations

from pathlib import Path

from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig

from srs_drake.plant.models import ARM, add_model_package, model_path


def add_arm_plant(builder, time_step: float = 1e-3, model: str = ARM, q0=None, floor: bool = False):
    """Adds the arm (discrete, gravity on, no contact needed) with a SceneGraph.

    Sampled output ports are off so that the closed loop is a difference equation
    (Linearize needs it), and the arm's self-collisions are filtered (AutoDiffXd has no
    cylinder-cylinder queries, and an S-R-S arm's links touch only through their joints).
    floor adds a floor for the camera to see (visual only). Returns (plant, scene_graph,
    instance).
    """
    config = MultibodyPlantConfig(
        time_step=time_step, discrete_contact_approximation="sap", use_sampled_output_ports=False
    )
    plant, scene_graph = AddMultibodyPlant(config, builder)
    instance = add_arm_model(plant, model)
    if floor:
        from srs_drake.plant.scene import add_floor

        add_floor(plant)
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
    """Parses one arm model into a plant (before Finalize) and returns its instance.

    `model` is a shipped model's name or a path to an SDF/URDF file; package://srs_drake
    resolves offline. A model whose file does not weld it to the world gets its single
    root link welded at the origin.
    """
    parser = Parser(plant)
    add_model_package(parser)
    path = model_path(model) if Path(str(model)).name == str(model) else Path(model)
    instances = parser.AddModels(str(path))
    if len(instances) != 1:
        raise ValueError(f"{path}: expected one model, found {len(instances)}")
    (instance,) = instances
    world = plant.world_body()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
    if not any(j.parent_body().index() == world.index() for j in joints):
        children = {j.child_body().index() for j in joints}
        roots = [b for b in plant.GetBodyIndices(instance) if b not in children]
        if len(roots) != 1:
            raise ValueError(f"{path}: cannot find the single base link to weld")
        plant.WeldFrames(world.body_frame(), plant.get_body(roots[0]).body_frame())
    return instance
