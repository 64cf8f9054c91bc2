"""prepare_arm: an ArmDescription checked once and made readable by Drake (a
PreparedArm), by the steps of plant.arm_description's docstring: the model file found (a
xacro file expanded, an MJCF file prepared: plant.description_formats), its meshes
converted and pointed at absolutely, frame links left alone, massless moving links given
their hulls' inertia, the held joints welded, the limits and the arm's chain checked on a
probe plant, the warnings logged once.
"""

import hashlib
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from srs_drake.plant.arm_description import (
    ArmDescription,
    PreparedArm,
    revolute_chain,
    warn_once,
)
from srs_drake.plant.description_files import (
    atomic_write,
    cache_dir,
    converted_mesh,
    drop_shadowed_materials,
    file_efforts,
    frame_links,
    inertial_mass,
    links,
    moving_links,
    package_map,
    resolve_package_uri,
    set_inertial,
)
from srs_drake.plant.description_formats import (
    expand_xacro,
    inline_mjcf_includes,
    mjcf_bodies,
    mjcf_frame,
    mjcf_joint_efforts,
    mjcf_mesh_folder,
    mjcf_mesh_refs,
    model_format,
    set_mjcf_inertial,
    strip_mjcf,
)
from srs_drake.plant.errors import ModelError
from srs_drake.plant.models import model_path

CONVERTED_MESHES = (".stl", ".dae", ".ply")  # read with trimesh, written as OBJ
DRAKE_MESHES = (".obj", ".vtk", ".gltf")
_PREPARED: dict = {}


def prepare_arm(description: ArmDescription) -> PreparedArm:
    """The description checked once per process (cached on its settings and the file's
    modification time); warnings are logged the first time."""
    description.validate()
    path = _model_file(description)
    key = (str(path), path.stat().st_mtime_ns, description.settings())
    if key not in _PREPARED:
        _PREPARED[key] = _Preparation(description, path).run()
    return _PREPARED[key]


def _model_file(d: ArmDescription) -> Path:
    if d.shipped:
        return model_path(d.model)
    if d.model.startswith("package://"):
        path = resolve_package_uri(d.model, package_map(d.packages, None), "arm.model", d.model)
    else:
        path = Path(d.model)
    if not path.is_file():
        raise ModelError("arm.model", f"{path}: no such model file")
    model_format(path)  # ModelError for a format not read
    return path.resolve()


