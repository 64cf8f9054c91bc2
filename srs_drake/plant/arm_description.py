"""A user's arm description, made ready for Drake: a URDF or SDF file, usually from a ROS
package, usually with meshes, often written for kinematics only.

`plant.arm_preparation.prepare_arm(ArmDescription(...))` checks the file once and returns
a PreparedArm that adds the arm to any MultibodyPlant (the simulated one, a controller's,
a probe's):

- package:// URIs resolve through `packages` (name -> folder) and through any package.xml
  beside or above the model file; an unknown package or a missing mesh is refused.
- Meshes: Drake reads OBJ, VTK and glTF itself. STL, COLLADA (.dae) and PLY meshes are
  converted once with trimesh into OBJ files in a cache outside the user's folder
  (SRS_DRAKE_CACHE, else $XDG_CACHE_HOME/srs_drake, else ~/.cache/srs_drake), named by a
  hash of the mesh file's bytes, and the description is rewritten there to point at them.
  Collision meshes are then convex hulls for SceneGraph; the camera renders the visual
  meshes.
- Links without an inertial element, or with zero mass, get the inertia of their collision
  geometry (convex hulls) at `density`, by Drake's CalcSpatialInertia, with one warning
  listing them; `inertia: from_file` refuses such a file instead. The base (the root link
  and what is welded to it) is exempt: it never moves. So are frames (no mass, no
  geometry, welded: a URDF's tool0, an MJCF mount body; plant.description_formats), which
  can be the tip.
- Joint actuators: a URDF without transmissions has none; every joint of the arm gets one
  with the file's effort limit. A limit of 0 or none means the controller does not
  saturate that joint (one warning naming the joints).
- Velocity limits: required (the vOTG and the IK's governor run on them). Missing ones are
  refused naming the joints, unless `velocity_limits` gives all seven.
- The base frame (default: the root link) is welded to the world at `base_pose`
  [x, y, z, roll, pitch, yaw] (m, degrees) unless the file welds the model itself; the
  tip is `tip_frame` moved by `tip_offset` (m, in that frame).

Every problem is a ModelError: one line naming the file and the scenario key.
"""

import logging
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from srs_drake.core.checks import Parameters
from srs_drake.plant.errors import ModelError
from srs_drake.plant.models import add_model_package

__all__ = [
    "TIP_FRAME",
    "ArmDescription",
    "ModelError",
    "PreparedArm",
    "as_description",
    "revolute_chain",
    "warn_once",
    "world_welded_bodies",
]

_log = logging.getLogger("srs_drake")

TIP_FRAME = "srs_drake_tip"  # the frame added when the tip is offset or named otherwise
DEFAULT_DENSITY = 1000.0  # kg/m^3, for inertia estimated from collision hulls


