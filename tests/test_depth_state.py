"""The depth path's state: DepthSensor and DepthImageReceiver keep it in named discrete
groups of their Context (no abstract state).

DepthSensor: everything it will do is in its Context (its frames, its noise generator,
its latency buffer): a second sensor given a copy of a Context mid-run continues it bit for
bit, and a latency of k frames delivers exactly the frames the same sensor without latency
delivers, k deliveries later.

DepthImageReceiver's image output is always the image of the frame its state holds, as
a system polled at the same instants and evaluated after it (the obstacle extractor) reads
it: the decoded image of the held message, or blank when no frame is held, the held frame
could not be used, or the stream is out. Frames that come in bursts (the next one within a
poll of the last) must not blank the held one."""

from __future__ import annotations

import dataclasses as dc
import logging
import types

import numpy as np
import pytest
from drake import lcmt_image_array
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem
from pydrake.systems.sensors import ImageDepth32F

import srs_drake.systems.depth_image_receiver as receiver
from srs_drake.core.perception import CameraConfig
from srs_drake.plant.lcm_guard import guarded_subscriber
from srs_drake.plant.lcm_messages import encode_depth
from srs_drake.systems.depth_image_receiver import DepthImageReceiver, HeldFrame
from srs_drake.systems.depth_sensor import DepthSensor, DepthSensorStatus, RngWords

W, H = 16, 12
POLL = 2e-3
CAMERA = CameraConfig(width=W, height=H)


