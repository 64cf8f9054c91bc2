"""A kinematics-only arm description written by the tests themselves, the way such files
come: a ROS-style package with a package.xml, STL meshes, package:// URIs, no inertial
elements, effort limits of 0 and a 0.4 mm offset between the first two shoulder axes.
Its kinematics are the shipped arm's (d_bs 0.36, d_se 0.42, d_ew 0.40, d_wt 0.126 m)."""

from pathlib import Path

import numpy as np

SHOULDER_OFFSET = 0.0004  # m: joint 2's axis misses joint 1's by this much

# (joint, parent, child, origin xyz in the parent, axis, limit) at q = 0, frames aligned.
JOINTS = [
    ("j1", "base", "l1", (0.0, 0.0, 0.1575), "0 0 1", 2.9),
    ("j2", "l1", "l2", (SHOULDER_OFFSET, 0.0, 0.2025), "0 1 0", 2.0),
    ("j3", "l2", "l3", (-SHOULDER_OFFSET, 0.0, 0.2), "0 0 1", 2.9),
    ("j4", "l3", "l4", (0.0, 0.0, 0.22), "0 -1 0", 2.0),
    ("j5", "l4", "l5", (0.0, 0.0, 0.2), "0 0 1", 2.9),
    ("j6", "l5", "l6", (0.0, 0.0, 0.2), "0 1 0", 2.0),
    ("j7", "l6", "l7", (0.0, 0.0, 0.08), "0 0 1", 3.0),
]
LINK_LENGTHS = {"base": 0.1575, "l1": 0.2025, "l2": 0.2, "l3": 0.22, "l4": 0.2, "l5": 0.2}
LINK_LENGTHS.update({"l6": 0.08, "l7": 0.04})
TIP = {"tip_frame": "l7", "tip_offset": [0.0, 0.0, 0.046]}


def write_arm_package(root: Path, package: str = "test_arm", velocity: bool = True) -> Path:
    """Writes ROOT/PACKAGE/{package.xml, meshes/*.stl, urdf/arm.urdf}; returns the URDF."""
    import trimesh

    pkg = root / package
    (pkg / "meshes").mkdir(parents=True, exist_ok=True)
    (pkg / "urdf").mkdir(exist_ok=True)
    (pkg / "package.xml").write_text(
        f'<?xml version="1.0"?>\n<package format="2"><name>{package}</name>'
        "<version>0.1.0</version><description>test arm</description>"
        '<maintainer email="a@b.c">a</maintainer><license>BSD</license></package>\n'
    )
    links = []
    for name, length in LINK_LENGTHS.items():
        radius = 0.07 if name == "base" else 0.06
        mesh = trimesh.creation.cylinder(radius=radius, height=length, sections=24)
        mesh.apply_translation([0.0, 0.0, 0.5 * length])
        mesh.export(pkg / "meshes" / f"{name}.stl")
        uri = f"package://{package}/meshes/{name}.stl"
        geometry = f'<geometry><mesh filename="{uri}"/></geometry>'
        shapes = f"<visual>{geometry}</visual><collision>{geometry}</collision>"
        links.append(f'<link name="{name}">{shapes}</link>')
    joints = []
    for name, parent, child, xyz, axis, limit in JOINTS:
        vel = ' velocity="1.5"' if velocity else ""
        joints.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="0 0 0"/>'
            f'<axis xyz="{axis}"/><limit effort="0" lower="{-limit}" upper="{limit}"{vel}/>'
            "</joint>"
        )
    urdf = pkg / "urdf" / "arm.urdf"
    urdf.write_text(
        '<?xml version="1.0"?>\n<robot name="test_arm">\n'
        + "\n".join(links + joints)
        + "\n</robot>\n"
    )
    return urdf


def random_q(arm, rng, n: int) -> np.ndarray:
    lo = np.maximum(arm.q_lower, -np.pi)
    hi = np.minimum(arm.q_upper, np.pi)
    return rng.uniform(lo, hi, (n, 7))


def _stl_cylinder(path: Path, radius: float, length: float) -> None:
    import trimesh

    mesh = trimesh.creation.cylinder(radius=radius, height=length, sections=24)
    mesh.apply_translation([0.0, 0.0, 0.5 * length])
    mesh.export(path)


def write_mjcf_arm(root: Path) -> Path:
    """Writes ROOT/mjcf_arm/{arm.xml, meshes/*.stl}, as MuJoCo Menagerie and robosuite
    write an arm: STL meshes under <compiler meshdir>, nested bodies, a zero-mass base
    body, no inertial elements on the links (MJCF infers them from the geoms), no
    velocity limits, motor actuators, a site on the last body. The kinematics are
    write_arm_package's (the tip 46 mm beyond l7's origin, where the site is)."""
    folder = root / "mjcf_arm"
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    assets, names = [], ["base", *[child for _, _, child, *_ in JOINTS]]
    for name in names:
        _stl_cylinder(
            folder / "meshes" / f"{name}.stl", 0.07 if name == "base" else 0.06, LINK_LENGTHS[name]
        )
        assets.append(f'<mesh file="{name}.stl"/>')
    body = '<site name="flange" pos="0 0 0.046" size="0.01"/>'
    for name, _parent, child, xyz, axis, limit in reversed(JOINTS):
        body = (
            f'<body name="{child}" pos="{xyz[0]} {xyz[1]} {xyz[2]}">'
            f'<joint name="{name}" type="hinge" axis="{axis}" range="{-limit} {limit}"/>'
            f'<geom type="mesh" mesh="{child}"/>{body}</body>'
        )
    motors = "".join(f'<motor joint="{j[0]}" gear="1"/>' for j in JOINTS)
    xml = folder / "arm.xml"
    xml.write_text(
        '<mujoco model="mjcf_arm">\n<compiler angle="radian" meshdir="meshes"/>\n'
        f'<asset>{"".join(assets)}</asset>\n<worldbody>\n<body name="base">'
        '<inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>'
        f'<geom type="mesh" mesh="base"/>{body}</body>\n</worldbody>\n'
        f"<actuator>{motors}</actuator>\n</mujoco>\n"
    )
    return xml