@dataclass
class ArmDescription(Parameters):
    """Where the arm comes from and how to read it (the scenario's `arm` keys)."""

    # A shipped model's name (srs_arm.sdf, srs_arm_elbow_offset.sdf), a path to a .urdf,
    # .sdf, .xacro (.urdf.xacro) or MJCF .xml file (a relative path is relative to the
    # scenario file's folder), or a package:// URI of one.
    model: str = "srs_arm.sdf"
    # package name -> folder, for package:// URIs and xacro's $(find): a folder relative
    # to the scenario file, or package://PYTHON_PACKAGE/sub/folder inside an installed one.
    packages: dict[str, str] = field(default_factory=dict)
    # xacro argument name -> value (the <xacro:arg> values of a .xacro model).
    xacro_args: dict[str, str] = field(default_factory=dict)
    # Joints besides the arm's seven (a gripper's), each locked at a value (rad or m).
    hold_joints: dict[str, float] = field(default_factory=dict)
    tip_frame: str = "tip"
    tip_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, tip frame
    base_frame: str = ""  # default: the model's root link
    base_pose: list[float] = field(default_factory=lambda: [0.0] * 6)  # m and degrees (rpy)
    inertia: str = "estimate"  # or "from_file": refuse links without mass
    density: float = DEFAULT_DENSITY  # kg/m^3, for estimated inertia
    velocity_limits: list[float] = field(default_factory=list)  # rad/s, all 7 when given
    # rad/s^2, all 7 when given: the joint acceleration budget every method's command obeys
    # (else the file's drake:acceleration limits; without either, unbounded, with a warning).
    acceleration_limits: list[float] = field(default_factory=list)
    # Offsets between axes that should meet (m) accepted as S-R-S, with a warning.
    srs_tolerance: float = 1e-3

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""
        self.require(len(self.tip_offset) == 3, "tip_offset", "needs 3 numbers [x, y, z]")
        self.require(
            len(self.base_pose) == 6, "base_pose", "needs 6 numbers [x, y, z, roll, pitch, yaw]"
        )
        self.require(
            self.inertia in ("estimate", "from_file"),
            "inertia",
            f"must be 'estimate' or 'from_file', got {self.inertia!r}",
        )
        self.require(self.density > 0.0, "density", "must be > 0")
        ok = not self.velocity_limits or (
            len(self.velocity_limits) == 7 and all(v > 0.0 for v in self.velocity_limits)
        )
        self.require(ok, "velocity_limits", "must be 7 numbers > 0 (rad/s) when given")
        ok = not self.acceleration_limits or (
            len(self.acceleration_limits) == 7
            and all(math.isfinite(a) and a > 0.0 for a in self.acceleration_limits)
        )
        self.require(ok, "acceleration_limits", "must be 7 finite numbers > 0 (rad/s^2) when given")
        self.require(self.srs_tolerance > 0.0, "srs_tolerance", "must be > 0")
        self.require(
            all(isinstance(k, str) and isinstance(v, str) for k, v in self.packages.items()),
            "packages",
            "must map package names to folders",
        )
        self.require(
            all(isinstance(k, str) and isinstance(v, str) for k, v in self.xacro_args.items()),
            "xacro_args",
            "must map xacro argument names to strings",
        )
        for name, value in self.hold_joints.items():
            self.require(
                isinstance(value, (int, float)) and math.isfinite(value),
                f"hold_joints.{name}",
                f"must be a finite joint position, got {value!r}",
            )

    @property
    def shipped(self) -> bool:
        """Whether `model` is the bare name of a shipped model."""
        from srs_drake.plant.models import models_dir

        name = str(self.model)
        return Path(name).name == name and (models_dir() / name).is_file()

    def settings(self) -> tuple:
        """The description's own fields (a subclass's extra ones left out)."""
        return tuple((f.name, repr(getattr(self, f.name))) for f in fields(ArmDescription))


