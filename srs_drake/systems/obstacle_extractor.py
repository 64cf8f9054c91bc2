"""ObstacleExtractor: the obstacle point(s) closest to the arm, from each depth frame."""

from __future__ import annotations

import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from srs_drake.core.callback_timing import timed
from srs_drake.core.perception import (
    ArmCapsules,
    CameraIntrinsics,
    ExtractorParams,
    extract_obstacles,
)

_log = logging.getLogger(__name__)


class ObstacleExtractor(LeafSystem):
    """Back-projects each depth frame with the camera intrinsics and pose, drops invalid
    pixels, the static scene (outside the workspace box) and the arm's own pixels (within
    its capsules plus a margin, from the measured joint positions), and reports the
    obstacle point nearest to the arm, its distance to the arm and a found flag; with
    num_clusters = k, the nearest point of each of the k closest clusters. Periodic at
    the camera rate, offset 1 ms after the frame so it processes the newest one. A
    frame of the wrong type or size is treated as no obstacle, with one warning.

    .. pydrake_system::

        name: ObstacleExtractor
        input_ports:
        - depth_image
        - arm_state
        output_ports:
        - obstacle_points
        - obstacle_found
        - obstacle_distance
        - status

    obstacle_points is 3 k (world frame), obstacle_found and obstacle_distance k;
    arm_state is [q, v] (14); status is [frames processed, bad frames, frames with an
    obstacle].
    """

    def __init__(
        self,
        arm,
        intrinsics: CameraIntrinsics,
        R_WC,
        p_WC,
        params: ExtractorParams | None = None,
        period: float = 1.0 / 30.0,
        offset: float = 1e-3,
    ):
        super().__init__()
        self._arm = arm
        self._intr = intrinsics
        self._R_WC = np.asarray(R_WC, float)
        self._p_WC = np.asarray(p_WC, float)
        self._params = params or ExtractorParams()
        self._k = self._params.num_clusters
        self._p_W_base = arm.p_WB.copy()
        self._warned = set()
        k = self._k
        x0 = np.concatenate([np.zeros(3 * k), np.zeros(k), np.full(k, np.inf), np.zeros(3)])
        self._n = x0.size
        self._state = self.DeclareDiscreteState(BasicVector(x0))
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(intrinsics.width, intrinsics.height))
        )
        self._arm_state = self.DeclareVectorInputPort("arm_state", 14)
        self.DeclarePeriodicDiscreteUpdateEvent(float(period), float(offset), self._update)
        xd = {self.xd_ticket()}
        for name, a, b in (
            ("obstacle_points", 0, 3 * k),
            ("obstacle_found", 3 * k, 4 * k),
            ("obstacle_distance", 4 * k, 5 * k),
            ("status", 5 * k, 5 * k + 3),
        ):
            self.DeclareVectorOutputPort(name, b - a, self._slice(a, b), xd)

    @property
    def params(self) -> ExtractorParams:
        return self._params

    def _slice(self, a, b):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(self._state).value()[a:b])

        return calc

    def _warn_once(self, kind: str, message: str) -> None:
        if kind not in self._warned:
            self._warned.add(kind)
            _log.warning("ObstacleExtractor: %s; treated as no obstacle", message)

    def depth_array(self, image) -> np.ndarray | None:
        """The (h, w) depth array of a frame, or None (with one warning) if unusable."""
        if not isinstance(image, ImageDepth32F):
            self._warn_once(
                "type", f"the depth image is a {type(image).__name__}, not ImageDepth32F"
            )
            return None
        if (image.width(), image.height()) != (self._intr.width, self._intr.height):
            self._warn_once(
                "size",
                f"the depth image is {image.width()}x{image.height()}, "
                f"not {self._intr.width}x{self._intr.height}",
            )
            return None
        return np.asarray(image.data)[:, :, 0]

    def extract(self, depth: np.ndarray, q) -> tuple[np.ndarray, np.ndarray]:
        """The extraction on one depth array with the arm at q (as the update does)."""
        capsules = ArmCapsules.from_points(self._arm.points(q), self._p_W_base)
        return extract_obstacles(depth, self._intr, self._R_WC, self._p_WC, capsules, self._params)

    @timed
    def _update(self, context, discrete_state):
        x = np.array(context.get_discrete_state(self._state).value())
        k = self._k
        x[5 * k] += 1
        q = np.asarray(self._arm_state.Eval(context))[:7]
        depth = self.depth_array(self._depth.Eval(context))
        points, dists = np.zeros((0, 3)), np.zeros(0)
        if depth is None:
            x[5 * k + 1] += 1
        elif not np.isfinite(depth).any() or not depth.any():
            self._warn_once("empty", "a depth frame has no valid pixel (all NaN, inf or 0)")
        elif np.all(np.isfinite(q)):
            points, dists = self.extract(depth, q)
        n = points.shape[0]
        x[0 : 3 * k] = 0.0
        x[3 * k : 4 * k] = 0.0
        x[4 * k : 5 * k] = np.inf
        x[0 : 3 * n] = points.ravel()
        x[3 * k : 3 * k + n] = 1.0
        x[4 * k : 4 * k + n] = dists
        if n:
            x[5 * k + 2] += 1
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)