MOUNT_QUAT = (0.5, 0.5, 0.5, 0.5)  # w x y z: 120 degrees about (1, 1, 1), the mount's turn


def write_mjcf_frame_arm(root: Path) -> Path:
    """write_mjcf_arm with the flange as MuJoCo exports commonly have it: a body `mount`
    with no joint, no inertial and no geom, only a site, 46 mm beyond l7's origin and
    turned by MOUNT_QUAT (the point a gripper is attached at)."""
    xml = write_mjcf_arm(root)
    mount = (
        f'<body name="mount" pos="0 0 0.046" quat="{" ".join(map(str, MOUNT_QUAT))}">'
        '<site name="mount_site" size="0.01"/></body>'
    )
    site = '<site name="flange" pos="0 0 0.046" size="0.01"/>'
    xml.write_text(xml.read_text().replace(site, mount))
    return xml


def write_gripper_arm(root: Path) -> Path:
    """The shipped srs_arm.sdf with a two-finger gripper on its tip: a palm welded to
    link_7 (STL box), two fingers on revolute joints (STL boxes, no inertial elements) and
    a frame `gripper_tcp` 10 cm beyond the flange. Returns ROOT/gripper_arm/arm.sdf."""
    import trimesh

    from srs_drake.plant.models import model_path

    folder = root / "gripper_arm"
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    trimesh.creation.box([0.09, 0.05, 0.03]).export(folder / "meshes" / "palm.stl")
    finger = trimesh.creation.box([0.015, 0.02, 0.06])
    finger.apply_translation([0.0, 0.0, 0.03])
    finger.export(folder / "meshes" / "finger.stl")
    z = 1.306  # the shipped arm's flange, in the model frame at q = 0

    def link(name, pose, mesh, inertial=""):
        geometry = f"<geometry><mesh><uri>meshes/{mesh}.stl</uri></mesh></geometry>"
        return (
            f'<link name="{name}"><pose>{pose}</pose>{inertial}'
            f'<visual name="{name}_v">{geometry}</visual>'
            f'<collision name="{name}_c">{geometry}</collision></link>'
        )

    palm_inertial = (
        "<inertial><mass>0.4</mass><inertia><ixx>1e-4</ixx><iyy>3e-4</iyy><izz>3e-4</izz>"
        "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>"
    )
    gripper = [
        link("palm", f"0 0 {z + 0.015} 0 0 0", "palm", palm_inertial),
        link("finger_left", f"0.03 0 {z + 0.03} 0 0 0", "finger"),
        link("finger_right", f"-0.03 0 {z + 0.03} 0 0 0", "finger"),
        '<joint name="palm_weld" type="fixed"><parent>link_7</parent><child>palm</child></joint>',
    ]
    for side, sign in (("left", 1), ("right", -1)):
        gripper.append(
            f'<joint name="finger_{side}_joint" type="revolute"><parent>palm</parent>'
            f"<child>finger_{side}</child><axis><xyz>0 {sign} 0</xyz><limit><lower>-0.1"
            "</lower><upper>0.6</upper><effort>5</effort><velocity>1</velocity></limit>"
            "</axis></joint>"
        )
    gripper.append(
        f'<frame name="gripper_tcp" attached_to="palm"><pose relative_to="__model__">'
        f"0 0 {z + 0.1} 0 0 0</pose></frame>"
    )
    text = model_path("srs_arm.sdf").read_text()
    text = text.replace("  </model>", "\n".join(gripper) + "\n  </model>")
    sdf = folder / "arm.sdf"
    sdf.write_text(text)
    return sdf


# What the RVG as the paper defines it does not avoid, since it knows only the obstacle:
# the paper's Exp. 2 (wrist) pushes the tip down through the floor (13 cm on the shipped
# arm), and the two-obstacle scenario takes the hand 6 cm below it. Everything else a
# run may not touch at all.
FLOOR_CONTACT = {"wrist", "two-obstacles"}


def contacts(m) -> set:
    """What a run's arm touched: a subset of {"obstacle", "floor", "self"}."""
    return set(filter(None, m["collided_with"].split(",")))


def assert_only_known_contacts(name: str, m) -> None:
    """The obstacle and the arm's own links untouched; the floor only where known."""
    allowed = {"floor"} if name in FLOOR_CONTACT else set()
    assert contacts(m) <= allowed, (name, m["collided_with"], m["min_floor_clearance_m"])
    assert m["min_clearance_m"] > 0.0, (name, m["min_clearance_m"])


def run_in_processes(runs) -> None:
    """`srs-drake run` once per (scenario file, output folder, names) in runs, each in a
    process of its own, all at once; asserts every one exits 0."""
    import subprocess
    import sys

    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "srs_drake.tools.cli", "run", "--scenarios", str(scenarios)]
            + ["--no-replay", "--out", str(out), *names],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for scenarios, out, names in runs
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=1800)
        assert proc.returncode == 0, err[-2000:]
