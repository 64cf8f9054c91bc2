"""The real-arm path's parts, each alone (no second process, no real time): the command
limiter, the depth images over LCM (against Drake's own decoder), the vector link, the
camera watchdog, the start check and the command safety layer on an in-process LCM."""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image_array, lcmt_scope
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.sensors import LcmImageArrayToImages

from srs_drake.assembly.real_arm import (
    HostSteal,
    RealArmError,
    check_start,
    format_timing,
    timing_report,
)
from srs_drake.assembly.scenario import load_scenarios, resolve_scenarios_path
from srs_drake.core.command_limits import limit_step
from srs_drake.core.perception import CameraConfig
from srs_drake.plant.lcm_messages import MessageError, decode_depth, encode_depth, scope_message
from srs_drake.systems.command_safety import RUNNING, STOPPED, CommandSafety, SafetyStatus
from srs_drake.systems.depth_image_receiver import DepthImageReceiver, ReceiverStatus
from srs_drake.systems.vector_message_receiver import VectorMessageReceiver


def _budget(rng):
    lo = -rng.uniform(0.5, 3.0, 7)
    hi = rng.uniform(0.5, 3.0, 7)
    return lo, hi, rng.uniform(0.3, 3.0, 7), rng.uniform(2.0, 20.0, 7)


def test_limit_step_keeps_every_command_within_the_budget():
    """Thousands of random sequences (small steps, jumps, targets beyond the limits,
    NaN): every command is finite, within the joint limits, and every step obeys the
    speed and acceleration budget."""
    rng = np.random.default_rng(2024)
    dt = 1e-3
    worst_v = worst_a = 0.0
    for _ in range(200):
        lo, hi, vmax, amax = _budget(rng)
        q, v = rng.uniform(lo, hi), np.zeros(7)
        for _ in range(100):
            r = rng.random()
            if r < 0.4:
                target = q + rng.normal(0.0, 1e-3, 7)
            elif r < 0.7:
                target = rng.uniform(lo - 1.0, hi + 1.0)
            elif r < 0.85:
                target = np.where(rng.random(7) < 0.3, np.nan, q)
            else:
                target = np.full(7, np.inf)
            step = limit_step(q, v, target, dt, lo, hi, vmax, amax)
            assert np.all(np.isfinite(step.q))
            assert np.all((step.q >= lo) & (step.q <= hi))
            worst_v = max(worst_v, float(np.max(np.abs(step.v) / vmax)))
            worst_a = max(worst_a, float(np.max(np.abs(step.v - v) / (amax * dt))))
            q, v = step.q, step.v
    assert worst_v <= 1.0 + 1e-9
    assert worst_a <= 1.0 + 1e-6


def test_limit_step_passes_a_command_within_the_budget_unchanged():
    """A stream that obeys the budget goes through bit for bit (the limiter is not a
    filter), and one beyond it is changed."""
    rng = np.random.default_rng(7)
    dt = 1e-3
    lo, hi, vmax, amax = -np.full(7, 3.0), np.full(7, 3.0), np.full(7, 2.0), np.full(7, 10.0)
    q, v = np.zeros(7), np.zeros(7)
    for k in range(2000):
        a = np.clip(rng.normal(0.0, 3.0, 7), -0.9 * amax, 0.9 * amax)
        v_next = np.clip(v + a * dt, -0.9 * vmax, 0.9 * vmax)
        if np.any(np.abs(q + v_next * dt) > 2.0):
            v_next = v - np.sign(v) * np.minimum(np.abs(v), 0.9 * amax * dt)
        target = q + v_next * dt
        step = limit_step(q, v, target, dt, lo, hi, vmax, amax)
        assert not step.limited, k
        assert np.array_equal(step.q, target)
        q, v = step.q, step.v
    jump = limit_step(q, v, q + 0.5, dt, lo, hi, vmax, amax)
    assert jump.limited and np.all(np.abs(jump.q - q) <= vmax * dt + 1e-12)


