"""The arm as a Drake MultibodyPlant: the 1 ms discrete plant of the diagram, and the
arm-only plant a controller uses for its inverse dynamics."""

from __future__ import annotations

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
    parser = Parser(plant)
    add_model_package(parser)
    (instance,) = parser.AddModels(str(model_path(model)))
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
    parser = Parser(plant)
    add_model_package(parser)
    parser.AddModels(str(model_path(model)))
    plant.Finalize()
    return plant
