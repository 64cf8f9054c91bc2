"""Every description format a user has: ROS-Industrial frame links, xacro, MuJoCo MJCF,
an arm with a gripper whose joints are held. The ROS-Industrial KUKA LBR iiwa 14 support
package is the one the rtb-data package ships, unchanged."""

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from srs_drake.assembly.scenario import load_scenarios, resolve_scenarios_path
from srs_drake.kinematics import srs_arm_from_model_file
from srs_drake.plant.arm_description import ArmDescription
from srs_drake.plant.arm_plant import plant_from_model_file
from srs_drake.plant.arm_preparation import prepare_arm
from srs_drake.tools.cli import main

from .arm_files import (
    MOUNT_QUAT,
    TIP,
    assert_only_known_contacts,
    run_in_processes,
    write_arm_package,
    write_gripper_arm,
    write_mjcf_arm,
    write_mjcf_frame_arm,
)

rtbdata = pytest.importorskip("rtbdata")
KUKA = Path(rtbdata.__path__[0]) / "xacro" / "kuka_description"
URDF = KUKA / "kuka_lbr_iiwa" / "urdf" / "lbr_iiwa_14_r820.urdf"
XACRO = KUKA / "kuka_lbr_iiwa" / "urdf" / "lbr_iiwa_14_r820.xacro"
PACKAGES = {"kuka_lbr_iiwa_support": str(KUKA / "kuka_lbr_iiwa"), "kuka_description": str(KUKA)}


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SRS_DRAKE_CACHE", str(tmp_path / "cache"))


def _scenario(folder, arm_keys: dict, duration: float = 1.0, waypoints=None) -> str:
    from pydrake.common.yaml import yaml_dump

    obstacle = {"radius": 0.05, "waypoints": waypoints or [[0.0, 0.3, 0.5, 0.7]]}
    body = {"short": {"duration": duration, "arm": arm_keys, "obstacle": obstacle}}
    path = folder / "scenario.yaml"
    path.write_text(yaml_dump(body))
    return str(path)


def _run(tmp_path, capsys, arm_keys, **kwargs):
    """(exit code, stderr, metrics or None) of `srs-drake run` on a one-scenario file."""
    out = tmp_path / "out"
    argv = ["run", "--scenarios", _scenario(tmp_path, arm_keys, **kwargs), "--out", str(out)]
    rc = main([*argv, "--no-replay", "--no-baseline"])
    err = capsys.readouterr().err.strip()
    metrics = out / "short" / "metrics.json"
    return rc, err, json.loads(metrics.read_text()) if metrics.is_file() else None


def _refused(tmp_path, capsys, arm_keys, key, *says):
    rc, err, metrics = _run(tmp_path, capsys, arm_keys)
    assert rc == 2 and metrics is None and not (tmp_path / "out").exists(), err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert f"'{key}'" in err and "scenario 'short'" in err, err
    for s in says:
        assert s in err, err
    return err


def _plant_summary(prepared):
    """Bodies (name, mass) and joints (name, type) of a prepared description's plant."""
    plant, instance = plant_from_model_file(prepared)
    bodies = sorted(
        (plant.get_body(b).name(), round(plant.get_body(b).default_mass(), 9))
        for b in plant.GetBodyIndices(instance)
    )
    joints = sorted(
        (plant.get_joint(j).name(), plant.get_joint(j).type_name())
        for j in plant.GetJointIndices(instance)
    )
    return bodies, joints


# ------------------------------------------------------------------ frame links


def test_ros_industrial_urdf_with_frame_links_is_read_unchanged():
    """base and tool0 (no inertial, no geometry, on fixed joints) are frames: accepted
    silently; the moving links' inertia is estimated, the tip is tool0."""
    description = ArmDescription(model=str(URDF), tip_frame="tool0", packages=PACKAGES)
    bodies, _ = _plant_summary(prepare_arm(description))
    masses = dict(bodies)
    assert masses["tool0"] == 0.0 and masses["base"] == 0.0
    assert all(masses[f"link_{k}"] > 0.2 for k in range(1, 8))  # hull estimates
    arm = srs_arm_from_model_file(description)
    assert arm.d_bs == pytest.approx(0.36, abs=1e-9)
    assert arm.d_wt == pytest.approx(0.126, abs=1e-9)  # tool0: the flange
    assert arm.srs_offset[1] == pytest.approx(0.00043624, abs=1e-8)