def test_limit_step_reaches_a_far_target_and_stops_there():
    dt = 1e-3
    lo, hi, vmax, amax = -np.full(7, 3.0), np.full(7, 3.0), np.full(7, 1.0), np.full(7, 5.0)
    q, v = np.zeros(7), np.zeros(7)
    target = np.linspace(-1.0, 1.0, 7)
    for _ in range(4000):
        q, v, _ = limit_step(q, v, target, dt, lo, hi, vmax, amax)
    assert np.allclose(q, target, atol=1e-9) and np.allclose(v, 0.0, atol=1e-9)


def test_depth_images_round_trip_and_decode_in_drakes_own_decoder():
    """What DepthImagePublisher sends is what a camera sends: Drake's LcmImageArrayToImages
    decodes it to the same depths; uint16 millimetres and raw frames decode too."""
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.8, 4.0, (48, 64)).astype(np.float32)
    depth[5:9, 10:20] = 0.0
    msg = encode_depth(depth, 123456)
    assert np.array_equal(decode_depth(lcmt_image_array.decode(msg.encode()), 64, 48), depth)

    lcm = DrakeLcm("memq://test-depth")
    b = DiagramBuilder()
    b.AddSystem(LcmInterfaceSystem(lcm))
    sub = b.AddSystem(
        LcmSubscriberSystem.Make("IMAGES", lcmt_image_array, lcm, use_cpp_serializer=True)
    )
    to_images = b.AddSystem(LcmImageArrayToImages())
    b.Connect(sub.get_output_port(), to_images.image_array_t_input_port())
    diagram = b.Build()
    sim = Simulator(diagram)
    lcm.Publish("IMAGES", msg.encode(), 0.0)
    sim.AdvanceTo(0.01)
    ctx = to_images.GetMyContextFromRoot(sim.get_context())
    drake_depth = np.asarray(to_images.depth_image_output_port().Eval(ctx).data)[:, :, 0]
    assert np.array_equal(drake_depth, depth)

    mm = encode_depth(depth, 1)
    image = mm.images[0]
    image.channel_type = image.CHANNEL_TYPE_UINT16
    image.compression_method = image.COMPRESSION_METHOD_NOT_COMPRESSED
    millimetres = np.round(depth * 1000).astype("<u2")
    millimetres[0, 0] = 65535  # no return in some cameras' convention
    image.data, image.row_stride = millimetres.tobytes(), 2 * 64
    out = decode_depth(mm, 64, 48)
    assert out[0, 0] == 0.0
    assert np.allclose(out[1:], depth[1:], atol=5e-4)


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda m: setattr(m.images[0], "width", 32), "32x48"),
        (lambda m: setattr(m.images[0], "data", b"not zlib"), "does not decompress"),
        (lambda m: setattr(m.images[0], "channel_type", 1), "channel type"),
        (lambda m: setattr(m.images[0], "pixel_format", 0), "no depth image"),
    ],
)
def test_a_bad_depth_message_is_refused_by_name(change, words):
    msg = encode_depth(np.ones((48, 64), np.float32), 0)
    change(msg)
    with pytest.raises(MessageError, match=words):
        decode_depth(msg, 64, 48)


def _run_system(build, messages, until, step=0.001):
    """Simulates a small diagram on an in-process LCM, publishing (time, channel, msg)
    messages when their time comes; returns (diagram, context, systems)."""
    lcm = DrakeLcm(f"memq://test-{id(build)}")
    b = DiagramBuilder()
    b.AddSystem(LcmInterfaceSystem(lcm))
    systems = build(b, lcm)
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.Initialize()
    pending = sorted(messages, key=lambda m: m[0])
    t = 0.0
    while t < until - 1e-12:
        while pending and pending[0][0] <= t + 1e-12:
            _, channel, msg = pending.pop(0)
            lcm.Publish(channel, msg.encode(), t)
        t = round(t + step, 9)
        sim.AdvanceTo(t)
    return diagram, sim.get_context(), systems


