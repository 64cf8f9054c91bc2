"""DepthSensor: a Kinect-like 30 Hz sample-and-hold of a rendered depth image."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from srs_drake.core.perception import CameraConfig, kinect_axial_sigma
from srs_drake.systems.callback_timing import record, timed
from srs_drake.systems.named_state import NamedGroups


class DepthSensorStatus(NamedTuple):
    """The fields of the sensor's status port, in port order (counts since the start)."""

    captured: float
    dropped: float
    delivered: float


class RngWords(NamedTuple):
    """The noise generator's PCG64 state as a discrete state group: its 128-bit state and
    increment as four 32-bit words each (low word first; exact in float64), and the
    buffered half of a 64-bit draw."""

    state0: float
    state1: float
    state2: float
    state3: float
    inc0: float
    inc1: float
    inc2: float
    inc3: float
    has_uint32: float
    uinteger: float

    @classmethod
    def of(cls, state: dict) -> RngWords:
        """The words of numpy's bit_generator.state (a dict of Python ints, which
        discrete state cannot hold as they are)."""
        words = []
        for key in ("state", "inc"):
            value = int(state["state"][key])
            words += [float((value >> (32 * i)) & 0xFFFFFFFF) for i in range(4)]
        return cls(*words, float(state["has_uint32"]), float(state["uinteger"]))

    def state(self) -> dict:
        """numpy's bit_generator.state again, bit for bit."""

        def join(words):
            return sum(int(w) << (32 * i) for i, w in enumerate(words))

        return {
            "bit_generator": "PCG64",
            "state": {"state": join(self[0:4]), "inc": join(self[4:8])},
            "has_uint32": int(self.has_uint32),
            "uinteger": int(self.uinteger),
        }


