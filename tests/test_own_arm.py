"""A user's own arm: a kinematics-only URDF with STL meshes and package:// URIs runs a
scenario with the warnings it deserves; every model problem is one line naming the key;
the clearance to a mesh arm is exact."""

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from srs_drake.plant.arm_description import ArmDescription, ModelError
from srs_drake.plant.arm_preparation import prepare_arm
from srs_drake.tools.cli import main

from .arm_files import TIP, random_q, write_arm_package


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SRS_DRAKE_CACHE", str(tmp_path / "cache"))


def _scenario(folder, arm_keys: dict, duration: float = 1.0) -> str:
    """A scenario file in `folder` whose arm section is arm_keys (paths relative to it)."""
    from pydrake.common.yaml import yaml_dump

    body = {
        "short": {
            "duration": duration,
            "arm": arm_keys,
            "obstacle": {"radius": 0.05, "waypoints": [[0.0, 0.3, 0.5, 0.7]]},
        }
    }
    path = folder / "scenario.yaml"
    path.write_text(yaml_dump(body))
    return str(path)


def _arm_keys(**changes) -> dict:
    keys = {"model": "test_arm/urdf/arm.urdf", **TIP}
    keys.update(changes)
    return keys


def test_kinematics_only_urdf_runs_with_one_warning_line_each(tmp_path, caplog, capsys):
    write_arm_package(tmp_path)
    out = tmp_path / "out"
    with caplog.at_level(logging.WARNING, logger="srs_drake"):
        rc = main(
            [
                "run",
                "--scenarios",
                _scenario(tmp_path, _arm_keys()),
                "--out",
                str(out),
                "--no-replay",
                "--no-baseline",
            ]
        )
    assert rc == 0, capsys.readouterr().err
    warnings = [r.getMessage() for r in caplog.records if r.name == "srs_drake"]
    assert all("\n" not in w for w in warnings)
    mass = [w for w in warnings if "no mass in links" in w]
    effort = [w for w in warnings if "no effort limits" in w]
    offset = [w for w in warnings if "nearly S-R-S" in w]
    assert len(mass) == len(effort) == len(offset) == 1, warnings
    assert "l1, l2, l3, l4, l5, l6, l7" in mass[0] and "base" not in mass[0]
    assert "j1, j2, j3, j4, j5, j6, j7" in effort[0]
    assert "0.4 mm" in offset[0] and "'j1' and 'j2'" in offset[0]
    metrics = json.loads((out / "short" / "metrics.json").read_text())
    assert metrics["ik_failures"] == 0 and metrics["joint_limit_violations"] == 0
    # Measured on the actual plant: the fitted S-R-S IK's error stays near the offset.
    assert metrics["max_tip_position_deviation_m"] < 2e-3


def test_estimated_inertia_is_the_hulls_at_the_stated_density(tmp_path):
    from srs_drake.plant.arm_plant import plant_from_model_file

    urdf = write_arm_package(tmp_path)
    prepared = prepare_arm(ArmDescription(model=str(urdf), density=2000.0, **TIP))
    plant, instance = plant_from_model_file(prepared)
    body = plant.GetBodyByName("l3", instance)
    # The STL cylinder (24 sides, r 6 cm, 22 cm long): the hull is the 24-gon prism.
    area = 0.5 * 24 * 0.06**2 * np.sin(2 * np.pi / 24)
    assert body.default_mass() == pytest.approx(2000.0 * area * 0.22, rel=1e-6)
    assert body.default_com() == pytest.approx([0.0, 0.0, 0.11], abs=1e-9)