def test_vector_link_takes_good_messages_and_rejects_bad_ones():
    fields = {"a": 2, "b": 1}

    def build(b, lcm):
        sub = b.AddSystem(LcmSubscriberSystem.Make("V", lcmt_scope, lcm))
        link = b.AddSystem(VectorMessageReceiver(fields, [9.0, 9.0, 9.0]))
        b.Connect(sub.get_output_port(), link.GetInputPort("lcmt_scope"))
        return link

    msgs = [
        (0.010, "V", scope_message(10, [1.0, 2.0, 3.0])),
        (0.020, "V", scope_message(20, [1.0, 2.0])),  # wrong size
        (0.030, "V", scope_message(30, [1.0, math.nan, 3.0])),  # not finite
    ]
    _, ctx, link = _run_system(build, msgs, 0.05)
    c = link.GetMyContextFromRoot(ctx)
    assert list(link.GetOutputPort("a").Eval(c)) == [1.0, 2.0]
    assert link.GetOutputPort("rejected").Eval(c)[0] == 2
    assert 0.035 < link.GetOutputPort("age").Eval(c)[0] < 0.045


def test_camera_watchdog_blanks_the_frame_and_says_so_once(caplog):
    """No frame for 3 camera periods: a blank image (nothing to react to), `stale`, one
    warning; the next frame ends the outage with one line."""
    camera = CameraConfig(width=64, height=48)
    depth = np.full((48, 64), 2.0, np.float32)

    def build(b, lcm):
        sub = b.AddSystem(LcmSubscriberSystem.Make("CAM", lcmt_image_array, lcm))
        rx = b.AddSystem(DepthImageReceiver(camera, channel="CAM"))
        b.Connect(sub.get_output_port(), rx.GetInputPort("lcmt_image_array"))
        return rx

    frames = [(k / 30.0, "CAM", encode_depth(depth, round(k / 30.0 * 1e6))) for k in range(4)]
    frames += [(0.5, "CAM", encode_depth(depth, 500000))]
    with caplog.at_level(logging.WARNING, logger="srs_drake"):
        diagram, ctx, rx = _run_system(build, frames[:4], 0.3)
        c = rx.GetMyContextFromRoot(ctx)
        status = ReceiverStatus(*rx.GetOutputPort("status").Eval(c))
        assert status.stale == 1 and status.outages == 1 and status.frames == 4
        assert not np.asarray(rx.GetOutputPort("depth_image").Eval(c).data).any()
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "no depth frame for" in lines[0] and "not reacting" in lines[0]

    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="srs_drake"):
        _, ctx, rx = _run_system(build, frames, 0.52)
        c = rx.GetMyContextFromRoot(ctx)
        status = ReceiverStatus(*rx.GetOutputPort("status").Eval(c))
        assert status.stale == 0 and status.frames == 5
        assert np.array_equal(
            np.asarray(rx.GetOutputPort("depth_image").Eval(c).data)[:, :, 0], depth
        )
    assert any("depth frames again" in r.getMessage() for r in caplog.records)


def _elbow():
    return load_scenarios(resolve_scenarios_path(None))["elbow"]


def _status(utime, q):
    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = int(utime), 7
    msg.joint_position_measured = list(map(float, q))
    msg.joint_velocity_estimated = [0.0] * 7
    for name in (
        "joint_position_commanded",
        "joint_position_ipo",
        "joint_torque_measured",
        "joint_torque_commanded",
        "joint_torque_external",
    ):
        setattr(msg, name, [0.0] * 7)
    return msg