def test_a_massless_link_without_geometry_on_a_moving_joint_is_still_refused(tmp_path, capsys):
    urdf = write_arm_package(tmp_path)
    text = urdf.read_text()
    text = text.replace(
        "</robot>",
        '<link name="tool0"/><joint name="flange" type="fixed"><parent link="l7"/>'
        '<child link="tool0"/><origin xyz="0 0 0.046"/></joint>'
        '<link name="dangling"/><joint name="spin" type="revolute"><parent link="base"/>'
        '<child link="dangling"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" velocity="1"/></joint></robot>',
    )
    urdf.write_text(text)
    keys = {"model": "test_arm/urdf/arm.urdf", "tip_frame": "tool0"}
    _refused(tmp_path, capsys, keys, "arm.inertia", "link 'dangling' has no mass and no geometry")
    # Without the moving one, the frame is silent and is the tip.
    urdf.write_text(
        text.replace('<link name="dangling"/>', "").split('<joint name="spin"')[0] + "</robot>"
    )
    arm = srs_arm_from_model_file(
        ArmDescription(model=str(urdf), tip_frame="tool0", velocity_limits=[1.5] * 7)
    )
    assert arm.d_wt == pytest.approx(0.126, abs=1e-9)


# ------------------------------------------------------------------ xacro


def test_the_xacro_source_gives_the_urdfs_plant():
    """The ROS-Industrial xacro ($(find kuka_lbr_iiwa_support), package://${...} meshes)
    expands to the same bodies, masses and joints as the package's own URDF."""
    urdf = prepare_arm(ArmDescription(model=str(URDF), tip_frame="tool0", packages=PACKAGES))
    xacro = prepare_arm(ArmDescription(model=str(XACRO), tip_frame="tool0", packages=PACKAGES))
    assert xacro.file.endswith("lbr_iiwa_14_r820.urdf") and xacro.file != str(XACRO)
    assert _plant_summary(xacro) == _plant_summary(urdf)


def _copy_package(tmp_path) -> Path:
    """A copy of the two xacro files (meshes from rtb-data) with a package.xml."""
    pkg = tmp_path / "kuka_lbr_iiwa_support"
    (pkg / "urdf").mkdir(parents=True)
    for f in ("lbr_iiwa_14_r820.xacro", "lbr_iiwa_14_r820_macro.xacro"):
        shutil.copy(KUKA / "kuka_lbr_iiwa" / "urdf" / f, pkg / "urdf" / f)
    (pkg / "package.xml").write_text(
        '<?xml version="1.0"?><package format="2"><name>kuka_lbr_iiwa_support</name></package>'
    )
    return pkg