def _refusal(tmp_path, capsys, arm_keys, q_task=None):
    keys = dict(arm_keys)
    if q_task is not None:
        keys["q_task"] = q_task
    out = tmp_path / "out"
    rc = main(["run", "--scenarios", _scenario(tmp_path, keys), "--out", str(out), "--no-replay"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not out.exists(), err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    "change, key, says",
    [
        ({"model": "test_arm/urdf/missing.urdf"}, "arm.model", "no such model file"),
        ({"tip_frame": "flange"}, "arm.tip_frame", "no frame named 'flange'"),
        ({"srs_tolerance": 1e-4}, "arm.model", "'j1' and 'j2': the axes miss each other by 0.4 mm"),
        ({"inertia": "from_file"}, "arm.inertia", "links without mass: l1, l2"),
        ({"packages": {"test_arm": "nowhere"}}, "arm.packages.test_arm", "no such folder"),
    ],
)
def test_model_problems_are_one_line(tmp_path, capsys, change, key, says):
    write_arm_package(tmp_path)
    err = _refusal(tmp_path, capsys, _arm_keys(**change))
    assert f"'{key}'" in err and says in err and "scenario 'short'" in err


def test_q_task_outside_the_limits_is_one_line(tmp_path, capsys):
    write_arm_package(tmp_path)
    err = _refusal(tmp_path, capsys, _arm_keys(), q_task=[0.0, 2.5, 0.0, -1.6, 0.0, 0.9, 0.0])
    assert "'arm.q_task'" in err and "outside the joint limits" in err and "arm.urdf" in err


def test_unknown_package_and_unreadable_mesh_are_one_line(tmp_path, capsys):
    urdf = write_arm_package(tmp_path)
    urdf.write_text(urdf.read_text().replace("package://test_arm/meshes/l2", "package://other/l2"))
    err = _refusal(tmp_path, capsys, _arm_keys())
    assert "'arm.packages'" in err and "package 'other'" in err and "arm.urdf" in err
    urdf = write_arm_package(tmp_path / "b")
    (urdf.parent.parent / "meshes" / "l3.stl").write_bytes(b"solid nonsense\nfacet oops\n")
    err = _refusal(tmp_path, capsys, _arm_keys(model="b/test_arm/urdf/arm.urdf"))
    assert "'arm.model'" in err and "l3.stl" in err and "cannot be read" in err


def test_missing_velocity_limits_are_refused_unless_given(tmp_path, capsys):
    write_arm_package(tmp_path, velocity=False)
    err = _refusal(tmp_path, capsys, _arm_keys())
    assert "'arm.velocity_limits'" in err and "j1, j2, j3, j4, j5, j6, j7" in err
    arm = prepare_arm(
        ArmDescription(
            model=str(tmp_path / "test_arm/urdf/arm.urdf"), velocity_limits=[1.0] * 7, **TIP
        )
    )
    assert arm.velocity_limits == (1.0,) * 7


def test_not_srs_is_one_line(tmp_path, capsys):
    urdf = write_arm_package(tmp_path)
    text = urdf.read_text().replace('name="j4" type="revolute"', 'name="j4" type="prismatic"')
    urdf.write_text(text)
    err = _refusal(tmp_path, capsys, _arm_keys())
    assert "'arm.tip_frame'" in err or "'arm.model'" in err
    assert "prismatic" in err and "arm.urdf" in err


# ---------------------------------------------------------------- clearance to meshes


@pytest.fixture(scope="module")
def mesh_arm(tmp_path_factory):
    """The kinematics-only arm in a diagram: plant, SceneGraph, ArmGeometry, monitor."""
    from pydrake.systems.framework import DiagramBuilder

    from srs_drake.plant.arm_geometry import ArmGeometry
    from srs_drake.plant.arm_plant import add_arm_plant
    from srs_drake.plant.arm_reader import read_srs_arm

    folder = tmp_path_factory.mktemp("mesh_arm")
    urdf = write_arm_package(folder)
    prepared = prepare_arm(ArmDescription(model=str(urdf), **TIP))
    builder = DiagramBuilder()
    plant, sg, inst = add_arm_plant(builder, model=prepared)
    diagram = builder.Build()
    tip = plant.GetFrameByName(prepared.tip_frame_name, inst)
    arm = read_srs_arm(plant, inst, tip, prepared.srs_tolerance)
    return diagram, plant, sg, inst, arm, ArmGeometry(plant, sg, inst, arm)


def _hull_distance_qp(vertices, p) -> float:
    """Brute force, independent of the triangles: min |V^T lam - p| over the simplex of
    the hull's vertices (a QP for Clarabel)."""
    from pydrake.solvers import ClarabelSolver, MathematicalProgram

    prog = MathematicalProgram()
    lam = prog.NewContinuousVariables(vertices.shape[0])
    prog.AddBoundingBoxConstraint(0.0, 1.0, lam)
    prog.AddLinearEqualityConstraint(np.ones((1, lam.size)), [1.0], lam)
    prog.Add2NormSquaredCost(vertices.T, p, lam)
    result = ClarabelSolver().Solve(prog)
    assert result.is_success()
    return float(np.linalg.norm(vertices.T @ result.GetSolution(lam) - p))


def test_clearance_to_a_mesh_arm_is_the_exact_hull_distance(mesh_arm):
    """ArmGeometry (PoE, vectorised) against a QP over each hull's vertices posed by
    Drake's own kinematics, at random configurations and obstacle positions."""
    diagram, plant, sg, inst, arm, geometry = mesh_arm
    from pydrake.geometry import Role

    ctx = diagram.CreateDefaultContext()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    inspector = sg.model_inspector()
    rng = np.random.default_rng(7)
    qs = random_q(arm, rng, 12)
    checked = inside = 0
    for q in qs:
        plant.SetPositions(pctx, inst, q)
        pts = arm.points(q)
        centers = np.array([pts[k] for k in "SEWT"])[rng.integers(0, 4, 6)]
        centers += rng.normal(0.0, 0.08, centers.shape)
        got = geometry.clearance(np.tile(q, (len(centers), 1)), centers, 0.0)
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
        for c, d in zip(centers, got):
            best = np.inf
            for b in plant.GetBodyIndices(inst):
                for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(b), Role.kProximity):
                    hull = inspector.GetShape(g).GetConvexHull()
                    V = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
                    X = query.GetPoseInWorld(g)
                    p = X.inverse().multiply(c)
                    normals = np.array([hull.face_normal(f) for f in range(hull.num_faces())])
                    offsets = [
                        normals[f] @ V[hull.element(f).vertex(0)] for f in range(len(normals))
                    ]
                    depth = (normals @ p - offsets).max()
                    best = min(best, depth if depth <= 0.0 else _hull_distance_qp(V, p))
            inside += best < 0.0
            assert d == pytest.approx(best, abs=1e-6)
            checked += 1
    assert checked == 72 and inside > 0