def _safety_run(desired, statuses, until):
    """CommandSafety with a constant desired position; the commands it published."""
    from srs_drake.assembly.diagram import DiagramAssembly

    s = _elbow()
    a = DiagramAssembly(s, "none", 1e-3)
    builder = DiagramBuilder()
    a.add_plant(builder)
    builder.Build()
    sent = []

    def build(b, lcm):
        lcm.Subscribe("IIWA_COMMAND", lambda data: sent.append(lcmt_iiwa_command.decode(data)))
        sub = b.AddSystem(LcmSubscriberSystem.Make("IIWA_STATUS", lcmt_iiwa_status, lcm))
        # Statuses come in simulated time, as fast as the machine runs: the wall-clock
        # watchdog (its own test below) must not judge a loaded machine's pace here.
        safety = b.AddSystem(CommandSafety(a.arm, lcm, s.arm.q_task, status_timeout=60.0))
        b.Connect(sub.get_output_port(), safety.GetInputPort("lcmt_iiwa_status"))
        x_d = b.AddSystem(ConstantVectorSource(np.concatenate([desired, np.zeros(7)])))
        b.Connect(x_d.get_output_port(), safety.GetInputPort("desired_state"))
        return safety

    _, ctx, safety = _run_system(build, statuses, until)
    st = SafetyStatus(*safety.GetOutputPort("status").Eval(safety.GetMyContextFromRoot(ctx)))
    return a.arm, sent, st


def test_no_command_before_the_first_status_and_every_command_within_the_budget():
    """Nothing goes out before the first status; the commands start from the measured
    position; a desired position far away (and beyond a joint limit) is approached within
    the speed, acceleration and position limits, at the status period."""
    q_task = np.asarray(_elbow().arm.q_task)
    q0 = q_task + 0.01
    statuses = [(0.02 + 0.005 * k, "IIWA_STATUS", _status(5000 * k, q0)) for k in range(40)]
    desired = q_task + np.array([5.0, -5.0, 0.2, 0.0, 0.0, 0.0, 0.0])
    arm, sent, st = _safety_run(desired, statuses, 0.2)
    assert sent, "no command published"
    assert sent[0].utime >= 20000  # not before the first status (t = 20 ms)
    # From the measured position, within one status period's budget.
    first = np.asarray(sent[0].joint_position) - q0
    assert np.all(np.abs(first) <= arm.velocity_limits * 0.005)
    q = np.array([m.joint_position for m in sent])
    t = np.array([m.utime for m in sent]) * 1e-6
    assert np.allclose(np.diff(t), 0.005)
    assert np.all(np.isfinite(q))
    assert np.all((q >= arm.q_lower) & (q <= arm.q_upper))
    v = np.diff(q, axis=0) / 0.005
    assert np.all(np.abs(v) <= arm.velocity_limits * (1 + 1e-9))
    a = np.diff(v, axis=0) / 0.005
    assert np.all(np.abs(a) <= arm.acceleration_limits * (1 + 1e-6))
    assert st.stage == RUNNING and st.limited_steps > 0


def test_a_non_finite_desired_position_is_never_published():
    q_task = np.asarray(_elbow().arm.q_task)
    statuses = [(0.005 * k, "IIWA_STATUS", _status(5000 * k, q_task)) for k in range(20)]
    desired = q_task.copy()
    desired[3] = math.nan
    _, sent, st = _safety_run(desired, statuses, 0.09)
    q = np.array([m.joint_position for m in sent])
    assert q.size and np.all(np.isfinite(q)) and np.allclose(q, q_task)
    assert st.nonfinite > 0


