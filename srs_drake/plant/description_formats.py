"""The description formats beside URDF and SDF, turned into what the URDF/SDF preparation
reads, and the helpers that differ by format.

- xacro (`.xacro`, `.urdf.xacro`): expanded to URDF by xacrodoc (the xacro processor,
  usable without a ROS install). `$(find PKG)` resolves through the same package map as
  package:// (arm.packages, package.xml files above the model file, installed Python
  packages); `arm.xacro_args` are the `<xacro:arg>` values. The expanded URDF is kept in
  the cache (cache_dir()/xacro), found again through a manifest named by the main file's
  bytes, the arguments and the package folders, and reused while every file the expansion
  read (the main file and each include) still has the bytes it had.
- MJCF (`.xml` whose root is `<mujoco>`), read by Drake's MuJoCo parser after preparation:
  `<include>` files inlined (the prepared copy lives in the cache), mesh files resolved
  through `<compiler meshdir/assetdir>` and given explicit names (a mesh's default name is
  its file's stem, which conversion to OBJ would change), `<site>` elements removed (Drake
  ignores them with a warning each) after noting the body each is on, and the
  `<actuator>`, `<sensor>`, `<tendon>`, `<equality>`, `<contact>` and `<keyframe>` sections
  removed: the arm's actuators are added by the preparation like a URDF's, and the rest
  has no meaning for this controller. MJCF has no velocity limits; they must come from
  `arm.velocity_limits`.

A body or link is a *frame* when it has no mass (no inertial element, or one of mass 0)
and no geometry and hangs on a fixed joint (an MJCF body: has no joint of its own), or is
the root: a massless body welded to another, which Drake accepts. It needs no inertia
estimate and can be the arm's tip, as ROS-Industrial's tool0 or the mount body MuJoCo
exports hang a gripper on.
"""

from __future__ import annotations

import hashlib
import json
import xml.etree.ElementTree as ET
from pathlib import Path

from srs_drake.plant.errors import ModelError

MJCF_DROPPED = ("actuator", "sensor", "tendon", "equality", "contact", "keyframe")


def model_format(path: Path) -> str:
    """'urdf', 'sdf', 'xacro' or 'mjcf' by the file's name (and an .xml file's root
    element); ModelError for anything else."""
    name = path.name.lower()
    if name.endswith(".xacro"):
        return "xacro"
    suffix = path.suffix.lower()
    if suffix in (".urdf", ".sdf"):
        return suffix[1:]
    if suffix == ".xml":
        try:
            tag = next(ET.iterparse(path, events=("start",)))[1].tag
        except (ET.ParseError, OSError, StopIteration) as e:
            raise ModelError("arm.model", f"{path}: not readable XML ({e})") from None
        formats = {"mujoco": "mjcf", "robot": "urdf", "sdf": "sdf"}
        if tag in formats:
            return formats[tag]
        raise ModelError(
            "arm.model", f"{path}: an .xml model must be MJCF (<mujoco>), found <{tag}>"
        )
    raise ModelError(
        "arm.model", f"{path}: must be a .urdf, .sdf, .xacro (.urdf.xacro) or MJCF .xml file"
    )


# ---------------------------------------------------------------------- xacro


def expand_xacro(path: Path, args: dict, packages, find_package, cache: Path) -> str:
    """The URDF text of a xacro file. `packages` is a PackageMap, `find_package(name)` the
    folder of a package not in it (ModelError if unknown)."""
    folders = {n: packages.GetPath(n) for n in packages.GetPackageNames()}
    key = _digest([path.read_bytes(), json.dumps([sorted(args.items()), sorted(folders.items())])])
    manifest = cache / "xacro" / f"{key}.json"
    hit = _cached_expansion(manifest)
    if hit is not None:
        return hit
    text, read = _run_xacro(path, args, lambda name: folders.get(name) or find_package(name))
    out = cache / "xacro" / key / (path.name[: -len(".xacro")].removesuffix(".urdf") + ".urdf")
    _write(out, text.encode())
    files = {str(f): _digest([Path(f).read_bytes()]) for f in [path, *read]}
    _write(manifest, json.dumps({"urdf": str(out), "files": files}).encode())
    return text


def _cached_expansion(manifest: Path) -> str | None:
    try:
        entry = json.loads(manifest.read_text())
        for f, digest in entry["files"].items():
            if _digest([Path(f).read_bytes()]) != digest:
                return None
        return Path(entry["urdf"]).read_text()
    except (OSError, ValueError, KeyError):
        return None


def _run_xacro(path: Path, args: dict, find) -> tuple[str, list]:
    """(URDF text, files the expansion read besides `path`)."""
    import xacro
    from xacro import substitution_args
    from xacrodoc import XacroDoc

    original = substitution_args._eval_find
    substitution_args._eval_find = find
    del xacro.all_includes[:]
    try:
        doc = XacroDoc.from_file(
            str(path), walk_up=False, resolve_packages=False, subargs=dict(args)
        )
        text = doc.to_urdf_string(pretty=False)
    except ModelError:
        raise
    except Exception as e:  # noqa: BLE001 (xacro raises many types)
        message = " ".join(str(e).split())
        if "substitution argument" in message or "ArgException" in type(e).__name__:
            raise ModelError("arm.xacro_args", f"{path}: {message}") from None
        raise ModelError("arm.model", f"{path}: xacro cannot expand it ({message})") from None
    finally:
        substitution_args._eval_find = original
    read = [str(Path(f).resolve()) for f in xacro.all_includes]
    return text, read


