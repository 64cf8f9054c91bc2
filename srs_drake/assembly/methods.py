"""The methods: one registry, read by the scenario loader, the diagram, the real-arm
processes, the campaign reports and the oracle.

A method is what reacts to the perceived obstacle. Each entry says:
  front_end  what perception it gets: "none" (no camera at all), "paper" (the paper's
             extractor), "shared" (the shared front end's near self-filter, no memory),
             "tracked" (the shared front end with the tracker's memory and velocities);
  command    "pose": the method sets the pose target of the command stream (vOTG + IK);
             "joint": the method's system commands the joint controller itself
             (desired_state, desired_acceleration, pose_command outputs);
  reaction   the function that adds the method's system to a DiagramAssembly and wires
             its inputs (obstacle ports, arm state, task pose, pose command), returning
             it; None: the command stream follows the task;
  speed_scale  ProximitySpeedScale between the IK's governor and the vOTG (stop-only);
  realtime   whether `srs-drake control` runs it on a real arm;
  tunes      the scenario sections its tuning may set (method_settings are checked
             against them);
  own_section  a scenario section no other method reads (left out of the fingerprint of
             a campaign that does not run the method).
Adding a method is one `register(Method(...))` with its reaction function, plus its
system; tests/test_methods.py does so with a toy method in the test alone.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable
from dataclasses import dataclass

FRONT_ENDS = ("none", "paper", "shared", "tracked")
COMMANDS = ("pose", "joint")


@dataclass(frozen=True)
class Method:
    name: str
    label: str  # for tables and figures
    summary: str  # one line: what it does
    front_end: str = "paper"
    command: str = "pose"
    reaction: Callable | None = None
    speed_scale: bool = False
    realtime: bool = True
    tunes: tuple[str, ...] = ()
    # The paper's RVG as the method runs it: RvgParams fields replaced (trigger, modes),
    # and which of rvg_plus's fixes it switches on ("all", one fix's name, or None).
    rvg_changes: tuple[tuple[str, object], ...] = ()
    fixes: str | None = None
    # A scenario section only this method reads: left out of a campaign's fingerprint
    # when the campaign does not run it, so that folders recorded before the section
    # existed stay their campaigns.
    own_section: str | None = None

    def __post_init__(self):
        if self.front_end not in FRONT_ENDS:
            raise ValueError(f"method {self.name}: front_end must be one of {FRONT_ENDS}")
        if self.command not in COMMANDS:
            raise ValueError(f"method {self.name}: command must be one of {COMMANDS}")
        if self.command == "joint" and self.reaction is None:
            raise ValueError(f"method {self.name}: a joint command needs a reaction system")

    @property
    def perceives(self) -> bool:
        """Camera, depth sensor and extractor."""
        return self.front_end != "none"

    @property
    def reacts(self) -> bool:
        """A reaction system sets the command stream's pose target."""
        return self.reaction is not None and self.command == "pose"

    @property
    def joint_command(self) -> bool:
        return self.command == "joint"

    @property
    def shared_front_end(self) -> bool:
        return self.front_end in ("shared", "tracked")

    @property
    def tracked(self) -> bool:
        return self.front_end == "tracked"

    def rvg_params(self, s):
        """The scenario's RVG parameters as this method runs them."""
        return dc.replace(s.reaction, **dict(self.rvg_changes)) if self.rvg_changes else s.reaction

    def plus_params(self, s):
        """The RVG fixes this method runs (RvgPlusParams), None for the paper's RVG."""
        if self.fixes is None:
            return None
        return s.rvg_plus if self.fixes == "all" else s.rvg_plus.only(self.fixes)


REGISTRY: dict[str, Method] = {}


def register(method: Method) -> Method:
    """Adds a method (ValueError if the name is taken)."""
    if method.name in REGISTRY:
        raise ValueError(f"a method named {method.name!r} exists")
    REGISTRY[method.name] = method
    return method


def unregister(name: str) -> None:
    """Removes a method (a test's toy method, afterwards)."""
    REGISTRY.pop(name, None)


def method_names() -> tuple[str, ...]:
    return tuple(REGISTRY)


def get_method(name: str) -> Method:
    """The method called name; ValueError naming the known ones."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; known: {', '.join(REGISTRY)}") from None


def label(name: str) -> str:
    """The method's label for tables and figures (the name for an unknown one)."""
    return REGISTRY[name].label if name in REGISTRY else name


# --------------------------------------------------------------- the reaction systems
def add_rvg(a):
    """The ReactionVectorGenerator (the paper's RVG, or with the method's fixes)."""
    from srs_drake.systems.reaction_vector_generator import ReactionVectorGenerator

    m, s, b = a.method_spec, a.s, a.builder
    rvg = a.add(
        "reaction_vector_generator",
        ReactionVectorGenerator(
            a.arm,
            a.q_task,
            m.rvg_params(s),
            s.first_camera().period,
            m.plus_params(s),
            a.geometry.capsule_radii(),
            front_end=s.front_end,
            tracked=m.tracked,
            boxes=s.boxes,
        ),
    )
    a.connect_obstacle(rvg)
    b.Connect(a.state, rvg.GetInputPort("arm_state"))
    b.Connect(a.task.get_output_port(), rvg.GetInputPort("task_pose"))
    b.Connect(a.command, rvg.GetInputPort("pose_command"))
    return rvg