def test_xacro_cache_follows_every_file_it_read_and_args_apply(tmp_path, monkeypatch):
    """$(find) through a package.xml above the file; the expansion is cached and reused
    until an included file changes; xacro_args set <xacro:arg> values."""
    from srs_drake.plant import description_formats

    pkg = _copy_package(tmp_path)
    main_file, macro = (
        pkg / "urdf" / "lbr_iiwa_14_r820.xacro",
        pkg / "urdf" / "lbr_iiwa_14_r820_macro.xacro",
    )
    main_file.write_text(
        main_file.read_text()
        .replace('prefix=""', 'prefix="$(arg prefix)"')
        .replace("<xacro:include", '<xacro:arg name="prefix" default=""/><xacro:include')
    )
    runs = []
    original = description_formats._run_xacro
    monkeypatch.setattr(
        description_formats, "_run_xacro", lambda *a: runs.append(1) or original(*a)
    )
    packages = {"kuka_description": str(KUKA)}

    def prepared(**kw):
        d = ArmDescription(model=str(main_file), packages=packages, tip_frame="tool0", **kw)
        from srs_drake.plant import arm_preparation

        arm_preparation._PREPARED.clear()
        return prepare_arm(d)

    first = prepared()
    assert prepared().file == first.file and len(runs) == 1  # the cached expansion
    macro.write_text(macro.read_text().replace('velocity="1.4834"', 'velocity="1.2"'))
    changed = prepared()
    assert len(runs) == 2 and changed.file != first.file  # the include changed
    plant, _ = plant_from_model_file(changed)
    assert plant.GetJointByName("joint_a1").velocity_upper_limits()[0] == 1.2
    left = prepare_arm(
        ArmDescription(
            model=str(main_file),
            packages=packages,
            tip_frame="left_tool0",
            xacro_args={"prefix": "left_"},
        )
    )
    plant, _ = plant_from_model_file(left)
    assert plant.HasJointNamed("left_joint_a4") and left.file != changed.file


def test_xacro_problems_are_one_line(tmp_path, capsys):
    pkg = _copy_package(tmp_path)
    model = str(pkg / "urdf" / "lbr_iiwa_14_r820.xacro")
    # The meshes' package (kuka_description) is not known.
    _refused(
        tmp_path,
        capsys,
        {"model": model, "tip_frame": "tool0"},
        "arm.packages",
        "package 'kuka_description'",
    )
    (pkg / "package.xml").unlink()  # now $(find kuka_lbr_iiwa_support) fails too
    _refused(
        tmp_path,
        capsys,
        {"model": model, "packages": {"kuka_description": str(KUKA)}},
        "arm.packages",
        "kuka_lbr_iiwa_support",
    )
    text = Path(model).read_text().replace('prefix=""', 'prefix="$(arg side)"')
    Path(model).write_text(text)
    keys = {"model": model, "packages": PACKAGES | {"kuka_lbr_iiwa_support": str(pkg)}}
    _refused(tmp_path, capsys, keys, "arm.xacro_args", "side")


# ------------------------------------------------------------------ MJCF


def test_an_mjcf_arm_runs_with_its_warnings_and_one_line_refusals(tmp_path, capsys, caplog):
    """STL meshes converted, the zero-mass base body accepted (Drake's MuJoCo parser would
    abort on it), sites refused as tips naming their body, velocity limits required."""
    model = write_mjcf_arm(tmp_path)
    keys = {"model": str(model), "tip_frame": "l7"}
    _refused(tmp_path, capsys, keys, "arm.velocity_limits", "j1, j2, j3, j4, j5, j6, j7")
    _refused(
        tmp_path,
        capsys,
        keys | {"tip_frame": "flange", "velocity_limits": [1.5] * 7},
        "arm.tip_frame",
        "MJCF site",
        "Drake does not read sites",
        "'l7'",
        "[0, 0, 0.046]",
    )
    keys |= {"tip_offset": [0.0, 0.0, 0.046], "velocity_limits": [1.5] * 7}
    with caplog.at_level(logging.WARNING):
        rc, err, metrics = _run(tmp_path, capsys, keys)
    assert rc == 0, err
    drake = [r.getMessage() for r in caplog.records if r.name == "drake"]
    assert not [w for w in drake if "site" in w or "obj" in w.lower()], drake
    ours = [r.getMessage() for r in caplog.records if r.name == "srs_drake"]
    assert any("nearly S-R-S" in w for w in ours) and any("no effort limits" in w for w in ours)
    assert metrics["ik_failures"] == 0 and metrics["joint_limit_violations"] == 0
    assert metrics["max_tip_position_deviation_m"] < 2e-3
    # The arm is the URDF package's: same S-R-S lengths, masses from the meshes' geoms.
    arm = srs_arm_from_model_file(ArmDescription(**keys))
    urdf_arm = srs_arm_from_model_file(
        ArmDescription(model=str(write_arm_package(tmp_path)), **TIP)
    )
    for name in ("d_bs", "d_se", "d_ew", "d_wt"):
        assert getattr(arm, name) == pytest.approx(getattr(urdf_arm, name), abs=1e-9)
    bodies, joints = _plant_summary(prepare_arm(ArmDescription(**keys)))
    assert all(m > 0.0 for _, m in bodies) and len([j for j in joints if j[1] == "revolute"]) == 7