def _digest(parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else str(p).encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def _write(out: Path, data: bytes) -> None:
    from srs_drake.plant.description_files import atomic_write

    atomic_write(out, data)


# ---------------------------------------------------------------------- MJCF


def inline_mjcf_includes(root, folder: Path, depth: int = 0) -> None:
    """Replaces every <include file=.../> by the children of the file's root."""
    for parent in list(root.iter()):
        for k, child in reversed(list(enumerate(parent))):
            if child.tag != "include":
                continue
            file = folder / child.get("file", "")
            try:
                sub = ET.parse(file).getroot()
            except (ET.ParseError, OSError) as e:
                raise ModelError("arm.model", f"{file}: MJCF include not readable ({e})") from None
            if depth < 8:
                inline_mjcf_includes(sub, file.parent, depth + 1)
            parent.remove(child)
            for j, element in enumerate(list(sub)):
                parent.insert(k + j, element)


def mjcf_mesh_folder(root, folder: Path) -> Path:
    """The folder MJCF mesh file names are relative to (compiler meshdir, else assetdir)."""
    compiler = root.find("compiler")
    sub = ""
    if compiler is not None:
        sub = compiler.get("meshdir") or compiler.get("assetdir") or ""
        for attribute in ("meshdir", "assetdir"):
            compiler.attrib.pop(attribute, None)  # mesh files are made absolute
    return folder / sub


def mjcf_mesh_refs(root):
    """(element, 'file', file) of every asset mesh, each given an explicit name first."""
    refs = []
    for mesh in root.iter("mesh"):
        file = mesh.get("file")
        if file is None:
            continue
        if mesh.get("name") is None:
            mesh.set("name", Path(file).stem)
        refs.append((mesh, "file", file))
    return refs


def strip_mjcf(root) -> dict:
    """Removes sites and the sections of MJCF_DROPPED; returns site name -> (body name,
    the site's position in the body)."""
    sites = {}
    for body in root.iter("body"):
        for site in body.findall("site"):
            sites[site.get("name", "")] = (body.get("name", ""), site.get("pos", "0 0 0"))
            body.remove(site)
    worldbody = root.find("worldbody")
    if worldbody is not None:
        for site in worldbody.findall("site"):
            worldbody.remove(site)
    for tag in MJCF_DROPPED:
        for section in root.findall(tag):
            root.remove(section)
    for default in root.iter("default"):
        for site in default.findall("site"):
            default.remove(site)
    return sites


def mjcf_bodies(root) -> list:
    """(body element, inbound joint moves it, moved through an ancestor) of every body."""
    out = []

    def walk(element, moved):
        for body in element.findall("body"):
            own = any(body.find(tag) is not None for tag in ("joint", "freejoint"))
            out.append((body, own, moved))
            walk(body, moved or own)

    worldbody = root.find("worldbody")
    if worldbody is not None:
        walk(worldbody, False)
    return out


def mjcf_frame(body) -> bool:
    """Whether a body is only a frame of its parent (a gripper's mount point, a flange):
    no joint of its own, no geom, no mass (no inertial, or one of mass 0; its sites
    already stripped). Drake's MuJoCo parser welds it to its parent as a massless body,
    as it takes a URDF frame link, so it needs no inertia estimate and its name is a
    frame the arm's tip or base can be."""
    if any(body.find(tag) is not None for tag in ("joint", "freejoint", "geom")):
        return False
    inertial = body.find("inertial")
    return inertial is None or not _mass(inertial) > 0.0


def _mass(inertial) -> float:
    try:
        return float(inertial.get("mass"))
    except (TypeError, ValueError):
        return 0.0


def mjcf_joint_efforts(root) -> dict:
    """joint name -> the torque bound the file gives (actuatorfrcrange or a motor's
    forcerange), before the actuator section is dropped."""
    import math

    out = {}
    for joint in root.iter("joint"):
        bound = _range_bound(joint.get("actuatorfrcrange"))
        out[joint.get("name")] = bound if bound > 0.0 else math.inf
    for section in root.findall("actuator"):
        for actuator in section:
            bound = _range_bound(actuator.get("forcerange"))
            name = actuator.get("joint")
            if name and bound > 0.0 and not out.get(name, math.inf) < math.inf:
                out[name] = bound
    return out


def _range_bound(text) -> float:
    try:
        lo, hi = (float(x) for x in (text or "").split())
    except ValueError:
        return 0.0
    return max(abs(lo), abs(hi))


def set_mjcf_inertial(body, m: float, c, I) -> None:
    """An <inertial> with full inertia about the centre of mass, as the first child."""
    for old in body.findall("inertial"):
        body.remove(old)
    inertial = ET.Element(
        "inertial",
        pos=" ".join(f"{x:.9g}" for x in c),
        mass=f"{m:.9g}",
        fullinertia=" ".join(
            f"{v:.9g}" for v in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
        ),
    )
    body.insert(0, inertial)
