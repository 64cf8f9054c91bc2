"""The files of an arm description: its XML (URDF or SDF), its package:// URIs, and its
meshes converted for Drake.

STL, COLLADA (.dae) and PLY meshes are read with trimesh and written as OBJ (with face
normals, which Drake's renderer needs) into a cache outside the user's folder:
SRS_DRAKE_CACHE, else $XDG_CACHE_HOME/srs_drake, else ~/.cache/srs_drake, each named by a
hash of the mesh file's bytes (so an edited mesh is converted again and two processes
never write a half file: each writes a temporary file and renames it). Rewritten
descriptions live there too, named by a hash of their text.
"""

import hashlib
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from srs_drake.core import cache_dir
from srs_drake.plant.errors import ModelError


def converted_mesh(path: Path) -> Path:
    """An OBJ copy of a mesh file trimesh reads (STL, DAE, PLY), in the cache, named by the
    hash of its bytes; a scene's parts are joined with their transforms."""
    data = path.read_bytes()
    out = cache_dir() / "meshes" / f"{hashlib.sha256(data).hexdigest()[:24]}.obj"
    if out.is_file():
        return out
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh")
        vertices = np.asarray(mesh.vertices, float)
        faces = np.asarray(mesh.faces, int)
        if faces.size:
            np.asarray(mesh.face_normals)
    except Exception as e:  # noqa: BLE001 (trimesh raises many types)
        raise ModelError("arm.model", f"{path}: mesh cannot be read ({e})") from None
    if faces.size == 0 or not np.all(np.isfinite(vertices)):
        raise ModelError("arm.model", f"{path}: mesh cannot be read (no triangles)")
    normals = np.asarray(mesh.face_normals, float)  # flat shading: one normal a face
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    lines += [f"vn {x:.6g} {y:.6g} {z:.6g}" for x, y, z in normals]
    lines += [
        f"f {a + 1}//{k + 1} {b + 1}//{k + 1} {c + 1}//{k + 1}" for k, (a, b, c) in enumerate(faces)
    ]
    atomic_write(out, ("\n".join(lines) + "\n").encode())
    return out


def atomic_write(out: Path, data: bytes) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, out)


def resolve_package_uri(uri: str, packages, key: str, where) -> Path:
    """The file of a package:// URI: the package from the map, else an installed Python
    package of that name (where pip-installed descriptions live)."""
    import importlib.util

    name, _, rest = uri[len("package://") :].partition("/")
    if not packages.Contains(name):
        spec = importlib.util.find_spec(name) if name.isidentifier() else None
        if spec is None or not spec.submodule_search_locations:
            raise ModelError(
                key,
                f"{where}: package '{name}' of '{uri}' is not known: add it to arm.packages "
                "or put its package.xml in its folder",
            )
        packages.Add(name, str(spec.submodule_search_locations[0]))
    return Path(packages.GetPath(name)) / rest


def package_map(folders: dict, path: Path | None):
    """A PackageMap of arm.packages (name -> folder, or package://PYTHON_PACKAGE/sub/folder
    for a folder inside an installed Python package) and every package.xml beside or above
    the model file at `path`."""
    from pydrake.multibody.parsing import PackageMap

    packages = PackageMap.MakeEmpty()
    for name, folder in folders.items():
        key = f"arm.packages.{name}"
        if folder.startswith("package://"):  # a folder inside an installed package
            folder = str(resolve_package_uri(folder, PackageMap.MakeEmpty(), key, folder))
        if not (Path(folder).is_dir()):
            raise ModelError(key, f"{folder}: no such folder")
        packages.Add(name, str(Path(folder).resolve()))
    for folder in [path.parent, *path.parent.parents] if path is not None else []:
        xml = folder / "package.xml"
        if xml.is_file():
            try:
                name = (ET.parse(xml).getroot().findtext("name") or "").strip()
            except ET.ParseError:
                continue
            if name and not packages.Contains(name):
                packages.Add(name, str(folder))
    return packages