def test_an_mjcf_moving_body_with_zero_mass_is_estimated_or_refused(tmp_path, capsys):
    model = write_mjcf_arm(tmp_path)
    text = model.read_text().replace(
        '<joint name="j4"', '<inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/><joint name="j4"'
    )
    model.write_text(text)
    keys = {"model": str(model), "tip_frame": "l7", "velocity_limits": [1.5] * 7}
    _refused(tmp_path, capsys, keys | {"inertia": "from_file"}, "arm.inertia", "l4")
    plant, instance = plant_from_model_file(prepare_arm(ArmDescription(**keys)))
    area = 0.5 * 24 * 0.06**2 * np.sin(2 * np.pi / 24)  # the 24-gon cylinder's hull
    assert plant.GetBodyByName("l4", instance).default_mass() == pytest.approx(
        1000.0 * area * 0.2, rel=1e-6
    )


def _mount_plant(model, caplog, **keys):
    """(plant, instance, context at a seeded random q, mass-estimate warnings)."""
    caplog.clear()
    description = ArmDescription(model=str(model), tip_frame="mount", **keys)
    with caplog.at_level(logging.WARNING, logger="srs_drake"):
        plant, instance = plant_from_model_file(prepare_arm(description))
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, instance, np.random.default_rng(3).uniform(-1.5, 1.5, 7))
    warned = [r.getMessage() for r in caplog.records if "no mass in links" in r.getMessage()]
    return plant, instance, context, warned


def test_an_mjcf_frame_body_is_a_frame_of_its_parent_and_the_tip(tmp_path, caplog):
    """A body with no joint, no inertial and no geom (only a site: MuJoCo's mount point)
    is a massless frame welded to l7 at its pos and quat, as a URDF frame link is: no
    estimate, `inertia: from_file` accepts it, it is the tip. A zero-mass inertial on it
    is dropped (Drake's parser would abort); with a geom it is estimated as before."""
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RigidTransform

    model = write_mjcf_frame_arm(tmp_path)
    X_LM = RigidTransform(Quaternion(*MOUNT_QUAT), [0.0, 0.0, 0.046])
    text = model.read_text()
    site = '<site name="mount_site"'
    zero = '<inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>'
    for variant in (text, text.replace(site, zero + site)):
        model.write_text(variant)
        plant, instance, context, warned = _mount_plant(
            model, caplog, velocity_limits=[1.5] * 7, inertia="from_file"
        )
        assert not warned
        assert plant.GetBodyByName("mount", instance).default_mass() == 0.0
        l7 = plant.GetFrameByName("l7", instance)
        for name in ("mount", "srs_drake_tip"):  # the body's frame and the arm's tip
            X_WM = plant.GetFrameByName(name, instance).CalcPoseInWorld(context)
            X_WL = l7.CalcPoseInWorld(context)
            assert X_WM.IsNearlyEqualTo(X_WL.multiply(X_LM), 1e-12), name
    arm = srs_arm_from_model_file(
        ArmDescription(model=str(model), tip_frame="mount", velocity_limits=[1.5] * 7)
    )
    assert arm.d_wt == pytest.approx(0.126, abs=1e-9)
    # A mass-less body that carries geometry is no frame: its hull's inertia, with a warning.
    geom = '<geom type="sphere" size="0.02"/>'
    model.write_text(text.replace(site, zero + geom + site))
    plant, instance, _, warned = _mount_plant(model, caplog, velocity_limits=[1.5] * 7)
    assert len(warned) == 1 and "mount" in warned[0], warned
    mass = plant.GetBodyByName("mount", instance).default_mass()
    assert mass == pytest.approx(1000.0 * 4.0 / 3.0 * np.pi * 0.02**3, rel=1e-7)