def test_monitor_and_offline_clearance_agree_on_a_mesh_arm(mesh_arm):
    from srs_drake.systems.clearance_monitor import ClearanceMonitor

    diagram, plant, sg, inst, arm, geometry = mesh_arm
    rng = np.random.default_rng(3)
    ctx = diagram.CreateDefaultContext()
    pctx = plant.GetMyMutableContextFromRoot(ctx)

    class _Obstacle:  # the monitor needs the obstacle's geometry ids and bodies only
        geometry_ids, bodies = [], []

    monitor = ClearanceMonitor(sg, plant, inst, _Obstacle())
    for q in random_q(arm, rng, 20):
        plant.SetPositions(pctx, inst, q)
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
        c = arm.points(q)["E"] + rng.normal(0.0, 0.1, 3)
        live = monitor._point_clearance(query, c)
        by_shape = min(float(fn(c[None, :])[0]) for fn in monitor._shape_functions(query))
        assert live == pytest.approx(by_shape, abs=1e-12)
        assert live == pytest.approx(geometry.clearance(q[None, :], c[None, :], 0.0)[0], abs=1e-9)


def test_self_filter_capsules_cover_the_mesh_arm(mesh_arm):
    *_, geometry = mesh_arm
    radii = geometry.capsule_radii()
    # The STL cylinders (r 7 cm base, 6 cm links) drawn as 24-gons: the capsule radius is
    # the polygon's corner radius, and a link's end cap may reach past its segment.
    assert radii[0] == pytest.approx(0.07, abs=2e-3)
    assert all(0.06 - 1e-9 <= r <= 0.1 for r in radii[1:]), radii


def test_link_capsules_cover_every_hull_vertex(mesh_arm):
    """The mesh arm's self-filter capsules (one per link) contain every vertex of every
    collision hull, at random configurations."""
    *_, arm, geometry = mesh_arm
    capsules = geometry.link_capsules()
    rng = np.random.default_rng(5)
    for q in random_q(arm, rng, 20):
        T = geometry.joint_transforms(q)[0]
        world = [
            shape.polytope.vertices @ (T[k] @ X0)[:3, :3].T + (T[k] @ X0)[:3, 3]
            for k, shape, X0 in geometry.shapes
        ]
        assert capsules(q).surface_distance(np.concatenate(world)).max() <= 1e-9


def test_model_errors_name_the_key():
    with pytest.raises(ModelError, match="'arm.model'.*no such model file"):
        prepare_arm(ArmDescription(model="no_such_arm.sdf"))


def test_self_filter_score_against_the_label_image():
    """The fitted capsules remove every arm pixel and keep most of an obstacle 3 cm or
    more from the arm (the README's figures are the 40-frame run)."""
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.tools.analysis.self_filter import self_filter_score

    score = self_filter_score(load_scenario("elbow"), frames=8, seed=1)
    assert score["arm_pixels"] > 10_000 and score["obstacle_pixels_3cm_plus"] > 1_000
    assert score["arm_pixels_removed_share"] > 0.999
    assert score["obstacle_pixels_kept_share_3cm_plus"] > 0.95