@dataclass(frozen=True)
class PreparedArm:
    """An arm description checked and made readable by Drake; add_to(plant) adds it."""

    source: str  # the user's file
    file: str  # the file Drake parses (the source, or its rewritten copy in the cache)
    packages: tuple  # (name, folder) pairs
    tip_frame: str
    tip_offset: tuple
    base_frame: str
    base_pose: tuple
    velocity_limits: tuple  # () or 7 rad/s
    acceleration_limits: tuple  # () or 7 rad/s^2
    efforts: tuple  # (joint name, effort limit from the file or inf)
    srs_tolerance: float
    hold_joints: tuple = ()  # (joint name, position) of the joints locked in place
    sites: tuple = ()  # MJCF: (site, (body, position)) of the sites Drake does not read

    @property
    def tip_frame_name(self) -> str:
        """The frame the arm's tip is (TIP_FRAME when tip_frame is moved or renamed)."""
        moved = any(x != 0.0 for x in self.tip_offset)
        return TIP_FRAME if moved or self.tip_frame != "tip" else "tip"

    def add_to(self, plant):
        """Parses the arm into a plant (before Finalize): welds its base, adds the tip
        frame, actuators and velocity limits. Returns the model instance."""
        from pydrake.multibody.parsing import Parser

        parser = Parser(plant)
        add_model_package(parser)
        for name, folder in self.packages:
            if not parser.package_map().Contains(name):
                parser.package_map().Add(name, folder)
        try:
            instances = parser.AddModels(self.file)
        except Exception as e:  # noqa: BLE001 (Drake's parse errors are RuntimeErrors)
            raise ModelError("arm.model", f"{self.source}: {e}") from None
        if len(instances) != 1:
            raise ModelError(
                "arm.model", f"{self.source}: expected one model, found {len(instances)}"
            )
        (instance,) = instances
        self._hold(plant, instance)
        self._weld_base(plant, instance)
        tip = self._tip_frame(plant, instance)
        try:
            chain = revolute_chain(plant, tip, check_weld=False)
        except ValueError as e:
            raise ModelError("arm.model", f"{self.source}: {e}") from None
        self._actuate(plant, chain)
        if self.velocity_limits:
            for j, v in zip(chain, self.velocity_limits):
                j.set_velocity_limits([-v], [v])
        for j, a in zip(chain, self.acceleration_limits):
            j.set_acceleration_limits([-a], [a])
        return instance

    def _frame(self, plant, instance, name: str, key: str):
        if plant.HasFrameNamed(name, instance):
            return plant.GetFrameByName(name, instance)
        sites = dict(self.sites)
        if name in sites:
            body, pos = sites[name]
            raise ModelError(
                key,
                f"{self.source}: {name!r} is an MJCF site, and Drake does not read sites; "
                f"name the body it is on ({body!r}) and the site's position there in "
                f"arm.tip_offset ([{', '.join(pos.split())}])",
            )
        names = sorted(
            plant.get_frame(f).name()
            for f in plant.GetFrameIndices(instance)
            if not plant.get_frame(f).name().startswith("__")
        )
        raise ModelError(key, f"{self.source}: no frame named {name!r}; it has {', '.join(names)}")

    def _hold(self, plant, instance) -> None:
        """Replaces each held joint by a weld at its position (its actuator removed)."""
        for name, value in self.hold_joints:
            key = f"arm.hold_joints.{name}"
            if not plant.HasJointNamed(name, instance):
                names = sorted(
                    plant.get_joint(j).name()
                    for j in plant.GetJointIndices(instance)
                    if plant.get_joint(j).num_positions() > 0
                )
                raise ModelError(
                    key, f"{self.source}: no joint named {name!r}; it has {', '.join(names)}"
                )
            joint = plant.GetJointByName(name, instance)
            lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
            if not lo - 1e-12 <= value <= hi + 1e-12:
                raise ModelError(
                    key, f"{self.source}: {value:g} is outside the joint's limits [{lo:g}, {hi:g}]"
                )
            X_FM = _joint_pose(joint, value, key, self.source)
            for a in plant.GetJointActuatorIndices():
                if plant.get_joint_actuator(a).joint().index() == joint.index():
                    plant.RemoveJointActuator(plant.get_joint_actuator(a))
            F, M = joint.frame_on_parent(), joint.frame_on_child()
            try:
                plant.RemoveJoint(joint)
            except Exception as e:  # noqa: BLE001 (a joint a constraint couples)
                raise ModelError(key, f"{self.source}: cannot hold {name!r} ({e})") from None
            plant.WeldFrames(F, M, X_FM)

    def _weld_base(self, plant, instance) -> None:
        world = plant.world_body()
        joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
        if any(j.parent_body().index() == world.index() for j in joints):
            if self.base_frame or any(x != 0.0 for x in self.base_pose):
                raise ModelError(
                    "arm.base_pose", f"{self.source}: the file welds the arm to the world itself"
                )
            return
        if self.base_frame:
            base = self._frame(plant, instance, self.base_frame, "arm.base_frame")
        else:
            children = {j.child_body().index() for j in joints}
            roots = [b for b in plant.GetBodyIndices(instance) if b not in children]
            if len(roots) != 1:
                raise ModelError(
                    "arm.base_frame",
                    f"{self.source}: several root links; name one in arm.base_frame",
                )
            base = plant.get_body(roots[0]).body_frame()
        plant.WeldFrames(world.body_frame(), base, _pose(self.base_pose))

    def _tip_frame(self, plant, instance):
        from pydrake.math import RigidTransform
        from pydrake.multibody.tree import FixedOffsetFrame

        frame = self._frame(plant, instance, self.tip_frame, "arm.tip_frame")
        if self.tip_frame_name == TIP_FRAME:
            offset = RigidTransform(np.asarray(self.tip_offset, float))
            frame = plant.AddFrame(FixedOffsetFrame(TIP_FRAME, frame, offset))
        return frame

    def _actuate(self, plant, chain) -> None:
        """An actuator on every arm joint; effort limits from the file, inf where none."""
        efforts = dict(self.efforts)
        actuated = {
            plant.get_joint_actuator(a).joint().index(): plant.get_joint_actuator(a)
            for a in plant.GetJointActuatorIndices()
        }
        for j in chain:
            actuator = actuated.get(j.index())
            if actuator is None:
                plant.AddJointActuator(f"{j.name()}_actuator", j, efforts.get(j.name(), math.inf))
            elif not actuator.effort_limit() > 0.0:
                actuator.set_effort_limit(math.inf)