class DepthSensor(NamedGroups, LeafSystem):
    """Samples the rendered depth image every period (30 Hz) and holds it, with the
    Kinect v1's valid range (0.8-4.0 m; outside it, or where the renderer saw nothing, a
    pixel reads 0 = no return) and optional axial noise, pixel dropouts, dropped frames,
    blind windows (every pixel 0) and a latency of k frames (all seeded). It outputs the
    image and the time it was captured, so downstream systems and the timing analysis
    know how old a frame is.
    Rendering happens only when this system samples its input.

    State: named discrete groups, all of it in the Context (nothing changes outside it):
    "image" (the frame held, row-major), "time" (its capture time), "status"
    (DepthSensorStatus), "rng" (the noise generator's PCG64 state, RngWords) and, with a
    latency of k frames, "pending_times" and "pending_images" (the k frames captured but
    not yet delivered, oldest first; NaN times are empty slots). Every pixel is a float32
    value held exactly in float64. A 640x480 frame is 2.4 MB of float64, which Drake
    copies twice per update: the update takes about 1 ms without latency and 3 ms with a
    latency of 3 frames, against 10-25 ms for the render. The update is unrestricted so
    that a system sampling this one at the same instant (the depth image publisher) sees
    the new frame, as Drake applies unrestricted updates before discrete ones.

    .. pydrake_system::

        name: DepthSensor
        input_ports:
        - depth_image_in
        output_ports:
        - depth_image
        - capture_time
        - status

    status has the fields of DepthSensorStatus. The image size, rate, valid range and
    faults are those of the CameraConfig.
    """

    def __init__(self, config: CameraConfig | None = None):
        super().__init__()
        self._cfg = config or CameraConfig()
        self._cfg.validate()
        self._w, self._h = int(self._cfg.width), int(self._cfg.height)
        self._k = int(self._cfg.latency_frames)
        self._in = self.DeclareAbstractInputPort(
            "depth_image_in", AbstractValue.Make(ImageDepth32F(self._w, self._h))
        )
        rng = np.random.Generator(np.random.PCG64(self._cfg.seed))
        size = self._h * self._w
        initial = {
            "image": np.zeros(size),
            "time": [-math.inf],
            "status": np.zeros(len(DepthSensorStatus._fields)),
            "rng": RngWords.of(rng.bit_generator.state),
        }
        if self._k:
            initial["pending_times"] = np.full(self._k, np.nan)
            initial["pending_images"] = np.zeros(self._k * size)
        self._groups = {
            name: self.DeclareDiscreteState(BasicVector(np.asarray(x, float)))
            for name, x in initial.items()
        }
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._cfg.period, 0.0, self._update)
        self.DeclareAbstractOutputPort(
            "depth_image",
            lambda: AbstractValue.Make(ImageDepth32F(self._w, self._h)),
            self._calc_image,
            {self.discrete_state_ticket(self._groups["image"])},
        )
        self.DeclareStateOutputPort("capture_time", self._groups["time"])
        self.DeclareStateOutputPort("status", self._groups["status"])

    @property
    def config(self) -> CameraConfig:
        return self._cfg

    @timed
    def _update(self, context, state):
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = RngWords(*self._read(context, "rng")).state()
        z = self._frame(context, rng)
        status = DepthSensorStatus(*self._read(context, "status"))
        status = status._replace(captured=status.captured + 1)
        if self._cfg.frame_drop > 0.0 and rng.random() < self._cfg.frame_drop:
            status = status._replace(dropped=status.dropped + 1)  # lost: the output holds
        else:
            delivered = self._delay(context, state, context.get_time(), z)
            if delivered is not None:
                self._write(state, "time", [delivered[0]])
                self._mutable(state, "image")[:] = delivered[1].ravel()
                status = status._replace(delivered=status.delivered + 1)
        self._write(state, "status", status)
        self._write(state, "rng", RngWords.of(rng.bit_generator.state))

    def _frame(self, context, rng) -> np.ndarray:
        """The rendered image as the Kinect reads it (range, noise, dropouts, blind)."""
        cfg = self._cfg
        t0 = time.perf_counter()
        img = self._in.Eval(context)  # renders: timed for the camera, not for this system
        record("rgbd_sensor", context.get_time(), time.perf_counter() - t0)
        raw = np.array(img.data, dtype=np.float32, copy=True)
        if raw.shape[:2] != (self._h, self._w):
            raw = np.zeros((self._h, self._w), np.float32)  # wrong size: a blank frame
        z = raw.reshape(self._h, self._w)
        with np.errstate(invalid="ignore"):
            invalid = ~((z >= cfg.z_min) & (z <= cfg.z_max))
        if cfg.noise:
            # No-return pixels (inf) may become NaN here; they are invalid either way.
            with np.errstate(invalid="ignore", over="ignore"):
                z = z + (rng.standard_normal(z.shape) * kinect_axial_sigma(z)).astype(np.float32)
                invalid |= ~((z >= cfg.z_min) & (z <= cfg.z_max))
        if cfg.pixel_dropout > 0.0:
            invalid |= rng.random(z.shape) < cfg.pixel_dropout
        if cfg.is_blind(context.get_time()):
            invalid[:] = True
        return np.where(invalid, np.float32(0.0), z).astype(np.float32)

    def _delay(self, context, state, t, z):
        """The latency of k frames: (capture time, image) of the frame captured k frames
        before this one, None while fewer have been captured; the pending frames kept."""
        if not self._k:
            return t, z
        times = self._mutable(state, "pending_times")  # a copy of the context's, to update
        images = self._mutable(state, "pending_images").reshape(self._k, -1)
        n = int(np.count_nonzero(~np.isnan(times)))
        delivered = None
        if n == self._k:
            delivered = (float(times[0]), images[0].copy())
            times[:-1], images[:-1] = times[1:].copy(), images[1:].copy()
            n -= 1
        times[n], images[n] = t, z.ravel()
        return delivered

    def _calc_image(self, context, output):
        image = output.get_mutable_value()
        np.asarray(image.mutable_data)[:, :, 0] = self._read(context, "image").reshape(
            self._h, self._w
        )