def test_near_self_filter_keeps_an_obstacle_within_3_cm_and_still_removes_the_noisy_arm():
    """rvg-plus's near filter against the label image with the Kinect's noise on the
    depth: the arm's pixels are still removed, and the obstacle's pixels 1-3 cm from the
    arm are kept where the 3 cm margin drops some (the README's figures: 40 frames)."""
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.tools.analysis.self_filter import self_filter_score

    s = load_scenario("elbow")
    s.camera.noise = True
    near = self_filter_score(s, frames=12, seed=2, near=True)
    plain = self_filter_score(s, frames=12, seed=2)
    assert near["obstacle_pixels_1_3cm"] > 100
    assert near["arm_pixels_removed_share"] > 0.9999
    assert near["obstacle_pixels_kept_share_1_3cm"] > 0.99
    assert near["obstacle_pixels_kept_share_1_3cm"] > plain["obstacle_pixels_kept_share_1_3cm"]
    assert near["obstacle_pixels_kept_share_3cm_plus"] > 0.99


def test_base_pose_places_the_arm(tmp_path):
    urdf = write_arm_package(tmp_path)
    arm = _arm(urdf, base_pose=[0.1, -0.2, 0.05, 0.0, 0.0, 90.0])
    home = _arm(urdf)
    q = np.array([0.2, 0.5, -0.1, -1.2, 0.3, 0.8, 0.1])
    R_z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    R, p = arm.tip_pose_matrix(q)
    R0, p0 = home.tip_pose_matrix(q)
    assert np.allclose(p, R_z @ p0 + [0.1, -0.2, 0.05], atol=1e-9)
    assert np.allclose(R, R_z @ R0, atol=1e-9)


def _arm(urdf, **keys):
    from srs_drake.plant.arm_reader import load_srs_arm

    return load_srs_arm(ArmDescription(model=str(urdf), **TIP, **keys))


def test_base_frame_names_a_link_and_a_welded_file_refuses_a_base_pose(tmp_path):
    urdf = write_arm_package(tmp_path)
    with pytest.raises(ModelError, match="'arm.base_frame'.*no frame named 'plinth'"):
        _arm(urdf, base_frame="plinth")
    welded = urdf.read_text().replace(
        '<link name="base">',
        '<link name="world"/><joint name="fix" type="fixed">'
        '<parent link="world"/><child link="base"/></joint><link name="base">',
    )
    urdf.write_text(welded)
    assert _arm(urdf).p_WB == pytest.approx([0.0, 0.0, 0.0])
    with pytest.raises(ModelError, match="'arm.base_pose'.*welds the arm to the world"):
        _arm(urdf, base_pose=[0.1, 0, 0, 0, 0, 0])


def _collada(vertices, faces) -> str:
    """A minimal COLLADA 1.4 document of one triangle mesh (what CAD exporters write,
    without materials)."""
    pos = " ".join(f"{x:.6f}" for x in np.asarray(vertices).ravel())
    idx = " ".join(str(i) for i in np.asarray(faces).ravel())
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
<library_geometries><geometry id="g"><mesh>
<source id="p"><float_array id="pa" count="{len(vertices) * 3}">{pos}</float_array>
<technique_common><accessor source="#pa" count="{len(vertices)}" stride="3">
<param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
</accessor></technique_common></source>
<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
<triangles count="{len(faces)}"><input semantic="VERTEX" source="#v" offset="0"/>
<p>{idx}</p></triangles></mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="s"><node id="n">
<instance_geometry url="#g"/></node></visual_scene></library_visual_scenes>
<scene><instance_visual_scene url="#s"/></scene></COLLADA>
"""


def test_collada_meshes_are_converted(tmp_path):
    """A .dae mesh converted once, by content, into the cache, and measured as its hull."""
    import trimesh

    from srs_drake.plant.description_files import cache_dir

    urdf = write_arm_package(tmp_path)
    mesh = trimesh.creation.cylinder(radius=0.06, height=0.2, sections=24)
    mesh.apply_translation([0.0, 0.0, 0.1])
    dae = urdf.parent.parent / "meshes" / "l2.dae"
    dae.write_text(_collada(mesh.vertices, mesh.faces))
    urdf.write_text(urdf.read_text().replace("meshes/l2.stl", "meshes/l2.dae"))
    arm = _arm(urdf)
    assert arm.d_se == pytest.approx(0.42)
    objs = sorted((cache_dir() / "meshes").glob("*.obj"))
    sources = {p.read_bytes() for p in dae.parent.iterdir()}  # equal files share a copy
    assert len(objs) == len({p.read_bytes() for p in objs}) == len(sources)
    prepared = prepare_arm(ArmDescription(model=str(urdf), **TIP))
    assert str(dae) not in Path(prepared.file).read_text()  # rewritten to its OBJ copy
