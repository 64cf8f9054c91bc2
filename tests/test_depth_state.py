"""DepthImageReceiver's image output is always the image of the frame its state holds, as
a system polled at the same instants and evaluated after it (the obstacle extractor) reads
it: the decoded image of the held message, or blank when no frame is held, the held frame
could not be used, or the stream is out. Frames that come in bursts (the next one within a
poll of the last) must not blank the held one."""

from __future__ import annotations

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
from srs_drake.systems.depth_image_receiver import DepthImageReceiver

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
        state = dict(
            zip(
                receiver._STATE,
                self._rx.GetMyContextFromRoot(self.root).get_discrete_state(0).value(),
            )
        )
        msg = self._sub.get_output_port().Eval(self._sub.GetMyContextFromRoot(self.root))
        image = np.array(self._img.Eval(context).data)[:, :, 0]
        self.seen.append((context.get_time(), state, int(msg.header.utime), image))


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
        state = dict(zip(receiver._STATE, c.get_discrete_state(0).value()))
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