IIWA_VELOCITIES = [1.483529864, 1.483529864, 1.745329252, 1.308996939]
IIWA_VELOCITIES += [2.268928028, 2.35619449, 2.35619449]  # rad/s: the shipped arm's


@pytest.mark.slow
def test_the_elbow_and_minor_risk_experiments_on_an_mjcf_arm_with_a_frame_tip(tmp_path, capsys):
    """The paper's elbow and minor-risk experiments with the frame body as the tip: the
    elbow gains >= 3 cm over `none`, minor-risk keeps the tip within 2 mm."""
    from pydrake.common.yaml import yaml_dump, yaml_load_file

    paper = yaml_load_file(str(resolve_scenarios_path("paper")))
    arm = {
        "model": str(write_mjcf_frame_arm(tmp_path)),
        "tip_frame": "mount",
        "velocity_limits": IIWA_VELOCITIES,
        "acceleration_limits": [10.0] * 7,  # rad/s^2: the benchmark's budget
    }
    names = ("elbow", "minor-risk")
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml_dump({name: dict(paper[name], arm=arm) for name in names}))
    out = tmp_path / "out"
    rc = main(["run", "--scenarios", str(path), "--out", str(out), "--no-replay"])
    assert rc == 0, capsys.readouterr().err
    for name in names:
        m = json.loads((out / name / "metrics.json").read_text())
        assert_only_known_contacts(name, m)
        assert m["joint_limit_violations"] == 0 and m["ik_failures"] == 0, (name, m)
        if name == "elbow":
            assert m["min_clearance_m"] - m["min_clearance_baseline_m"] >= 0.03, m
        else:
            assert m["max_tip_position_deviation_m"] <= 2e-3, m


# ------------------------------------------------------------------ a gripper


def test_gripper_joints_are_refused_naming_them_unless_held(tmp_path, capsys):
    model = write_gripper_arm(tmp_path)
    keys = {"model": str(model), "tip_frame": "gripper_tcp"}
    _refused(tmp_path, capsys, keys, "arm.hold_joints", "finger_left_joint, finger_right_joint")
    _refused(
        tmp_path,
        capsys,
        keys | {"hold_joints": {"finger_left_joint": 0.2}},
        "arm.hold_joints",
        "finger_right_joint",
    )
    _refused(
        tmp_path,
        capsys,
        keys | {"hold_joints": {"finger_left_joint": 0.2, "finger_right_joint": 2.0}},
        "arm.hold_joints.finger_right_joint",
        "outside",
    )
    _refused(
        tmp_path,
        capsys,
        keys | {"hold_joints": {"thumb": 0.2}},
        "arm.hold_joints.thumb",
        "no joint named 'thumb'",
    )