def test_status_watchdog_stops_when_the_robot_stops_reporting():
    """The watchdog is wall-clock: paced in real time, status stopping at 50 ms stops
    the loop 3 status periods later, after one hold command."""
    q_task = np.asarray(_elbow().arm.q_task)
    statuses = [(0.005 * k, "IIWA_STATUS", _status(5000 * k, q_task)) for k in range(11)]
    from srs_drake.assembly.diagram import DiagramAssembly

    s = _elbow()
    a = DiagramAssembly(s, "none", 1e-3)
    builder = DiagramBuilder()
    a.add_plant(builder)
    builder.Build()
    lcm = DrakeLcm("memq://watchdog")
    b = DiagramBuilder()
    b.AddSystem(LcmInterfaceSystem(lcm))
    sub = b.AddSystem(LcmSubscriberSystem.Make("IIWA_STATUS", lcmt_iiwa_status, lcm))
    safety = b.AddSystem(CommandSafety(a.arm, lcm, q_task))
    b.Connect(sub.get_output_port(), safety.GetInputPort("lcmt_iiwa_status"))
    x_d = b.AddSystem(ConstantVectorSource(np.concatenate([q_task, np.zeros(7)])))
    b.Connect(x_d.get_output_port(), safety.GetInputPort("desired_state"))
    sim = Simulator(b.Build())
    sim.set_target_realtime_rate(1.0)
    sim.Initialize()
    for when, channel, msg in statuses:
        sim.AdvanceTo(when)
        lcm.Publish(channel, msg.encode(), when)
    sim.AdvanceTo(0.2)
    c = safety.GetMyContextFromRoot(sim.get_context())
    st = SafetyStatus(*safety.GetOutputPort("status").Eval(c))
    assert st.stage == STOPPED
    assert 0.015 <= st.silence <= 0.015 + 0.005
    assert st.commands > 0 and st.status_messages == len(statuses)


def test_start_far_from_the_task_is_refused_by_name():
    s = _elbow()
    from srs_drake.assembly.diagram import DiagramAssembly

    a = DiagramAssembly(s, "none", 1e-3)
    b = DiagramBuilder()
    a.add_plant(b)
    b.Build()
    q = np.asarray(s.arm.q_task, float)
    check_start(s, a.arm, q + 0.01, False)
    far = q.copy()
    far[1] += 0.3
    with pytest.raises(RealArmError, match=r"0\.300 rad from arm\.q_task at joint 2") as e:
        check_start(s, a.arm, far, False)
    assert e.value.exit_code == 2 and "--move-to-task" in str(e.value)
    check_start(s, a.arm, far, True)
    beyond = q.copy()
    beyond[0] = a.arm.q_upper[0] + 0.1
    with pytest.raises(RealArmError, match="outside the joint limits"):
        check_start(s, a.arm, beyond, True)


def test_timing_report_measures_lateness_against_the_earliest_tick():
    ticks = [(k * 1e-3, 100.0 + k * 1e-3 + (0.004 if k == 500 else 0.0)) for k in range(1000)]
    st = SafetyStatus(RUNNING, 199, 1, 200, 0, 0, 0.999, math.inf, 0.0)
    r = timing_report(ticks, st, 0.005)
    assert r["tick_lateness_median_ms"] == pytest.approx(0.0, abs=1e-6)
    assert r["tick_lateness_max_ms"] == pytest.approx(4.0, abs=1e-6)
    assert r["ticks_late_over_1ms"] == 1
    assert r["status_rate"] == pytest.approx(199 / (0.999 / 0.005))


def test_host_steal_is_the_steal_column_over_all_cpu_time_between_two_reads(tmp_path):
    stat = tmp_path / "stat"
    stat.write_text("cpu  100 5 20 800 3 0 2 10 7 0\ncpu0 50 2 10 400 1 0 1 5 3 0\n")
    steal = HostSteal(str(stat))
    assert steal.share() == 0.0  # nothing elapsed
    # 200 more ticks in all, 50 of them stolen (the guest column is inside user's).
    stat.write_text("cpu  160 5 40 860 3 0 12 60 40 0\n")
    assert steal.share() == pytest.approx(50 / 200)
    assert HostSteal(str(tmp_path / "absent")).share() is None
    real = HostSteal().share()
    assert real is None or 0.0 <= real <= 1.0
    st = SafetyStatus(RUNNING, 199, 1, 200, 0, 0, 0.999, math.inf, 0.0)
    timing = timing_report([(k * 1e-3, k * 1e-3) for k in range(1000)], st, 0.005)
    line = format_timing({**timing, "host_steal_share": 0.25})
    assert line.endswith("the host took 25.0% of the CPU (steal)")


class _Root:
    def __init__(self, t=0.0):
        self.t = t

    def get_time(self):
        return self.t


