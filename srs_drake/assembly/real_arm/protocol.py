"""What the real arm's processes agree on: the methods `control` runs, the rates of the
links between them, the reaction vector's layout, the LCM they share, and the guarded
subscribers every LCM input passes through (with their counts of dropped messages)."""

from __future__ import annotations

from pydrake.lcm import DrakeLcm
from pydrake.systems.lcm import LcmInterfaceSystem

from srs_drake.assembly.diagram import BuiltDiagram, DiagramAssembly
from srs_drake.assembly.methods import REGISTRY
from srs_drake.assembly.scenario import Scenario, ScenarioError
from srs_drake.core.pose import POSE_SIZE
from srs_drake.plant.lcm_guard import guarded_subscriber

# How often the perception process looks for a new frame (s).
FRAME_POLL = 2e-3
# ReactionGate: no reaction message for this many camera periods is a dead link.
LINK_TIMEOUT_PERIODS = 3
# How often the perception process sends its reaction (s).
REACTION_PERIOD = 0.005


class RealArmError(RuntimeError):
    """A safety stop of the controller or the robot; the message is one line and
    exit_code says which (2: refused to start, 3: a watchdog or a timeout)."""

    def __init__(self, message: str, exit_code: int = 3):
        super().__init__(message)
        self.exit_code = exit_code


def reaction_fields(k: int, qp: bool = False) -> dict[str, int]:
    """The vector the perception process sends (k obstacle points; with qp, the joint
    command of a method that commands the joints): one layout, read by both its sender
    and the command process's link."""
    fields = {
        "pose_target": POSE_SIZE,
        "camera_stale": 1,
        "obstacle_points": 3 * k,
        "obstacle_found": k,
        "obstacle_remembered": k,
        "obstacle_velocity": 3 * k,
    }
    if qp:
        fields.update(desired_state=14, desired_acceleration=7)
    return fields


def control_methods() -> tuple[str, ...]:
    """The methods `control` runs: the registry's realtime ones."""
    return tuple(name for name, m in REGISTRY.items() if m.realtime)


def check_control_method(method: str) -> None:
    """ScenarioError naming the methods `control` runs, before any process starts."""
    if method not in control_methods():
        raise ScenarioError(
            f"control runs the methods {', '.join(control_methods())}; got {method!r}"
        )


def make_lcm(url: str, key: str = "lcm_url") -> DrakeLcm:
    """The LCM of a scenario's lcm_url (or of its `key`), refused in one line when it is
    not a URL (DrakeLcm would otherwise fall back to its default and talk to whoever
    listens there)."""
    if not url or "://" not in url:
        raise ScenarioError(
            f"{key}: {url!r} is not an LCM URL (e.g. udpm://239.241.129.92:20185?ttl=0)"
        )
    return DrakeLcm(url)


def image_bus(s: Scenario, lcm: DrakeLcm) -> DrakeLcm:
    """The depth images' LCM: `lcm` when the scenario's camera_lcm_url is its lcm_url,
    else one of its own (make_lcm's one-line refusal when it is not a URL)."""
    if s.camera_lcm_url == s.lcm_url:
        return lcm
    return make_lcm(s.camera_lcm_url, "camera_lcm_url")


def add_lcm(a: DiagramAssembly, lcm) -> None:
    """The LcmInterfaceSystem that hands the diagram's subscribers their messages."""
    a.add("lcm", LcmInterfaceSystem(lcm))


def subscribe(a: DiagramAssembly, name, channel, lcm_type, lcm, cpp=False, size=None):
    """A subscriber whose messages pass a MessageGuard (a.guards[name]): a message that
    does not decode, or holds the wrong sizes or a non-finite number, is dropped and
    counted, and never raises."""
    system, a.guards[name] = guarded_subscriber(channel, lcm_type, lcm, cpp, size)
    return a.add(name, system)


def dropped_messages(built: BuiltDiagram) -> dict[str, int]:
    """Per channel, how many messages its guards dropped (the largest count where two
    subscribers read one channel: each sees every message)."""
    out: dict[str, int] = {}
    for guard in built.guards.values():
        out[guard.channel] = max(out.get(guard.channel, 0), guard.dropped)
    return out
