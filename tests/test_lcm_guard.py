"""The guard every LCM input of the real-arm processes decodes through (plant.lcm_guard):
whatever arrives on a channel, nothing raises, a bad message is dropped and counted, the
subscriber keeps the last good message, and bad statuses never feed the watchdog."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image_array, lcmt_scope
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import IiwaStatusReceiver
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem
from pydrake.systems.primitives import ConstantVectorSource

from srs_drake.assembly.scenario import load_scenarios, resolve_scenarios_path
from srs_drake.plant.lcm_guard import STATUS_ARRAYS, MessageGuard, guarded_subscriber
from srs_drake.plant.lcm_messages import encode_depth, iiwa_command, scope_message
from srs_drake.systems.command_safety import STOPPED, CommandSafety, SafetyStatus


def _status(utime, q, joints=7):
    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = int(utime), joints
    for name in STATUS_ARRAYS:
        setattr(msg, name, [0.0] * joints)
    msg.joint_position_measured = [float(x) for x in q[:joints]]
    return msg


def _good(lcm_type):
    q = np.linspace(-0.5, 0.5, 7)
    return {
        lcmt_iiwa_status: _status(5000, q),
        lcmt_iiwa_command: iiwa_command(5000, q),
        lcmt_scope: scope_message(5000, np.arange(9.0)),
        lcmt_image_array: encode_depth(np.full((4, 6), 1.5, np.float32), 5000),
    }[lcm_type]


def _bad_bodies(lcm_type, rng, n_random):
    """Byte strings that must all be dropped by a guard of lcm_type (with scope size 9)."""
    good = _good(lcm_type).encode()
    bodies = [b"", b"\x00", bytes(len(good))]
    bodies += [rng.bytes(int(rng.integers(1, 400))) for _ in range(n_random)]
    # The right fingerprint with random bytes after it, truncations, trailing bytes.
    bodies += [good[:8] + rng.bytes(int(rng.integers(0, 200))) for _ in range(n_random)]
    bodies += [good[: int(k)] for k in rng.integers(0, len(good), 50)]
    bodies += [good + b"zz", good + bytes(1)]
    for other in (lcmt_iiwa_status, lcmt_iiwa_command, lcmt_scope, lcmt_image_array):
        if other is not lcm_type:
            bodies.append(_good(other).encode())
    nan = [math.nan, *np.zeros(6)]
    if lcm_type is lcmt_iiwa_status:
        bodies.append(_status(1, np.zeros(7), joints=6).encode())
        for name in STATUS_ARRAYS:
            msg = _status(1, np.zeros(7))
            setattr(msg, name, nan)
            bodies.append(msg.encode())
    elif lcm_type is lcmt_iiwa_command:
        bodies += [
            iiwa_command(1, np.zeros(6)).encode(),
            iiwa_command(1, nan).encode(),
            iiwa_command(1, np.zeros(7), np.zeros(3)).encode(),
            iiwa_command(1, np.zeros(7), nan).encode(),
        ]
    elif lcm_type is lcmt_scope:
        bodies += [scope_message(1, np.zeros(8)).encode(), scope_message(1, [*nan, 0, 0]).encode()]
    return bodies


@pytest.mark.parametrize(
    "lcm_type", [lcmt_iiwa_status, lcmt_iiwa_command, lcmt_scope, lcmt_image_array]
)
def test_every_malformed_message_is_dropped_counted_and_warned_once(lcm_type, caplog):
    rng = np.random.default_rng(32)
    channel = f"SOME_{lcm_type.__name__.upper()}"
    guard = MessageGuard(channel, lcm_type, size=9 if lcm_type is lcmt_scope else None)
    bodies = _bad_bodies(lcm_type, rng, 1500)
    with caplog.at_level(logging.WARNING, logger="srs_drake"):
        for data in bodies:
            assert guard.decode(data) is None
    assert guard.dropped == len(bodies)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and lines[0].startswith(f"{channel}: dropped a message that")
    good = _good(lcm_type)
    assert guard.decode(good.encode()).encode() == good.encode()
    assert guard.dropped == len(bodies)


@pytest.mark.parametrize("cpp", [False, True])
def test_a_guarded_subscriber_keeps_the_last_good_message_through_any_garbage(cpp):
    """Drake's own serializers raise (Python) or abort the process (C++) on such bytes;
    behind the guard the simulation goes on and the output is the last good status."""
    lcm = DrakeLcm(f"memq://guard-{cpp}")
    b = DiagramBuilder()
    b.AddSystem(LcmInterfaceSystem(lcm))
    sub, guard = guarded_subscriber("IIWA_STATUS", lcmt_iiwa_status, lcm, cpp=cpp)
    b.AddSystem(sub)
    if cpp:  # Drake's C++ receiver takes the C++ message
        receiver = b.AddSystem(IiwaStatusReceiver(7))
        b.Connect(sub.get_output_port(), receiver.GetInputPort("lcmt_iiwa_status"))
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.Initialize()

    def measured():
        ctx = sim.get_context()
        if cpp:
            port = receiver.GetOutputPort("position_measured")
            return port.Eval(receiver.GetMyContextFromRoot(ctx))
        return sub.get_output_port().Eval(sub.GetMyContextFromRoot(ctx)).joint_position_measured

    rng = np.random.default_rng(7)
    bodies = _bad_bodies(lcmt_iiwa_status, rng, 100)
    t = 0.0
    for k in range(3):
        q = rng.uniform(-1.0, 1.0, 7)
        lcm.Publish("IIWA_STATUS", _status(1000 * (k + 1), q).encode(), t)
        t += 1e-3
        sim.AdvanceTo(t)
        for data in bodies[k::3]:
            lcm.Publish("IIWA_STATUS", data, t)
            t += 1e-3
            sim.AdvanceTo(t)
        assert np.allclose(measured(), q, atol=0, rtol=0)
    assert guard.dropped == len(bodies)


def _elbow_arm():
    from srs_drake.assembly.diagram import DiagramAssembly

    s = load_scenarios(resolve_scenarios_path(None))["elbow"]
    a = DiagramAssembly(s, "none", 1e-3)
    builder = DiagramBuilder()
    a.add_plant(builder)
    builder.Build()
    return a.arm, np.asarray(s.arm.q_task)


def _safety(lcm, arm, q_task, **kwargs):
    b = DiagramBuilder()
    b.AddSystem(LcmInterfaceSystem(lcm))
    sub, _ = guarded_subscriber("IIWA_STATUS", lcmt_iiwa_status, lcm)
    b.AddSystem(sub)
    safety = b.AddSystem(CommandSafety(arm, lcm, q_task, **kwargs))
    b.Connect(sub.get_output_port(), safety.GetInputPort("lcmt_iiwa_status"))
    x_d = b.AddSystem(ConstantVectorSource(np.concatenate([q_task, np.zeros(7)])))
    b.Connect(x_d.get_output_port(), safety.GetInputPort("desired_state"))
    sim = Simulator(b.Build())
    sim.set_target_realtime_rate(1.0)
    sim.Initialize()
    return sim, safety


def _safety_status(sim, safety) -> SafetyStatus:
    ctx = safety.GetMyContextFromRoot(sim.get_context())
    return SafetyStatus(*safety.GetOutputPort("status").Eval(ctx))


def test_a_stream_of_bad_statuses_ends_like_silence():
    """Good statuses for 50 ms, then only bad ones every millisecond: the watchdog
    stops the loop 3 status periods after the last good one (paced in real time)."""
    arm, q_task = _elbow_arm()
    lcm = DrakeLcm("memq://bad-statuses")
    sim, safety = _safety(lcm, arm, q_task)
    bodies = _bad_bodies(lcmt_iiwa_status, np.random.default_rng(3), 20)
    good = 0
    for k in range(200):
        t = 1e-3 * k
        sim.AdvanceTo(t)
        if k <= 50 and k % 5 == 0:
            lcm.Publish("IIWA_STATUS", _status(1000 * k, q_task).encode(), t)
            good += 1
        elif k > 50:
            lcm.Publish("IIWA_STATUS", bodies[k % len(bodies)], t)
    st = _safety_status(sim, safety)
    assert st.stage == STOPPED
    assert 0.015 <= st.silence <= 0.015 + 0.005
    assert st.status_messages == good


def test_no_status_within_the_connect_timeout_stops_before_anything_is_sent():
    arm, q_task = _elbow_arm()
    lcm = DrakeLcm("memq://no-robot")
    sent = []
    lcm.Subscribe("IIWA_COMMAND", sent.append)
    sim, safety = _safety(lcm, arm, q_task, connect_timeout=0.05)
    sim.AdvanceTo(0.2)
    st = _safety_status(sim, safety)
    assert st.stage == STOPPED and st.status_messages == 0
    assert st.commands == 0 and not sent
    assert 0.05 <= st.silence <= 0.05 + 0.01


@pytest.mark.parametrize("lcm_type", [lcmt_scope, lcmt_iiwa_command, lcmt_image_array])
def test_a_handed_on_message_is_read_out_of_the_subscriber_without_a_copy(lcm_type):
    """The subscriber's Python message copies as itself (Drake deep-copies an abstract
    value at every read-out of the subscriber's state and every context copy), and it is
    still the message: its type, its fields and its bytes."""
    import copy

    from srs_drake.plant.lcm_guard import frozen

    data = _good(lcm_type).encode()
    lcm = DrakeLcm("memq://frozen")
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(lcm))
    sub, _ = guarded_subscriber("CHANNEL", lcm_type, lcm)
    builder.AddSystem(sub)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.Initialize()
    lcm.Publish("CHANNEL", data, 0.0)
    sim.AdvanceTo(0.01)
    ctx = sub.GetMyContextFromRoot(sim.get_context())
    msg = sub.get_output_port().Eval(ctx)
    assert isinstance(msg, lcm_type) and type(msg).__name__ == lcm_type.__name__
    assert msg.encode() == data and lcm_type.decode(msg.encode()).encode() == data
    assert copy.deepcopy(msg) is msg and copy.copy(msg) is msg
    again = sub.GetMyContextFromRoot(sim.get_mutable_context().Clone())
    assert sub.get_output_port().Eval(again) is msg
    fresh = lcm_type.decode(data)
    assert copy.deepcopy(fresh) is not fresh  # only handed-on messages are frozen
    assert frozen(frozen(fresh)) is fresh and type(fresh) is type(msg)