def test_real_time_lag_counts_only_the_armed_window_against_the_on_time_offset(monkeypatch):
    """worst is the most (wall - simulated) rose above its least since start(), counted
    only while the window holds; being behind already when the window opens counts."""
    import srs_drake.assembly.real_arm.runtime as runtime

    wall = [0.0]
    monkeypatch.setattr(runtime.time, "perf_counter", lambda: wall[0])
    inside = [False]
    lag = runtime.RealTimeLag(lambda root: inside[0])
    root = _Root()

    def step(t, w):
        root.t, wall[0] = t, w
        lag.observe(root)

    step(0.0, 5.0)  # before start(): ignored (a set-up's 5 s)
    lag.start()
    for k in range(100):  # on time, 2 s ahead of the wall's zero
        step(k * 1e-3, 2.0 + k * 1e-3)
    step(0.1, 2.3)  # 0.2 s behind, outside the window: not counted
    assert lag.worst == 0.0 and math.isnan(lag.at)
    inside[0] = True
    step(0.101, 2.301)  # still 0.2 s behind as the window opens: counted
    assert lag.worst == pytest.approx(0.2) and lag.at == pytest.approx(0.101)
    step(0.3, 2.3)  # caught up
    assert lag.worst == pytest.approx(0.2)
    assert runtime.RealTimeLag().worst == 0.0


def test_a_device_skips_the_frames_it_is_late_for_instead_of_catching_up():
    """A 20 ms periodic event whose handler takes 60 ms three times: advance_as_a_device
    jumps to the present by whole periods (the phase kept), with fewer events than
    periods; it stops on the monitor's termination."""
    import time
    from types import SimpleNamespace

    from pydrake.systems.framework import LeafSystem

    from srs_drake.assembly.real_arm import advance_as_a_device, realtime_simulator

    class Frames(LeafSystem):
        def __init__(self):
            super().__init__()
            self.times = []
            self.DeclarePeriodicPublishEvent(0.02, 0.0, self._frame)

        def _frame(self, context):
            self.times.append(context.get_time())
            if 0.1 <= context.get_time() < 0.16:
                time.sleep(0.06)

    b = DiagramBuilder()
    frames = b.AddSystem(Frames())
    built = SimpleNamespace(diagram=b.Build())  # all realtime_simulator reads
    sim = realtime_simulator(built, lambda root: "")
    sim.ResetStatistics()
    skipped = advance_as_a_device(sim, 0.4, 0.02)
    assert skipped >= 3
    assert sim.get_context().get_time() == pytest.approx(0.4)
    phases = np.asarray(frames.times) / 0.02
    assert np.allclose(phases, np.round(phases), atol=1e-6)  # every frame on the period
    # Frames lost, not rendered late in a burst (a plain AdvanceTo makes all 21).
    nominal = round(0.4 / 0.02) + 1
    assert len(frames.times) < nominal and nominal - len(frames.times) <= skipped
    stopped = realtime_simulator(built, lambda root: "done" if root.get_time() > 0.05 else "")
    stopped.ResetStatistics()
    advance_as_a_device(stopped, 1.0, 0.02)
    assert stopped.get_context().get_time() < 0.1


def test_the_images_bus_is_the_scenarios_own_unless_named_alike():
    from srs_drake.assembly.real_arm import image_bus
    from srs_drake.assembly.scenario import ScenarioError

    s = load_scenarios(resolve_scenarios_path(None))["elbow"]
    assert s.camera_lcm_url != s.lcm_url  # by default the frames have a bus of their own
    lcm = DrakeLcm("memq://images")
    same = dataclasses.replace(s, camera_lcm_url=s.lcm_url)
    assert image_bus(same, lcm) is lcm
    assert image_bus(dataclasses.replace(s, camera_lcm_url="memq://other"), lcm) is not lcm
    with pytest.raises(ScenarioError, match=r"^camera_lcm_url: 'nonsense' is not an LCM URL"):
        image_bus(dataclasses.replace(s, camera_lcm_url="nonsense"), lcm)