class _Probe(LeafSystem):
    """Polls like the extractor (same period, added after the receiver): at each poll it
    records (time, the receiver's state as this poll sees it, the image it reads)."""

    def __init__(self, rx, sub):
        super().__init__()
        self._rx, self._sub, self.root, self.seen = rx, sub, None, []
        self._img = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(W, H))
        )
        self.DeclareDiscreteState(BasicVector([0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(POLL, 0.0, self._poll)

    def _poll(self, context, discrete_state):
        state = _state(self._rx, self._rx.GetMyContextFromRoot(self.root))
        msg = self._sub.get_output_port().Eval(self._sub.GetMyContextFromRoot(self.root))
        image = np.array(self._img.Eval(context).data)[:, :, 0]
        self.seen.append((context.get_time(), state, int(msg.header.utime), image))


def _state(rx, context) -> dict:
    """The receiver's state in `context`, its groups' fields by name."""
    return {**rx._frame(context)._asdict(), **rx._status(context)._asdict()}


def _build(lcm, subscriber, wall_clock=False):
    b = DiagramBuilder()
    b.AddSystem(LcmInterfaceSystem(lcm))
    sub = b.AddSystem(subscriber)
    rx = b.AddSystem(DepthImageReceiver(CAMERA, POLL, "CAM", wall_clock=wall_clock))
    probe = b.AddSystem(_Probe(rx, sub))
    b.Connect(sub.get_output_port(), rx.GetInputPort("lcmt_image_array"))
    b.Connect(rx.GetOutputPort("depth_image"), probe.GetInputPort("depth_image"))
    sim = Simulator(b.Build())
    probe.root = sim.get_context()
    sim.Initialize()
    return sim, rx, probe


def _image(utime: int) -> np.ndarray:
    """The image of every frame stamped utime (a frame sent again is the same frame)."""
    rng = np.random.default_rng(utime & 0xFFFFFFFF)
    return rng.uniform(0.8, 4.0, (H, W)).astype(np.float32)


def test_a_frame_followed_within_a_poll_by_the_next_is_not_blank():
    """A arrives at 10.1 ms (picked at 12), B at 12.5 ms (picked at 14): the extractor's
    poll at 14 ms reads A, and must get A's image, not a blank frame."""
    lcm = DrakeLcm("memq://depth-state-race")
    sim, rx, probe = _build(lcm, LcmSubscriberSystem.Make("CAM", lcmt_image_array, lcm))
    a, b = np.full((H, W), 2.0, np.float32), np.full((H, W), 3.0, np.float32)
    schedule = {101: encode_depth(a, 10100), 125: encode_depth(b, 12500)}
    for k in range(200):  # 0.1 ms steps to 20 ms
        if k in schedule:
            lcm.Publish("CAM", schedule[k].encode(), k * 1e-4)
        sim.AdvanceTo(round((k + 1) * 1e-4, 9))
    seen = {round(t * 1e3): (s["utime"], img) for t, s, _, img in probe.seen}
    assert seen[14][0] == 10100 and np.array_equal(seen[14][1], a)
    assert seen[16][0] == 12500 and np.array_equal(seen[16][1], b)
    c = rx.GetMyContextFromRoot(sim.get_context())
    assert np.array_equal(np.array(rx.GetOutputPort("depth_image").Eval(c).data)[:, :, 0], b)


def _expected(state) -> np.ndarray:
    never = state["frames"] == state["bad_frames"] == 0  # no frame held yet
    if never or state["stale"] or not state["good"]:
        return np.zeros((H, W), np.float32)
    return _image(int(state["utime"]))


def _random_run(seed, wall_clock, monkeypatch):
    """A random arrival schedule for 1 s: ~30 frames/s at random instants, a third of them
    followed by the next within about a poll (bursts), the same frame again, utimes going
    back, frames of the wrong size, an outage (0.45-0.7 s), random steps; with wall_clock, a
    wall clock that stalls and jumps. Checks the image after every step and at every poll of
    the probe; returns (probe, last state)."""
    rng = np.random.default_rng(seed)
    wall = [0.0]
    monkeypatch.setattr(receiver, "time", types.SimpleNamespace(perf_counter=lambda: wall[0]))
    lcm = DrakeLcm(f"memq://depth-state-{seed}-{wall_clock}")
    sim, rx, probe = _build(lcm, guarded_subscriber("CAM", lcmt_image_array, lcm)[0], wall_clock)
    c = rx.GetMyContextFromRoot(sim.get_context())
    t, utime, burst = 0.0, 0, np.inf
    while t < 1.0:
        step = float(rng.choice([0.0005, 0.001, 0.002, 0.0037]))
        r = rng.random()
        wall[0] += 0.0 if r < 0.2 else (step * rng.uniform(0.5, 20) if r > 0.95 else step)
        if not 0.45 < t < 0.7 and (t >= burst or rng.random() < step / 0.033):
            # a third of the frames are followed by the next within about a poll
            burst = t + rng.uniform(0.5e-3, 2.5e-3) if rng.random() < 0.3 else np.inf
            kind = rng.random()
            if kind < 0.1:
                msg = encode_depth(_image(utime), utime)  # the same frame again
            elif kind < 0.2:
                utime += 7
                msg = encode_depth(np.ones((H + 1, W), np.float32), utime)  # wrong size
            else:
                utime += int(rng.integers(1, 60000)) * (1 if rng.random() > 0.1 else -1)
                msg = encode_depth(_image(utime), utime)
            lcm.Publish("CAM", msg.encode(), t)
        t = round(t + step, 9)
        sim.AdvanceTo(t)
        state = _state(rx, c)
        image = np.array(rx.GetOutputPort("depth_image").Eval(c).data)[:, :, 0]
        assert np.array_equal(image, _expected(state)), (seed, wall_clock, t, state)
    for t, state, _, image in probe.seen:
        assert np.array_equal(image, _expected(state)), (seed, wall_clock, t, state)
    return probe, state


@pytest.mark.parametrize("wall_clock", [False, True])
def test_the_image_is_always_the_held_frames_under_random_arrivals(wall_clock, monkeypatch):
    """15 random schedules each: the image the extractor reads at every poll, and the
    output after every step, is the held frame's image (blank only as the docstring says);
    the schedules do exercise bursts, bad frames and an outage."""
    logging.disable(logging.WARNING)
    try:
        bursts = bad = outages = 0
        for seed in range(15):
            probe, state = _random_run(seed, wall_clock, monkeypatch)
            # A burst: the poll at which the extractor first reads a frame takes the next.
            for (_, before, _, _), (_, s, msg_utime, _) in zip(probe.seen, probe.seen[1:]):
                new = s["utime"] != before["utime"]
                bursts += bool(new and s["good"] and not s["stale"] and msg_utime != s["utime"])
            assert state["frames"] > 10
            bad, outages = bad + state["bad_frames"], outages + state["outages"]
        assert bursts > 20 and bad > 20 and outages >= 15
    finally:
        logging.disable(logging.NOTSET)


def test_the_wall_clock_watchdog_starts_with_each_context(monkeypatch):
    """The wall time of the last arrival is in the Context: a second Simulator of the same
    receiver starts its watchdog afresh (its start counts as an arrival), whatever the
    first one saw."""
    wall = [100.0]
    monkeypatch.setattr(receiver, "time", types.SimpleNamespace(perf_counter=lambda: wall[0]))
    rx = DepthImageReceiver(CAMERA, POLL, "CAM", wall_clock=True)
    logging.disable(logging.WARNING)
    try:
        for run in range(2):
            sim = Simulator(rx)
            c = sim.get_mutable_context()
            assert c.num_abstract_states() == 0
            assert np.isnan(
                HeldFrame(*c.get_discrete_state(rx._groups["frame"]).value()).wall_arrival
            )
            rx.GetInputPort("lcmt_image_array").FixValue(c, lcmt_image_array())
            sim.AdvanceTo(0.01)
            assert rx._status(c).stale == 0.0, run  # the start was an arrival
            wall[0] += 1.0  # no frame for a wall second: an outage
            sim.AdvanceTo(0.02)
            assert rx._status(c).stale == 1.0 and rx._status(c).outages == 1.0, run
    finally:
        logging.disable(logging.NOTSET)


# ---------------------------------------------------------------- DepthSensor

SW, SH = 24, 18


class _Scene(LeafSystem):
    """A depth image that is a function of the time it is rendered at: in and out of the
    valid range, no return (inf), NaN, 0; now and then of the wrong size."""

    def __init__(self, seed):
        super().__init__()
        self._seed = seed
        self.DeclareAbstractOutputPort(
            "image", lambda: AbstractValue.Make(ImageDepth32F(SW, SH)), self._calc
        )

    def _calc(self, context, output):
        rng = np.random.default_rng([self._seed, round(context.get_time() * 1e9)])
        w = SW + 1 if rng.random() < 0.1 else SW
        z = rng.uniform(0.3, 5.0, (SH, w)).astype(np.float32)
        special = rng.random((SH, w))
        z[special < 0.05] = np.inf
        z[(special >= 0.05) & (special < 0.08)] = np.nan
        z[(special >= 0.08) & (special < 0.1)] = 0.0
        img = ImageDepth32F(w, SH)
        np.asarray(img.mutable_data)[:, :, 0] = z
        output.set_value(img)


def _random_camera(rng, **changes) -> CameraConfig:
    """Every fault, at random: noise, pixel dropout, dropped frames, blind windows, a
    latency of 0-3 frames."""
    blind = [[a, a + float(rng.uniform(0.0, 0.1))] for a in rng.uniform(0.0, 1.0, 2)]
    camera = dict(
        width=SW,
        height=SH,
        noise=bool(rng.random() < 0.7),
        pixel_dropout=float(rng.choice([0.0, rng.uniform(0.0, 0.5)])),
        frame_drop=float(rng.choice([0.0, rng.uniform(0.0, 0.5)])),
        latency_frames=int(rng.integers(0, 4)),
        seed=int(rng.integers(0, 2**63)),
        blind=blind if rng.random() < 0.6 else [],
    )
    return CameraConfig(**{**camera, **changes})


def _sensors(cameras, seed):
    """A simulator of one scene seen by a DepthSensor per camera, and the sensors."""
    b = DiagramBuilder()
    scene = b.AddSystem(_Scene(seed))
    sensors = [b.AddSystem(DepthSensor(c)) for c in cameras]
    for s in sensors:
        b.Connect(scene.get_output_port(), s.GetInputPort("depth_image_in"))
    return Simulator(b.Build()), sensors


def _outputs(sensor, root) -> tuple:
    """The sensor's three outputs in root, as bytes (bit for bit)."""
    c = sensor.GetMyContextFromRoot(root)
    image = np.array(sensor.GetOutputPort("depth_image").Eval(c).data)
    time_, status = (sensor.GetOutputPort(p).Eval(c) for p in ("capture_time", "status"))
    return image.tobytes(), np.asarray(time_).tobytes(), np.asarray(status).tobytes()


def test_a_copy_of_a_sensors_context_continues_it_bit_for_bit():
    """20 random cameras: a second sensor (another instance) given a copy of the first's
    Context after a random number of frames outputs, from then on, exactly what the first
    does: the frame held, the latency buffer and the noise generator are all in it."""
    rng = np.random.default_rng(5)
    for case in range(20):
        camera = _random_camera(rng)
        period = camera.period
        sim_a, (a,) = _sensors([camera], case)
        assert a.CreateDefaultContext().num_abstract_states() == 0
        sim_a.AdvanceTo(int(rng.integers(3, 15)) * period + 1e-4)
        sim_b, (b,) = _sensors([camera], case)
        sim_b.get_mutable_context().SetTimeStateAndParametersFrom(sim_a.get_context())
        sim_b.Initialize()
        t = sim_a.get_context().get_time()
        for _ in range(20):
            t += float(rng.uniform(0.0, 2.0 * period))
            sim_a.AdvanceTo(t)
            sim_b.AdvanceTo(t)
            assert _outputs(a, sim_a.get_context()) == _outputs(b, sim_b.get_context()), case


def test_a_latency_of_k_frames_delivers_the_same_frames_k_deliveries_later():
    """12 random cameras, each as four sensors of latency 0, 1, 2, 3 (same seed and faults):
    each delivers the latency-0 sensor's frames (capture time and image, bit for bit), its
    first k deliveries later; all capture and drop the same frames."""
    rng = np.random.default_rng(6)
    for case in range(12):
        camera = _random_camera(rng)
        sim, sensors = _sensors([dc.replace(camera, latency_frames=k) for k in range(4)], case)
        root = sim.get_context()
        delivered = [[] for _ in sensors]
        for frame in range(30):
            sim.AdvanceTo(frame * camera.period + 1e-4)
            statuses = [
                DepthSensorStatus(*s.GetOutputPort("status").Eval(s.GetMyContextFromRoot(root)))
                for s in sensors
            ]
            assert len({(x.captured, x.dropped) for x in statuses}) == 1, (case, frame)
            for k, (s, status) in enumerate(zip(sensors, statuses)):
                if status.delivered > len(delivered[k]):
                    image, time_, _ = _outputs(s, root)
                    delivered[k].append((time_, image))
        for k in range(1, 4):
            n = max(len(delivered[0]) - k, 0)
            assert delivered[k] == delivered[0][:n], (case, k)
        assert len(delivered[0]) > 3 or camera.frame_drop > 0.4, case


def test_the_noise_generators_words_are_its_state():
    """RngWords holds numpy's PCG64 state exactly (128-bit state and increment, the
    buffered half of a 64-bit draw): the generator rebuilt from them draws the same."""
    for seed in (0, 1, 2**63 - 1, 12345):
        rng = np.random.Generator(np.random.PCG64(seed))
        for _ in range(3):
            rng.integers(0, 2**32, 3, dtype=np.uint32)  # leaves a buffered half
            words = RngWords.of(rng.bit_generator.state)
            again = np.random.Generator(np.random.PCG64())
            again.bit_generator.state = RngWords(*np.asarray(words, float)).state()
            assert again.bit_generator.state == rng.bit_generator.state
            assert np.array_equal(
                again.integers(0, 2**32, 5, dtype=np.uint32),
                rng.integers(0, 2**32, 5, dtype=np.uint32),
            )
            rng.standard_normal(7)
