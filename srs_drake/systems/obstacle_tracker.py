"""ObstacleTracker: the shared perception front end's memory and velocity estimator.

After the extractor has processed a frame it updates a track of each obstacle point
(core.obstacle_memory.recall) at the frame's capture time (DepthSensor's capture_time):
the points to react to (perceived, or remembered and moved with their velocity), which
of them are used and which remembered, and each point's velocity. A repeated frame (the
camera dropped one) has the old capture time and changes nothing. Every method but the
paper's `rvg` reads these, so the QP's dampers and the RVG take the same points and the
same velocities.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from srs_drake.core.obstacle_memory import FrontEndParams, Track, recall
from srs_drake.systems.callback_timing import timed
from srs_drake.systems.obstacle_extractor import EXTRACTION_OFFSET


class ObstacleTracker(LeafSystem):
    """Tracks the extractor's obstacle points from frame to frame.

    .. pydrake_system::

        name: ObstacleTracker
        input_ports:
        - obstacle_points
        - obstacle_found
        - capture_time
        output_ports:
        - points
        - used
        - remembered
        - velocity

    points (3 k): perceived or remembered; used (k): 1 where a point is perceived or
    remembered; remembered (k): 1 where it is remembered only; velocity (3 k, m/s).
    It runs once per new capture_time: at the frame period after the extractor, or with
    poll > 0 every poll seconds (a polling extractor's frame_time as capture_time).
    """

    def __init__(
        self, params: FrontEndParams, num_points: int, frame_period: float, poll: float = 0.0
    ):
        super().__init__()
        params.validate()
        self._p, self._k = params, int(num_points)
        k = self._k
        self._groups = {
            "last": self.DeclareDiscreteState(BasicVector(np.zeros(3 * k))),
            "velocity": self.DeclareDiscreteState(BasicVector(np.zeros(3 * k))),
            "seen": self.DeclareDiscreteState(BasicVector(np.full(k, -np.inf))),
            "points": self.DeclareDiscreteState(BasicVector(np.zeros(3 * k))),
            "used": self.DeclareDiscreteState(BasicVector(np.zeros(k))),
            "remembered": self.DeclareDiscreteState(BasicVector(np.zeros(k))),
            "frame": self.DeclareDiscreteState(BasicVector([-np.inf])),
        }
        self._points = self.DeclareVectorInputPort("obstacle_points", 3 * k)
        self._found = self.DeclareVectorInputPort("obstacle_found", k)
        self._time = self.DeclareVectorInputPort("capture_time", 1)
        if poll > 0.0:  # half a poll after a polling extractor's (its frame_time in)
            self.DeclarePeriodicDiscreteUpdateEvent(float(poll), 0.5 * poll, self._update)
        else:  # after the extractor's update, before the event-triggered RVG's
            offset = 1.5 * EXTRACTION_OFFSET
            self.DeclarePeriodicDiscreteUpdateEvent(float(frame_period), offset, self._update)
        for name in ("points", "used", "remembered", "velocity"):
            self.DeclareStateOutputPort(name, self._groups[name])

    def _value(self, context, name):
        return np.array(context.get_discrete_state(self._groups[name]).value())

    @timed
    def _update(self, context, state):
        t = float(self._time.Eval(context)[0])
        if not np.isfinite(t) or t == self._value(context, "frame")[0]:
            return  # no new frame
        k, p = self._k, self._p
        found = np.asarray(self._found.Eval(context)) > 0.5
        points = np.asarray(self._points.Eval(context), float).reshape(k, 3)
        track = Track(
            self._value(context, "last").reshape(k, 3),
            self._value(context, "velocity").reshape(k, 3),
            self._value(context, "seen"),
        )
        points = np.where(found[:, None] & np.isfinite(points), points, 0.0)
        r = recall(track, t, points, found, p.memory_time, p.extrapolation_time, p.velocity_filter)
        g = self._groups
        state.set_value(g["last"], r.track.last.ravel())
        state.set_value(g["velocity"], r.track.velocity.ravel())
        state.set_value(g["seen"], r.track.t_seen)
        state.set_value(g["points"], r.points.ravel())
        state.set_value(g["used"], r.used.astype(float))
        state.set_value(g["remembered"], r.remembered.astype(float))
        state.set_value(g["frame"], [t])