class _Preparation:
    """The steps of prepare_arm on one file."""

    def __init__(self, d: ArmDescription, path: Path):
        self.d, self.path = d, path
        self.format = model_format(path)
        self.urdf = self.format in ("urdf", "xacro")
        self.mjcf = self.format == "mjcf"
        self.packages = package_map(d.packages, path)
        self.mesh_folder = path.parent
        self.sites, self.mjcf_efforts = {}, {}

    def _read(self):
        """The file's XML root: a xacro file expanded, an MJCF file prepared."""
        ET.register_namespace("drake", "http://drake.mit.edu")  # keep Drake's prefix
        try:
            if self.format == "xacro":
                text = expand_xacro(
                    self.path, self.d.xacro_args, self.packages, self._find, cache_dir()
                )
                return ET.fromstring(text)
            root = ET.parse(self.path).getroot()
        except (ET.ParseError, OSError) as e:
            raise ModelError("arm.model", f"{self.path}: not readable XML ({e})") from None
        if self.mjcf:
            inline_mjcf_includes(root, self.path.parent)
            self.mesh_folder = mjcf_mesh_folder(root, self.path.parent)
            self.mjcf_efforts = mjcf_joint_efforts(root)
            self.sites = strip_mjcf(root)
        return root

    def _drop_held_mimics(self, root) -> bool:
        """Removes a held URDF joint's <mimic> (the coupler constraint Drake would add
        must not outlive the joint). True if any was removed."""
        removed = False
        for joint in root.iter("joint") if self.urdf else ():
            mimic = joint.find("mimic")
            if mimic is not None and joint.get("name") in self.d.hold_joints:
                joint.remove(mimic)
                removed = True
        return removed

    def _find(self, name: str) -> str:
        """The folder of a package xacro's $(find) names that the map does not hold."""
        path = resolve_package_uri(f"package://{name}/", self.packages, "arm.packages", self.path)
        return str(path)

    def run(self) -> PreparedArm:
        root = self._read()
        changed = self._rewrite_meshes(root) or self.format in ("xacro", "mjcf")
        changed |= self._drop_held_mimics(root)
        prepared = self._prepared(str(self.path), root)
        if self.mjcf:
            changed |= self._drop_massless_welded(root)
        if changed:
            prepared = self._write(root, prepared)
        massless, base = self._massless_links(root)
        if massless and self.d.inertia == "from_file":
            raise ModelError(
                "arm.inertia",
                f"{self.path}: links without mass: {', '.join(massless)} "
                "(inertia: estimate fills them in from the collision geometry)",
            )
        if massless or base:  # the base's is never used (welded), but Drake warns of it
            self._estimate_inertia(root, prepared, massless + base)
            prepared = self._write(root, prepared)
        if massless:
            warn_once(
                f"{self.path.name}: no mass in links {', '.join(massless)}: inertia estimated "
                f"from their collision geometry at {self.d.density:g} kg/m^3",
                str(self.path),
            )
        self._check_limits(prepared)
        return prepared

    def _prepared(self, file: str, root) -> PreparedArm:
        d = self.d
        return PreparedArm(
            source=str(self.path),
            file=file,
            packages=tuple(
                (n, self.packages.GetPath(n))
                for n in self.packages.GetPackageNames()
                if n != "srs_drake"
            ),
            tip_frame=d.tip_frame,
            tip_offset=tuple(float(x) for x in d.tip_offset),
            base_frame=d.base_frame,
            base_pose=tuple(float(x) for x in d.base_pose),
            velocity_limits=tuple(float(x) for x in d.velocity_limits),
            acceleration_limits=tuple(float(x) for x in d.acceleration_limits),
            efforts=tuple(
                (self.mjcf_efforts if self.mjcf else file_efforts(root, self.urdf)).items()
            ),
            srs_tolerance=float(d.srs_tolerance),
            hold_joints=tuple((k, float(v)) for k, v in d.hold_joints.items()),
            sites=tuple(self.sites.items()),
        )

    # ------------------------------------------------------------------ meshes
    def _mesh_refs(self, root):
        """(element, attribute or None, uri) of every mesh reference."""
        if self.urdf:
            return [(m, "filename", m.get("filename", "")) for m in root.iter("mesh")]
        if self.mjcf:
            return mjcf_mesh_refs(root)
        return [(u, None, (u.text or "").strip()) for m in root.iter("mesh") for u in m.iter("uri")]

    def _rewrite_meshes(self, root) -> bool:
        """Points every mesh reference at an absolute file (converted ones at the cache).
        True if anything had to change for Drake to read the file."""
        changed = False
        for element, attribute, uri in self._mesh_refs(root):
            mesh = self._resolve(uri)
            suffix = mesh.suffix.lower()
            if suffix in CONVERTED_MESHES:
                mesh, changed = converted_mesh(mesh), True
            elif suffix not in DRAKE_MESHES:
                raise ModelError(
                    "arm.model",
                    f"{self.path}: mesh '{uri}' has an unsupported format '{suffix}' "
                    f"(supported: {', '.join(DRAKE_MESHES + CONVERTED_MESHES)})",
                )
            new = str(mesh) if self.mjcf else f"file://{mesh}"
            if attribute:
                element.set(attribute, new)
            else:
                element.text = new
        if self.urdf:
            changed |= drop_shadowed_materials(root)
        return changed

    def _resolve(self, uri: str) -> Path:
        if uri.startswith("package://"):
            path = resolve_package_uri(uri, self.packages, "arm.packages", self.path)
        elif uri.startswith("file://"):
            path = Path(uri[len("file://") :])
        elif "://" in uri:
            raise ModelError("arm.model", f"{self.path}: mesh '{uri}': unsupported URI scheme")
        else:
            path = Path(uri) if Path(uri).is_absolute() else self.mesh_folder / uri
        if not path.is_file():
            raise ModelError("arm.model", f"{self.path}: mesh '{uri}' not found ({path})")
        return path.resolve()

    def _write(self, root, prepared: PreparedArm) -> PreparedArm:
        """The rewritten description in the cache, named by its content."""
        text = ET.tostring(root, encoding="unicode")
        digest = hashlib.sha256(text.encode()).hexdigest()[:20]
        name = self.path.name
        if self.format == "xacro":
            name = name[: -len(".xacro")].removesuffix(".urdf") + ".urdf"
        out = cache_dir() / "models" / digest / name
        if not out.is_file():
            atomic_write(out, text.encode())
        return _replace(prepared, file=str(out))

    # ------------------------------------------------------------------ inertia
    def _probe(self, prepared: PreparedArm):
        """(plant, scene_graph, instance) of the description, finalized."""
        from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
        from pydrake.systems.framework import DiagramBuilder

        plant, scene_graph = AddMultibodyPlant(
            MultibodyPlantConfig(time_step=0.0), DiagramBuilder()
        )
        instance = prepared.add_to(plant)
        try:
            plant.Finalize()
        except Exception as e:  # noqa: BLE001
            raise ModelError("arm.model", f"{self.path}: {e}") from None
        return plant, scene_graph, instance

    def _massless_links(self, root) -> tuple[list[str], list[str]]:
        """(moving, base): links with no inertial element or zero mass, split into those
        a joint moves and those of the base (the root and what is fixed to it); frames
        (no mass, no geometry, welded: description_files.frame_links) are neither."""
        if self.mjcf:
            return self._massless_bodies(root)
        moving = moving_links(root, self.urdf)
        frames = frame_links(root, self.urdf)
        out = ([], [])
        for link in links(root, self.urdf):
            name = link.get("name")
            if name == "world" or name in frames:  # Drake's world body; frames
                continue
            inertial = link.find("inertial")
            if inertial is None or not inertial_mass(inertial, self.urdf) > 0.0:
                out[0 if name in moving else 1].append(name)
        return out

    def _massless_bodies(self, root) -> tuple[list[str], list[str]]:
        """_massless_links of an MJCF file: a body without an inertial element gets its
        geoms' mass from Drake's parser (MJCF's inertia from geometry); only a moving
        body with neither, or with mass 0, has none. A frame body (mjcf_frame) is none of
        them: welded and massless, as a URDF frame link is."""
        out = []
        for body, own, moved in mjcf_bodies(root):
            if mjcf_frame(body):
                continue
            inertial = body.find("inertial")
            if inertial is not None:
                massless = not _float(inertial.get("mass")) > 0.0
            else:
                massless = body.find("geom") is None
            if massless and (own or moved):
                out.append(body.get("name", ""))
        return out, []

    def _drop_massless_welded(self, root) -> bool:
        """Removes the zero-mass inertial of every body no joint moves (a base or a mount)
        and of every frame body (mjcf_frame), on which Drake's MuJoCo parser would abort.
        True if any was removed."""
        removed = False
        for body, own, moved in mjcf_bodies(root):
            inertial = body.find("inertial")
            if (not (own or moved) or mjcf_frame(body)) and inertial is not None:
                if not _float(inertial.get("mass")) > 0.0:
                    body.remove(inertial)
                    removed = True
        return removed

    def _set_inertial(self, link, m, c, I) -> None:
        if self.mjcf:
            set_mjcf_inertial(link, m, c, I)
        else:
            set_inertial(link, m, c, I, self.urdf)

    def _by_name(self, root) -> dict:
        if self.mjcf:
            return {body.get("name", ""): body for body, _, _ in mjcf_bodies(root)}
        return {link.get("name"): link for link in links(root, self.urdf)}

    def _estimate_inertia(self, root, prepared: PreparedArm, names) -> None:
        by_name = self._by_name(root)
        for name in names:  # a placeholder while the geometry is read (Drake warns of 0)
            self._set_inertial(by_name[name], 1.0, np.zeros(3), 1e-3 * np.eye(3))
        plant, scene_graph, instance = self._probe(self._write(root, prepared))
        inspector = scene_graph.model_inspector()
        for name in names:
            body = plant.GetBodyByName(name, instance)
            frame = plant.GetBodyFrameIdOrThrow(body.index())
            geometries = _geometries_for_mass(inspector, frame)
            if not geometries:
                raise ModelError(
                    "arm.inertia",
                    f"{self.path}: link '{name}' has no mass and no geometry to estimate it from",
                )
            m, c, I_c = _hull_inertia(inspector, geometries, self.d.density)
            self._set_inertial(by_name[name], m, c, I_c)

    def _check_limits(self, prepared: PreparedArm) -> None:
        plant, _, instance = self._probe(prepared)
        tip = plant.GetFrameByName(prepared.tip_frame_name, instance)
        try:
            chain = revolute_chain(plant, tip)
        except ValueError as e:
            raise ModelError("arm.tip_frame", f"{self.path}: {e}") from None
        arm = {j.index() for j in chain}
        extra = [
            plant.get_joint(j).name()
            for j in plant.GetJointIndices(instance)
            if plant.get_joint(j).num_positions() > 0 and j not in arm
        ]
        if extra:
            raise ModelError(
                "arm.hold_joints",
                f"{self.path}: joints besides the arm's seven: {', '.join(extra)} (a "
                "gripper?); lock each at a position in arm.hold_joints",
            )
        if prepared.hold_joints:
            held = ", ".join(f"{n} = {v:g}" for n, v in prepared.hold_joints)
            warn_once(
                f"{self.path.name}: joints held fixed (arm.hold_joints): {held}", str(self.path)
            )
        if not np.array_equal(plant.MakeActuationMatrix(), np.eye(7)):
            raise ModelError(
                "arm.model", f"{self.path}: the actuators are not in the order of the joints"
            )
        if not prepared.velocity_limits:
            missing = [j.name() for j in chain if not math.isfinite(j.velocity_upper_limits()[0])]
            if missing:
                raise ModelError(
                    "arm.velocity_limits",
                    f"{self.path}: no velocity limits on joints {', '.join(missing)}; give "
                    "all seven in arm.velocity_limits (rad/s)",
                )
        if not prepared.acceleration_limits:
            missing = [
                j.name() for j in chain if not math.isfinite(j.acceleration_upper_limits()[0])
            ]
            if missing:
                warn_once(
                    f"{self.path.name}: no acceleration limits on joints {', '.join(missing)}: "
                    "their commanded accelerations are not bounded (arm.acceleration_limits "
                    "gives them, rad/s^2)",
                    str(self.path),
                )
        efforts = dict(prepared.efforts)
        unlimited = [
            j.name()
            for j in chain
            if not (0.0 < efforts.get(j.name(), _actuator_limit(plant, j)) < math.inf)
        ]
        if unlimited:
            warn_once(
                f"{self.path.name}: no effort limits on joints {', '.join(unlimited)}: the "
                "controller does not saturate them",
                str(self.path),
            )


