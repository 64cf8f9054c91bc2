"""DepthSensor: a Kinect-like 30 Hz sample-and-hold of a rendered depth image."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from srs_drake.core.perception import CameraConfig, kinect_axial_sigma
from srs_drake.systems.callback_timing import record, timed


class DepthSensorStatus(NamedTuple):
    """The fields of the sensor's status port, in port order (counts since the start)."""

    captured: float
    dropped: float
    delivered: float


class DepthSensor(LeafSystem):
    """Samples the rendered depth image every period (30 Hz) and holds it, with the
    Kinect v1's valid range (0.8-4.0 m; outside it, or where the renderer saw nothing, a
    pixel reads 0 = no return) and optional axial noise, pixel dropouts, dropped frames,
    blind windows (every pixel 0) and a latency of k frames (all seeded). It outputs the
    image and the time it was captured, so downstream systems and the timing analysis
    know how old a frame is.
    Rendering happens only when this system samples its input.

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
        self._in = self.DeclareAbstractInputPort(
            "depth_image_in", AbstractValue.Make(ImageDepth32F(self._w, self._h))
        )
        rng = np.random.Generator(np.random.PCG64(self._cfg.seed))
        initial = {
            "image": np.zeros((self._h, self._w), np.float32),
            "time": -math.inf,
            "buffer": (),
            "rng": rng.bit_generator.state,
            "captured": 0,
            "dropped": 0,
            "delivered": 0,
        }
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._cfg.period, 0.0, self._update)
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "depth_image",
            lambda: AbstractValue.Make(ImageDepth32F(self._w, self._h)),
            self._calc_image,
            deps,
        )
        self.DeclareVectorOutputPort("capture_time", 1, self._calc_time, deps)
        self.DeclareVectorOutputPort(
            "status", len(DepthSensorStatus._fields), self._calc_status, deps
        )

    @property
    def config(self) -> CameraConfig:
        return self._cfg

    @timed
    def _update(self, context, state):
        old = context.get_abstract_state(int(self._state)).get_value()
        cfg = self._cfg
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = old["rng"]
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
        z = np.where(invalid, np.float32(0.0), z).astype(np.float32)
        new = dict(old)
        new["captured"] = old["captured"] + 1
        if cfg.frame_drop > 0.0 and rng.random() < cfg.frame_drop:
            new["dropped"] = old["dropped"] + 1  # lost: never delivered, the output holds
        else:
            buffer = (old["buffer"] + ((context.get_time(), z),))[-(cfg.latency_frames + 1) :]
            new["buffer"] = buffer
            if len(buffer) == cfg.latency_frames + 1:
                new["time"], new["image"] = buffer[0]
                new["delivered"] = old["delivered"] + 1
        new["rng"] = rng.bit_generator.state
        state.get_mutable_abstract_state(int(self._state)).set_value(new)

    def _calc_image(self, context, output):
        s = context.get_abstract_state(int(self._state)).get_value()
        image = output.get_mutable_value()
        np.asarray(image.mutable_data)[:, :, 0] = s["image"]

    def _calc_time(self, context, output):
        s = context.get_abstract_state(int(self._state)).get_value()
        output.SetFromVector([s["time"]])

    def _calc_status(self, context, output):
        s = context.get_abstract_state(int(self._state)).get_value()
        output.SetFromVector([s["captured"], s["dropped"], s["delivered"]])