def drop_shadowed_materials(root) -> bool:
    """Removes a URDF visual's material where its OBJ mesh brings its own (Drake ignores
    the URDF's then, with a warning per mesh). True if any was removed."""
    removed = False
    for visual in root.iter("visual"):
        mesh, material = visual.find("geometry/mesh"), visual.find("material")
        if mesh is None or material is None or not mesh.get("filename", "").endswith(".obj"):
            continue
        path = Path(mesh.get("filename")[len("file://") :])
        with open(path, errors="replace") as f:
            own = any(line.startswith("mtllib") for line in f)
        if own:
            visual.remove(material)
            removed = True
    return removed


def links(root, urdf: bool):
    return root.findall("link") if urdf else list(root.iter("link"))


def joint_tree(root, urdf: bool) -> dict:
    """parent link -> [(child link, fixed)] over the file's joints."""
    children = {}
    for joint in root.iter("joint"):
        if urdf:
            parent = joint.find("parent")
            child = joint.find("child")
            parent = parent.get("link") if parent is not None else None
            child = child.get("link") if child is not None else None
        else:
            parent, child = joint.findtext("parent"), joint.findtext("child")
        if parent and child:
            fixed = joint.get("type") == "fixed"
            children.setdefault(parent.strip(), []).append((child.strip(), fixed))
    return children


def moving_links(root, urdf: bool) -> set:
    """Names of the links that a non-fixed joint moves (directly or through others)."""
    children = joint_tree(root, urdf)
    moving, stack = set(), [(p, False) for p in children]
    while stack:
        link, moved = stack.pop()
        for child, fixed in children.get(link, []):
            if (moved or not fixed) and child not in moving:
                moving.add(child)
                stack.append((child, True))
    return moving


def frame_links(root, urdf: bool) -> set:
    """Names of the links that are frames: no geometry, no mass, and no moving joint of
    their own (the root, or hung on a fixed joint), as ROS-Industrial's base, flange and
    tool0. Drake takes them as massless bodies welded to their parents."""
    inbound_fixed = {c: fixed for kids in joint_tree(root, urdf).values() for c, fixed in kids}
    out = set()
    for link in links(root, urdf):
        name = link.get("name")
        geometry = link.find("visual") is not None or link.find("collision") is not None
        inertial = link.find("inertial")
        massless = inertial is None or not inertial_mass(inertial, urdf) > 0.0
        if not geometry and massless and inbound_fixed.get(name, True):
            out.add(name)
    return out


def inertial_mass(inertial, urdf: bool) -> float:
    if inertial is None:
        return 0.0
    mass = inertial.find("mass")
    if mass is None:
        return 0.0 if urdf else 1.0  # SDF's default mass is 1 kg
    try:
        return float(mass.get("value") if urdf else (mass.text or "0"))
    except (TypeError, ValueError):
        return 0.0


def file_efforts(root, urdf: bool) -> dict:
    """joint name -> the effort limit the file gives (inf where it gives 0 or none)."""
    out = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit") if urdf else joint.find("axis/limit")
        text = None
        if limit is not None:
            text = limit.get("effort") if urdf else limit.findtext("effort")
        try:
            effort = float(text) if text is not None else math.inf
        except ValueError:
            effort = math.inf
        out[joint.get("name")] = effort if effort > 0.0 else math.inf
    return out


def set_inertial(link, m: float, c, I, urdf: bool) -> None:
    for old in link.findall("inertial"):
        link.remove(old)
    inertial = ET.SubElement(link, "inertial")
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    values = (I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2])
    if urdf:
        ET.SubElement(inertial, "origin", xyz=" ".join(f"{x:.9g}" for x in c), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{m:.9g}")
        ET.SubElement(inertial, "inertia", {k: f"{v:.9g}" for k, v in zip(names, values)})
    else:
        ET.SubElement(inertial, "pose").text = " ".join(f"{x:.9g}" for x in c) + " 0 0 0"
        ET.SubElement(inertial, "mass").text = f"{m:.9g}"
        inertia = ET.SubElement(inertial, "inertia")
        for k, v in zip(names, values):
            ET.SubElement(inertia, k).text = f"{v:.9g}"
