"""The shipped models: offline, structure, inertia, and loadable from an installed wheel."""

import os
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from srs_drake.plant.models import ARM, ARM_ELBOW_OFFSET, add_model_package, model_path, models_dir

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_nothing_references_the_remote_drake_models_package():
    offenders = []
    for folder in ("models", "srs_drake"):
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and path.suffix in {".sdf", ".urdf", ".xml", ".py", ".yaml"}:
                if "package://drake_models" in path.read_text():
                    offenders.append(str(path))
    assert offenders == []


@pytest.mark.parametrize("name", [ARM, ARM_ELBOW_OFFSET])
def test_model_resolves_through_package_url(name):
    plant = MultibodyPlant(0.001)
    parser = Parser(plant)
    add_model_package(parser)
    add_model_package(parser)  # idempotent
    (instance,) = parser.AddModels(url=f"package://srs_drake/{name}")
    plant.Finalize()
    assert plant.num_positions() == 7 and plant.num_actuators() == 7
    ctx = plant.CreateDefaultContext()
    masses = [plant.get_body(b).get_mass(ctx) for b in plant.GetBodyIndices(instance)]
    np.testing.assert_allclose(masses[1:], [5.8, 6.4, 3.5, 3.5, 3.5, 1.8, 1.2])
    for b in plant.GetBodyIndices(instance):
        M = plant.get_body(b).CalcSpatialInertiaInBodyFrame(ctx)
        assert M.IsPhysicallyValid()
    # The base is welded to the world and the tip frame sits 0.126 m past the wrist.
    welded = {b.index() for b in plant.GetBodiesWeldedTo(plant.world_body())}
    assert plant.GetBodyByName("link_0", instance).index() in welded
    tip = plant.GetFrameByName("tip", instance).CalcPoseInWorld(ctx)
    np.testing.assert_allclose(tip.translation(), [0, 0, 0.36 + 0.42 + 0.40 + 0.126], atol=1e-12)


def test_models_have_collision_and_visual_geometry_per_moving_link():
    from pydrake.geometry import Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    (instance,) = Parser(plant).AddModels(str(model_path(ARM)))
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    for i in range(1, 8):
        body = plant.GetBodyByName(f"link_{i}", instance)
        frame_id = plant.GetBodyFrameIdOrThrow(body.index())
        for role in (Role.kProximity, Role.kIllustration, Role.kPerception):
            assert inspector.GetGeometries(frame_id, role), (body.name(), role)


def test_models_dir_is_the_checkout_folder_in_a_source_install():
    assert (models_dir() / "package.xml").is_file()


@pytest.mark.slow  # a real `pip install` of the package
def test_installed_wheel_loads_both_models_from_any_directory(tmp_path):
    """`pip install .` (not editable) into a fresh target, then load both models from an
    unrelated working directory with the checkout off the path."""
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--quiet",
            "--target",
            str(target),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    script = textwrap.dedent(
        """
        import sys
        import srs_drake
        from srs_drake.kinematics import srs_arm_from_model_file
        from srs_drake.plant.models import model_path, models_dir
        assert str(models_dir()).startswith(sys.argv[1]), models_dir()
        for name in ("srs_arm.sdf", "srs_arm_elbow_offset.sdf"):
            arm = srs_arm_from_model_file(model_path(name))
            assert abs(arm.d_se - 0.42) < 1e-12
        print("ok", srs_drake.__file__)
        """
    )
    env = dict(os.environ, PYTHONPATH=str(target))
    out = subprocess.run(
        [sys.executable, "-c", script, str(target)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok") and str(target) in out.stdout