def test_held_fingers_are_welded_at_their_positions(tmp_path):
    model = write_gripper_arm(tmp_path)
    held = {"finger_left_joint": 0.3, "finger_right_joint": 0.1}
    prepared = prepare_arm(
        ArmDescription(model=str(model), tip_frame="gripper_tcp", hold_joints=held)
    )
    plant, instance = plant_from_model_file(prepared)
    assert plant.num_positions(instance) == 7 and plant.num_actuators() == 7
    ctx = plant.CreateDefaultContext()
    palm = plant.GetFrameByName("palm", instance)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        finger = plant.GetFrameByName(f"finger_{side}", instance)
        R = finger.CalcPose(ctx, palm).rotation().matrix()
        angle = held[f"finger_{side}_joint"]
        c, s = np.cos(angle), sign * np.sin(angle)  # about +-y
        assert np.allclose(R, [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-12)
    arm = srs_arm_from_model_file(
        ArmDescription(model=str(model), tip_frame="gripper_tcp", hold_joints=held)
    )
    assert arm.d_wt == pytest.approx(0.126 + 0.1, abs=1e-9)  # the tip is the gripper's


@pytest.mark.slow
def test_the_elbow_experiment_with_a_held_gripper(tmp_path, capsys):
    paper = load_scenarios(resolve_scenarios_path("paper"))["elbow"]
    keys = {
        "model": str(write_gripper_arm(tmp_path)),
        "tip_frame": "gripper_tcp",
        "hold_joints": {"finger_left_joint": 0.2, "finger_right_joint": 0.2},
    }
    out = tmp_path / "out"
    path = _scenario(
        tmp_path,
        keys,
        duration=paper.duration,
        waypoints=[list(w) for w in paper.obstacle.waypoints],
    )
    rc = main(["run", "--scenarios", path, "--out", str(out), "--no-replay"])
    assert rc == 0, capsys.readouterr().err
    m = json.loads((out / "short" / "metrics.json").read_text())
    assert not m["collided"] and m["joint_limit_violations"] == 0, m
    assert m["min_clearance_m"] - m["min_clearance_baseline_m"] >= 0.03, m


# ------------------------------------------------------------------ the paper's four


@pytest.mark.slow
def test_the_paper_experiments_on_the_ros_industrial_iiwa_urdf_and_xacro(tmp_path):
    """Each experiment, on the URDF and on the xacro: gains >= 3 cm over its baseline,
    none collides; minor-risk moves the tip < 2 mm. One process per format."""
    files = ("iiwa-ros", "iiwa-ros-xacro")
    names = list(load_scenarios(resolve_scenarios_path(files[0])))
    assert names == ["tip", "wrist", "elbow", "minor-risk"]
    assert list(load_scenarios(resolve_scenarios_path(files[1]))) == names
    run_in_processes([(f, tmp_path / f, []) for f in files])
    for f in files:
        for name in names:
            m = json.loads((tmp_path / f / name / "metrics.json").read_text())
            assert_only_known_contacts(name, m)
            assert m["joint_limit_violations"] == 0, (f, name, m)
            assert m["min_clearance_m"] - m["min_clearance_baseline_m"] >= 0.03, (f, name, m)
            if name == "minor-risk":
                assert m["max_tip_position_deviation_m"] < 2e-3, (f, m)


def test_a_parallel_gripper_with_a_mimic_joint_is_held(tmp_path):
    """A URDF gripper of two prismatic fingers, one mimicking the other: both held, no
    coupler constraint is left on the plant (the SAP plant of the diagram)."""
    from pydrake.systems.framework import DiagramBuilder

    from srs_drake.plant.arm_plant import add_arm_plant

    urdf = write_arm_package(tmp_path)
    box = '<visual><geometry><box size="0.01 0.01 0.05"/></geometry></visual>'
    limit = '<limit lower="0" upper="0.04" velocity="0.1" effort="10"/>'
    fingers = "".join(
        f'<link name="f{k}">{box}</link><joint name="g{k}" type="prismatic"><parent link="l7"/>'
        f'<child link="f{k}"/><axis xyz="{s} 0 0"/>{limit}{mimic}</joint>'
        for k, s, mimic in ((1, 1, ""), (2, -1, '<mimic joint="g1"/>'))
    )
    urdf.write_text(urdf.read_text().replace("</robot>", fingers + "</robot>"))
    keys = dict(TIP, model=str(urdf), hold_joints={"g1": 0.02, "g2": 0.02})
    plant, _, instance = add_arm_plant(DiagramBuilder(), model=ArmDescription(**keys))
    assert plant.num_constraints() == 0 and plant.num_positions(instance) == 7
    ctx = plant.CreateDefaultContext()
    gap = plant.GetFrameByName("f1").CalcPose(ctx, plant.GetFrameByName("f2")).translation()
    assert gap == pytest.approx([0.04, 0.0, 0.0], abs=1e-12)
