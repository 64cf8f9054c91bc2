"""ProximitySpeedScale: the stop-only baseline (speed scaling near the obstacle)."""

import math

from pydrake.systems.framework import LeafSystem

from srs_drake.core.peer_settings import StopOnlyConfig, proximity_scale


class ProximitySpeedScale(LeafSystem):
    """Scales the vOTG's speed by the perceived distance to the nearest obstacle point: the
    output is min(speed_scale_in, proximity_scale(d)), d the least obstacle_distance among
    the found points (the extractor's distance to the arm's surface). It only slows or
    stops the commanded motion; it never moves the arm away. Direct feedthrough, no state.

    .. pydrake_system::

        name: ProximitySpeedScale
        input_ports:
        - speed_scale_in
        - obstacle_distance
        - obstacle_found
        output_ports:
        - speed_scale
    """

    def __init__(self, config: StopOnlyConfig | None = None, num_points: int = 1):
        super().__init__()
        config = config or StopOnlyConfig()
        config.validate()
        self._d_thr, self._s0 = float(config.d_thr), float(config.scale_at_contact)
        self._K = int(num_points)
        self._in = self.DeclareVectorInputPort("speed_scale_in", 1)
        self._d = self.DeclareVectorInputPort("obstacle_distance", num_points)
        self._found = self.DeclareVectorInputPort("obstacle_found", num_points)
        self.DeclareVectorOutputPort(
            "speed_scale",
            1,
            self._calc,
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )

    def _calc(self, context, output):  # every vOTG tick (1 kHz): plain floats
        d = self._d.Eval(context)
        found = self._found.Eval(context)
        # A NaN distance counts as contact (stop), as in proximity_scale.
        nearest = min(
            (d[k] if d[k] == d[k] else 0.0 for k in range(self._K) if found[k] > 0.5),
            default=math.inf,
        )
        scale = 1.0 if nearest == math.inf else proximity_scale(nearest, self._d_thr, self._s0)
        output.SetAtIndex(0, min(float(self._in.Eval(context)[0]), scale))
