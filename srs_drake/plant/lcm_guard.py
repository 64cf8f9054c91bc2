"""One guard for every LCM input of srs-drake's processes.

LCM delivers whatever any program on the multicast group publishes on a channel: another
LCM program that happens to use the same channel name, a message of another type, a
truncated datagram. Drake's own subscribers do not survive that: the Python serializer
raises `ValueError: Decode error` inside `Simulator.AdvanceTo`, and the C++ serializer
aborts the whole process on a failed check. So every subscription of the real-arm
processes decodes through a `MessageGuard`:

* a message that does not decode, that does not re-encode to the same bytes (trailing
  bytes, which the C++ decoder refuses), or that decodes to the wrong sizes or to a
  non-finite number, is dropped and counted; the first one on a channel is one warning
  line in the process, later ones (on any of its subscribers) only counted;
* a dropped message changes nothing: the subscriber keeps the last good message, so a
  receiver keyed on a new utime sees nothing new, and a watchdog never takes it for a
  sign of life. A stream of nothing but bad messages ends like silence.

`GuardedSerializer` puts the guard between LCM and Drake's `LcmSubscriberSystem`; it
hands good messages on as Python objects or, for Drake's C++ systems (IiwaStatusReceiver,
IiwaCommandReceiver), through Drake's C++ serializer, which then never sees bad bytes.
The guard's count is a diagnostic of the wire read after a run, not state of any system.

A Python message handed on is `frozen`: it copies as itself. Drake copies an abstract
value (a Python object) with copy.deepcopy each time the subscriber's state is read out
or a context is copied; for a 1 kHz stream of messages that nobody changes after decoding
(the pose command in the perception process, the command in the camera's) those copies
were a fifth of the perception process's time.
"""

from __future__ import annotations

import logging
import math

from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image_array, lcmt_scope
from pydrake.common.value import AbstractValue
from pydrake.systems.lcm import LcmSubscriberSystem, SerializerInterface, _Serializer_

_log = logging.getLogger("srs_drake")
# The channels whose first bad message this process has reported.
_WARNED: set[str] = set()

NUM_JOINTS = 7
STATUS_ARRAYS = (
    "joint_position_measured",
    "joint_position_commanded",
    "joint_position_ipo",
    "joint_velocity_estimated",
    "joint_torque_measured",
    "joint_torque_commanded",
    "joint_torque_external",
)


def _finite(values) -> bool:
    return all(math.isfinite(x) for x in values)


def _check_status(msg, size) -> str:
    if msg.num_joints != NUM_JOINTS:
        return f"has {msg.num_joints} joints, not {NUM_JOINTS}"
    for name in STATUS_ARRAYS:
        if not _finite(getattr(msg, name)):
            return f"has a non-finite {name}"
    return ""


def _check_command(msg, size) -> str:
    if msg.num_joints != NUM_JOINTS:
        return f"has {msg.num_joints} joints, not {NUM_JOINTS}"
    if msg.num_torques not in (0, NUM_JOINTS):
        return f"has {msg.num_torques} torques, not 0 or {NUM_JOINTS}"
    if not (_finite(msg.joint_position) and _finite(msg.joint_torque)):
        return "has a non-finite joint position or torque"
    return ""


def _check_scope(msg, size) -> str:
    if size is not None and msg.size != size:
        return f"has {msg.size} values, not {size}"
    if not _finite(msg.value):
        return "has a non-finite value"
    return ""


def _check_images(msg, size) -> str:
    # The images' contents (size, encoding, compression) are the receiver's to judge: it
    # decodes each new frame once and counts those it cannot use.
    return "" if msg.num_images == len(msg.images) else "has an inconsistent image count"


CHECKS = {
    lcmt_iiwa_status: _check_status,
    lcmt_iiwa_command: _check_command,
    lcmt_scope: _check_scope,
    lcmt_image_array: _check_images,
}


class MessageGuard:
    """Decodes one channel's messages of one type; see the module docstring. `size`
    fixes an lcmt_scope's number of values."""

    def __init__(self, channel: str, lcm_type, size: int | None = None):
        if lcm_type not in CHECKS:
            raise TypeError(f"no message check for {lcm_type.__name__}")
        self.channel, self.lcm_type, self.size = channel, lcm_type, size
        self.dropped = 0

    def why_not(self, data: bytes):
        """(message, "") for a good message, (None, what is wrong) for a bad one."""
        data = bytes(data)
        try:
            msg = self.lcm_type.decode(data)
            canonical = msg.encode() == data
        except Exception:  # noqa: BLE001 - lcm's decoders raise ValueError, struct.error, ...
            return None, f"does not decode as {self.lcm_type.__name__}"
        if not canonical:
            return None, f"is not one {self.lcm_type.__name__} (extra or missing bytes)"
        problem = CHECKS[self.lcm_type](msg, self.size)
        return (None, problem) if problem else (msg, "")

    def decode(self, data: bytes):
        """The message, or None for a bad one (counted; the first one a warning line)."""
        msg, problem = self.why_not(data)
        if msg is None:
            self.dropped += 1
            if self.channel not in _WARNED:  # one line per channel and process
                _WARNED.add(self.channel)
                _log.warning(
                    f"{self.channel}: dropped a message that {problem}; later bad messages "
                    "on this channel are counted, not reported"
                )
        return msg


# Per message class, its subclass whose instances copy (and deep-copy) as themselves.
_FROZEN: dict[type, type] = {}


def frozen(msg):
    """msg, made a message that copy.copy and copy.deepcopy return as itself (its class
    becomes a subclass of its own with no other change: isinstance, its fields and
    encode() are as before). For a decoded message that is read and never changed."""
    cls = type(msg)
    if cls in _FROZEN.values():
        return msg
    sub = _FROZEN.get(cls)
    if sub is None:
        sub = type(
            cls.__name__,
            (cls,),
            {
                "__slots__": (),
                "__copy__": lambda self: self,
                "__deepcopy__": lambda self, memo: self,
                "__module__": cls.__module__,
            },
        )
        _FROZEN[cls] = sub
    msg.__class__ = sub
    return msg


class GuardedSerializer(SerializerInterface):
    """A serializer for LcmSubscriberSystem that passes only a guard's good messages: as
    Python objects, or with cpp=True through Drake's C++ serializer (for C++ systems)."""

    def __init__(self, guard: MessageGuard, cpp: bool = False):
        SerializerInterface.__init__(self)
        self._guard = guard
        self._cpp = _Serializer_[guard.lcm_type]() if cpp else None

    def __repr__(self):
        return f"GuardedSerializer({self._guard.lcm_type.__name__})"

    def CreateDefaultValue(self):
        if self._cpp is not None:
            return self._cpp.CreateDefaultValue()
        return AbstractValue.Make(frozen(self._guard.lcm_type()))

    def Deserialize(self, buffer, abstract_value):
        msg = self._guard.decode(buffer)
        if msg is None:
            return  # the subscriber keeps its last good message
        if self._cpp is not None:
            self._cpp.Deserialize(buffer, abstract_value)
        else:
            abstract_value.set_value(frozen(msg))

    def Serialize(self, abstract_value):
        if self._cpp is not None:
            return self._cpp.Serialize(abstract_value)
        return abstract_value.get_value().encode()


def guarded_subscriber(channel: str, lcm_type, lcm, cpp: bool = False, size=None):
    """(an LcmSubscriberSystem on channel whose bad messages are dropped, its guard)."""
    guard = MessageGuard(channel, lcm_type, size)
    return LcmSubscriberSystem(channel, GuardedSerializer(guard, cpp), lcm), guard