def add_qp(a, obstacle_velocity: bool = False):
    """QpVelocityDamper (NEO's velocity dampers) on the shared front end; it commands the
    joint controller itself."""
    from srs_drake.systems.qp_controller import QpVelocityDamper

    s, b = a.s, a.builder
    qp = a.add(
        "qp_velocity_damper",
        QpVelocityDamper(
            a.arm,
            a.q_task,
            s.qp,
            radii=a.geometry.capsule_radii(),
            num_points=s.reaction.num_points,
            votg=s.votg,
            time_step=s.arm.time_step,
            frame_period=s.first_camera().period,
            obstacle_velocity=obstacle_velocity,
            front_end=s.front_end,
            tracked=a.method_spec.tracked,
            boxes=s.boxes,
        ),
    )
    b.Connect(a.state, qp.GetInputPort("arm_state"))
    b.Connect(a.task.get_output_port(), qp.GetInputPort("task_pose"))
    a.connect_obstacle(qp)
    return qp


def _add_qp_vel(a):
    return add_qp(a, obstacle_velocity=True)


def add_path_barrier(a):
    """PathBarrier (srs-drake's joint-acceleration barrier with the arm-angle plan) on
    the shared, tracked front end; it commands the joint controller itself."""
    from srs_drake.systems.path_barrier import PathBarrier

    s, b = a.s, a.builder
    barrier = a.add(
        "path_barrier",
        PathBarrier(
            a.arm,
            a.q_task,
            s.barrier,
            radii=a.geometry.capsule_radii(),
            num_points=s.reaction.num_points,
            votg=s.votg,
            time_step=s.arm.time_step,
            boxes=s.boxes,
            cameras=[camera.position for camera in s.all_cameras()],
        ),
    )
    b.Connect(a.state, barrier.GetInputPort("arm_state"))
    b.Connect(a.task.get_output_port(), barrier.GetInputPort("task_pose"))
    a.connect_obstacle(barrier)
    return barrier


_RVG_TUNES = ("reaction", "rvg_plus")
for _m in (
    Method(
        "rvg", "RVG (120 ms)", "the paper's RVG every 120 ms", reaction=add_rvg, tunes=_RVG_TUNES
    ),
    Method(
        "rvg-event",
        "RVG, event-triggered",
        "the paper's RVG, updated on each camera frame that moves the obstacle",
        reaction=add_rvg,
        rvg_changes=(("trigger", "event"),),
    ),
    Method(
        "tip-only",
        "tip only",
        "the RVG with Gamma = {tip}: the tip moves away, the arm angle stays",
        reaction=add_rvg,
        rvg_changes=(("modes", ["tip"]),),
    ),
    Method(
        "stop-only",
        "stop-only scaling",
        "no reaction; the vOTG's speed scaled by exp(k (d - d_thr)) near the perceived "
        "obstacle (MoveIt Servo style), never moving away",
        front_end="shared",
        speed_scale=True,
        realtime=False,
        tunes=("stop_only",),
    ),
    Method(
        "none",
        "no avoidance",
        "no avoidance: the arm follows the task and the obstacle moves as scripted",
        front_end="none",
    ),
    Method(
        "qp",
        "QP velocity dampers (NEO)",
        "NEO's velocity dampers: joint velocities from a QP at qp.period, no vOTG or IK",
        front_end="tracked",
        command="joint",
        reaction=add_qp,
        tunes=("qp",),
    ),
    Method(
        "qp-vel",
        "QP dampers + obstacle velocity",
        "qp with the perceived obstacle's velocity in its dampers",
        front_end="tracked",
        command="joint",
        reaction=_add_qp_vel,
        tunes=("qp",),
    ),
    Method(
        "path-barrier",
        "path barrier (ours)",
        "joint accelerations within the budget from a QP whose braking-distance barrier "
        "rows keep each link off the obstacle's predicted path, the floor and the base; "
        "the arm angle planned by the analytic IK",
        front_end="tracked",
        command="joint",
        reaction=add_path_barrier,
        tunes=("barrier",),
        own_section="barrier",
    ),
    Method(
        "rvg-plus",
        "RVG-plus (120 ms)",
        "the RVG with every fix of rvg_plus on the shared, tracked front end",
        front_end="tracked",
        reaction=add_rvg,
        fixes="all",
        tunes=_RVG_TUNES,
    ),
    Method(
        "rvg-plus-event",
        "RVG-plus, event-triggered",
        "rvg-plus updated on each camera frame that moves the obstacle",
        front_end="tracked",
        reaction=add_rvg,
        fixes="all",
        rvg_changes=(("trigger", "event"),),
        tunes=_RVG_TUNES,
    ),
):
    register(_m)
# The ablation of rvg-plus: the paper's RVG with one fix alone.
ABLATION = ("rvg+memory", "rvg+never-freeze", "rvg+early", "rvg+near-filter")
for _name, _label in zip(
    ABLATION,
    (
        "RVG + obstacle memory",
        "RVG + never freeze",
        "RVG + early, rate-aware",
        "RVG + near self-filter",
    ),
):
    register(
        Method(
            _name,
            _label,
            f"the paper's RVG with rvg_plus's {_name[4:]} fix alone",
            reaction=add_rvg,
            fixes=_name[4:].replace("-", "_"),
            realtime=False,
            tunes=_RVG_TUNES,
        )
    )