_WARNED: set = set()


def warn_once(message: str, source: str = "") -> None:
    """Logs a warning line once per process and model file (`source`)."""
    if (source, message) not in _WARNED:
        _WARNED.add((source, message))
        _log.warning("%s", message)


def as_description(model) -> ArmDescription:
    """An ArmDescription of a shipped model's name, a path, or a description."""
    if isinstance(model, ArmDescription):
        return model
    return ArmDescription(model=str(model))


# ---------------------------------------------------------------------- helpers


def _pose(xyz_rpy_deg):
    from pydrake.math import RigidTransform, RollPitchYaw

    x = [float(v) for v in xyz_rpy_deg]
    return RigidTransform(RollPitchYaw(np.radians(x[3:])), x[:3])


def _joint_pose(joint, value: float, key: str, source: str):
    """X_FM of a one-degree-of-freedom joint at `value`."""
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint

    if isinstance(joint, RevoluteJoint):
        axis = np.asarray(joint.revolute_axis(), float)
        return RigidTransform(RotationMatrix(AngleAxis(float(value), axis)), np.zeros(3))
    if isinstance(joint, PrismaticJoint):
        return RigidTransform(float(value) * np.asarray(joint.translation_axis(), float))
    raise ModelError(
        key,
        f"{source}: '{joint.name()}' is a {joint.type_name()} joint; only revolute and "
        "prismatic joints can be held",
    )


def world_welded_bodies(plant):
    return [b.index() for b in plant.GetBodiesWeldedTo(plant.world_body())]


def revolute_chain(plant, tip_frame, check_weld: bool = True) -> list:
    """The seven revolute joints from the base to the tip, base first (welds skipped).
    ValueError naming what is wrong if there are not seven, or (check_weld, finalized
    plant) the base is not welded to the world."""
    from pydrake.multibody.tree import RevoluteJoint, WeldJoint

    inbound = {}  # the inbound joint of each body
    for ji in plant.GetJointIndices():
        j = plant.get_joint(ji)
        inbound[j.child_body().index()] = j
    chain = []
    body = tip_frame.body()
    world = plant.world_body().index()
    while body.index() != world:
        j = inbound.get(body.index())
        if j is None:
            break
        if isinstance(j, RevoluteJoint):
            chain.append(j)
        elif not isinstance(j, WeldJoint):
            if len(chain) >= 7:
                break  # below the arm's base (e.g. a rail); the weld check reports it
            raise ValueError(
                f"joint '{j.name()}' is a {j.type_name()} joint; an S-R-S arm has only "
                "revolute joints (and welds) between its base and tip"
            )
        body = j.parent_body()
    chain.reverse()
    if len(chain) != 7:
        raise ValueError(
            f"an S-R-S arm has 7 revolute joints between base and tip; found {len(chain)}"
            + (f" ({', '.join(j.name() for j in chain)})" if chain else "")
        )
    if check_weld:
        base_body = chain[0].parent_body()
        if base_body.index() not in world_welded_bodies(plant):
            raise ValueError(f"the arm's base body '{base_body.name()}' is not welded to the world")
    return chain