def _float(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return 0.0


def _replace(prepared: PreparedArm, **changes) -> PreparedArm:
    from dataclasses import replace

    return replace(prepared, **changes)


def _actuator_limit(plant, joint) -> float:
    for a in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(a)
        if actuator.joint().index() == joint.index():
            return actuator.effort_limit()
    return math.inf


def _geometries_for_mass(inspector, frame):
    """The frame's collision geometries, else its visual ones."""
    from pydrake.geometry import Role

    for role in (Role.kProximity, Role.kIllustration):
        ids = inspector.GetGeometries(frame, role)
        if ids:
            return ids
    return []


def _hull_inertia(inspector, geometries, density: float):
    """(mass, centre of mass, inertia about it) of the shapes (meshes as their convex
    hulls), in the body frame."""
    from pydrake.geometry import Convex, Mesh
    from pydrake.multibody.tree import CalcSpatialInertia

    m_total, first, I_o = 0.0, np.zeros(3), np.zeros((3, 3))
    for g in geometries:
        shape = inspector.GetShape(g)
        if isinstance(shape, Mesh):
            shape = Convex(shape.source(), shape.scale3())
        M = CalcSpatialInertia(shape, density)
        X_BG = inspector.GetPoseInFrame(g)
        M_B = M.ReExpress(X_BG.rotation()).Shift(-X_BG.translation())
        m_total += M_B.get_mass()
        first += M_B.get_mass() * M_B.get_com()
        I_o += M_B.CalcRotationalInertia().CopyToFullMatrix3()
    c = first / m_total
    I_c = I_o - m_total * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return m_total, c, I_c
