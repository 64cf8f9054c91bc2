"""DepthImageReceiver: depth frames from LCM for the extractor, with a camera watchdog."""

from __future__ import annotations

import logging
import math
import time
from typing import NamedTuple

import numpy as np
from drake import lcmt_image_array
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from srs_drake.core.perception import CameraConfig
from srs_drake.plant.lcm_messages import MessageError, decode_depth
from srs_drake.systems.named_state import NamedGroups

_log = logging.getLogger("srs_drake")

# The camera watchdog: no frame for this many camera periods is an outage.
STALE_PERIODS = 3


class ReceiverStatus(NamedTuple):
    """The fields of the receiver's status port, in port order."""

    frames: float  # frames received and decoded
    bad_frames: float  # frames that could not be used (one warning each kind)
    stale: float  # 1 while the stream is out (no frame for STALE_PERIODS periods)
    outages: float  # outages so far


class HeldFrame(NamedTuple):
    """The frame held and the clocks of the watchdog, a discrete state group in this
    order."""

    utime: float  # the frame's header.utime (-1: none yet)
    arrival: float  # when it arrived (s, this clock)
    time: float  # its capture time on this clock (s; -inf: none yet)
    good: float  # 1 if it decoded
    offset: float  # the smallest (arrival - utime) so far (s; inf: none yet)
    wall_arrival: float  # the wall time (perf_counter) of the last arrival (NaN: none yet)


