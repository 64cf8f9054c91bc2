"""DepthImagePublisher: each new depth frame over LCM, compressed, stamped with its capture
time."""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from srs_drake.plant.lcm_messages import encode_depth


class DepthImagePublisher(LeafSystem):
    """Publishes every frame DepthSensor delivers (a new capture_time) as an
    lcmt_image_array on `channel`, zlib-compressed uint16 millimetres, header.utime = the
    capture time (us) — what a depth camera's driver does. Outage windows [[start, end],
    ...] (s of the `clock` input, the experiment's time) publish nothing: the stream
    stops, as when a camera's cable is pulled. With wall_stamps=True a frame is stamped
    with the wall-clock time it is sent (the render then counts as the camera's latency),
    for a camera process that may fall behind real time. Drake's ImageToLcmImageArrayT stamps the
    publish time instead and cannot skip a frame, hence this system.

    .. pydrake_system::

        name: DepthImagePublisher
        input_ports:
        - depth_image
        - capture_time
        - clock
        output_ports:
        - status

    status: [frames published, frames withheld by an outage].
    """

    def __init__(
        self,
        lcm,
        channel: str,
        width: int,
        height: int,
        period: float,
        outages=(),
        wall_stamps: bool = False,
    ):
        super().__init__()
        self._wall = bool(wall_stamps)
        self._lcm, self._channel = lcm, channel
        self._outages = [tuple(map(float, w)) for w in outages]
        self._image = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(width, height))
        )
        self._capture = self.DeclareVectorInputPort("capture_time", 1)
        self._clock = self.DeclareVectorInputPort("clock", 1)
        self._last = self.DeclareDiscreteState(BasicVector([-np.inf]))
        self._status = self.DeclareDiscreteState(BasicVector([0.0, 0.0]))
        # At the frame's own time: DepthSensor's update at the same time comes first.
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._publish)
        self.DeclareStateOutputPort("status", self._status)

    def _publish(self, context, discrete_state):
        t_capture = float(self._capture.Eval(context)[0])
        if not np.isfinite(t_capture) or t_capture == context.get_discrete_state(self._last)[0]:
            return
        discrete_state.get_mutable_vector(self._last).SetFromVector([t_capture])
        published, withheld = context.get_discrete_state(self._status).value()
        t = float(self._clock.Eval(context)[0])
        if any(a <= t < b for a, b in self._outages):
            withheld += 1
        else:
            depth = np.asarray(self._image.Eval(context).data)[:, :, 0]
            stamp = time.monotonic() if self._wall else t_capture
            msg = encode_depth(depth, round(stamp * 1e6), millimetres=True)
            self._lcm.Publish(self._channel, msg.encode(), t_capture)
            published += 1
        discrete_state.get_mutable_vector(self._status).SetFromVector([published, withheld])
