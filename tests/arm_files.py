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