class DepthImageReceiver(NamedGroups, LeafSystem):
    """Takes the newest lcmt_image_array (from an LcmSubscriberSystem, Python messages)
    every `poll` seconds and, for each new frame (a new header.utime), decodes its depth
    image (lcm_messages.decode_depth: float metres or uint16 millimetres, zlib or raw) and
    holds it with its capture time. The capture time is header.utime mapped onto this
    process's clock by the smallest (arrival - utime) seen so far, so ages and velocities
    downstream are right whatever clock the camera stamps with.

    The camera watchdog: when no frame has arrived for STALE_PERIODS camera periods (of
    simulated time, or with wall_clock=True of wall-clock time: frames arrive in real time,
    and a process that falls behind and catches up must not take its own lag for an
    outage) the
    output becomes a blank frame (every pixel "no return": nothing to react to), `stale`
    is 1 and one warning line names the outage; the next frame ends it (one line).

    State: two named discrete groups, "frame" (HeldFrame: the held frame's utime and
    times, the clock offset and the wall time of the last arrival) and "status"
    (ReceiverStatus, output as it is); small, as it is copied at every poll.

    The image is not state (a frame in the state would be copied at every poll): it is the
    decoding of the message whose utime the state holds, read from the input while that
    message is still there, else from two caches, each (utime, image) of one message
    alone: `_memo`, the newest frame decoded, and `_held`, the frame the state held when a
    newer one was decoded. A system evaluated after this one in the same poll (the
    extractor) reads the state from before the poll's update, so it asks for the held
    frame while `_memo` already holds the next one: it gets it from `_held`. (A Context
    whose frame is older than both, a clone kept aside, reads a blank image.) Also
    outside the Context: `_warned`, the kinds of bad frame already warned about (one log
    line each; never read back into the state).

    .. pydrake_system::

        name: DepthImageReceiver
        input_ports:
        - lcmt_image_array
        output_ports:
        - depth_image
        - capture_time
        - status
    """

    def __init__(
        self,
        camera: CameraConfig,
        poll: float = 1e-3,
        channel: str = "",
        wall_clock: bool = False,
    ):
        super().__init__()
        self._wall = bool(wall_clock)
        self._cfg = camera
        self._w, self._h = int(camera.width), int(camera.height)
        self._channel = channel
        self._msg = self.DeclareAbstractInputPort(
            "lcmt_image_array", AbstractValue.Make(lcmt_image_array())
        )
        # No frame yet (utime -1); the start counts as an arrival for the watchdog.
        frame = HeldFrame(-1.0, 0.0, -math.inf, 0.0, math.inf, math.nan)
        self._groups = {
            "frame": self.DeclareDiscreteState(BasicVector(list(frame))),
            "status": self.DeclareDiscreteState(len(ReceiverStatus._fields)),
        }
        # The caches (see the docstring): (utime, image) of the newest frame decoded, and
        # of the frame the state held when the newest was decoded.
        self._memo: tuple[float, np.ndarray] | None = None
        self._held: tuple[float, np.ndarray] | None = None
        self._warned: set[str] = set()
        self.DeclarePeriodicDiscreteUpdateEvent(poll, 0.0, self._update)
        frame_ticket = self.discrete_state_ticket(self._groups["frame"])
        status_ticket = self.discrete_state_ticket(self._groups["status"])
        self.DeclareAbstractOutputPort(
            "depth_image",
            lambda: AbstractValue.Make(ImageDepth32F(self._w, self._h)),
            self._calc_image,
            {frame_ticket, status_ticket, self._msg.ticket()},
        )
        self.DeclareVectorOutputPort(
            "capture_time", 1, lambda c, o: o.SetFromVector([self._frame(c).time]), {frame_ticket}
        )
        self.DeclareStateOutputPort("status", self._groups["status"])

    def _frame(self, context) -> HeldFrame:
        return HeldFrame(*self._read(context, "frame"))

    def _status(self, context) -> ReceiverStatus:
        return ReceiverStatus(*self._read(context, "status"))

    def _decode(self, msg) -> np.ndarray:
        if self._memo is None or self._memo[0] != msg.header.utime:
            self._memo = (msg.header.utime, decode_depth(msg, self._w, self._h))
        return self._memo[1]

    def _update(self, context, discrete_state):
        x, s = self._frame(context), self._status(context)
        t = context.get_time()
        msg = self._msg.Eval(context)
        utime = float(msg.header.utime)
        now = time.perf_counter()
        if math.isnan(x.wall_arrival):
            x = x._replace(wall_arrival=now)  # the start counts as an arrival
        if msg.num_images > 0 and utime != x.utime:
            if self._memo is not None and self._memo[0] == x.utime:
                self._held = self._memo  # still this poll's output, until the state moves on
            x = x._replace(utime=utime, arrival=t, wall_arrival=now)
            try:
                self._decode(msg)
            except MessageError as e:
                kind = " ".join(str(e).split(" ", 3)[:3])
                if kind not in self._warned:
                    self._warned.add(kind)
                    _log.warning("camera %s: %s; frame not used", self._channel, e)
                s = s._replace(bad_frames=s.bad_frames + 1)
                x = x._replace(good=0.0)
            else:
                offset = min(x.offset, t - utime * 1e-6)
                x = x._replace(offset=offset, time=utime * 1e-6 + offset, good=1.0)
                s = s._replace(frames=s.frames + 1)
                if s.stale:
                    _log.warning(
                        "camera %s: depth frames again at t=%.3f s; reacting", self._channel, t
                    )
                    s = s._replace(stale=0.0)
        silent = now - x.wall_arrival if self._wall else t - x.arrival
        if not s.stale and silent > STALE_PERIODS * self._cfg.period + 1e-9:
            since = "since the start" if s.frames == 0 else f"for {silent:.3f} s"
            _log.warning(
                "camera %s: no depth frame %s (%d camera periods): holding the task pose, "
                "not reacting",
                self._channel,
                since,
                STALE_PERIODS,
            )
            s = s._replace(stale=1.0, outages=s.outages + 1)
        discrete_state.get_mutable_vector(self._groups["frame"]).SetFromVector(x)
        discrete_state.get_mutable_vector(self._groups["status"]).SetFromVector(s)

    def _calc_image(self, context, output):
        x, s = self._frame(context), self._status(context)
        data = np.asarray(output.get_mutable_value().mutable_data)[:, :, 0]
        data[:] = 0.0
        if s.stale or not x.good:
            return
        msg = self._msg.Eval(context)
        if float(msg.header.utime) == x.utime:
            try:
                data[:] = self._decode(msg)
            except MessageError:
                pass
        else:
            for cached in (self._memo, self._held):
                if cached is not None and cached[0] == x.utime:
                    data[:] = cached[1]
                    break
