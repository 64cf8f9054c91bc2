"""ObstacleExtractor: the obstacle point(s) closest to the arm, from each depth frame."""

from __future__ import annotations

import logging
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from srs_drake.core.obstacle_memory import FrontEndParams
from srs_drake.core.perception import (
    ArmCapsules,
    CameraConfig,
    CameraIntrinsics,
    ExtractorParams,
    NearFilter,
    camera_points,
    nearest_clusters,
)
from srs_drake.systems.callback_timing import timed

_log = logging.getLogger(__name__)

# The extractor processes each frame this long after the camera captured it (s), so that
# it works on the newest one; the event-triggered RVG runs after it.
EXTRACTION_OFFSET = 1e-3


class ExtractorStatus(NamedTuple):
    """The fields of the extractor's status port, in port order."""

    frames: float  # frames processed
    bad_frames: float  # frames of the wrong type or size
    frames_with_obstacle: float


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
        - depth_image_1 (with more_cameras)
        - arm_state
        output_ports:
        - obstacle_points
        - obstacle_found
        - obstacle_distance
        - status

    obstacle_points is 3 k (world frame), obstacle_found and obstacle_distance k (k =
    num_points); arm_state is [q, v] (14); status has the fields of ExtractorStatus. The
    period and valid depth range are the camera's (CameraConfig); capsule_radii (base,
    upper arm, forearm, hand) are the arm's, from its collision geometry; link_capsules
    (a function of q giving perception.ArmCapsules, e.g. ArmGeometry.link_capsules() of a
    mesh arm) replaces those four capsules; surface_distance (a function of q and points
    giving their distances to the arm's collision geometry, ArmGeometry.surface_distance)
    switches the near self-filter on, with the numbers of front_end (FrontEndParams, the
    scenario's front_end section: their one home; its defaults if None). boxes: the
    scenario's static boxes (their pixels are the known world, not an obstacle).

    more_cameras: further cameras, each (intrinsics, R_WC, p_WC, CameraConfig), with an
    input port depth_image_k (k = 1, 2, ...) each; every image is filtered of the arm and
    the known world on its own, and their points are fused in the world frame before the
    clusters are formed. The cameras are synchronised: they share the first one's period.

    With poll > 0 (frames that arrive when they arrive, over LCM from a camera of its
    own) the extractor checks every poll seconds instead and processes each new frame
    once, when its `capture_time` input changes; the `frame_time` output is the capture
    time of the frame it processed last (for the tracker).
    """

    def __init__(
        self,
        arm,
        intrinsics: CameraIntrinsics,
        R_WC,
        p_WC,
        camera: CameraConfig | None = None,
        params: ExtractorParams | None = None,
        num_points: int = 1,
        capsule_radii=None,
        link_capsules=None,
        surface_distance=None,
        poll: float = 0.0,
        front_end: FrontEndParams | None = None,
        boxes=(),
        more_cameras=(),
    ):
        super().__init__()
        self._arm = arm
        self._intr = intrinsics
        self._R_WC = np.asarray(R_WC, float)
        self._p_WC = np.asarray(p_WC, float)
        self._camera = camera or CameraConfig()
        self._boxes = tuple(boxes)
        self._views = [(intrinsics, self._R_WC, self._p_WC, self._camera)] + [
            (i, np.asarray(R, float), np.asarray(p, float), c) for i, R, p, c in more_cameras
        ]
        for _, _, _, c in self._views[1:]:
            if c.period != self._camera.period:
                raise ValueError(
                    f"the cameras must share one period, got {c.period} and {self._camera.period}"
                )
        self._params = params or ExtractorParams()
        self._k = int(num_points)
        if self._k < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        self._radii = capsule_radii
        self._link_capsules = link_capsules
        self._surface = surface_distance
        self._front_end = front_end or FrontEndParams()
        self._p_W_base = arm.p_WB.copy()
        self._warned = set()
        k = self._k
        self._groups = {
            "points": self.DeclareDiscreteState(BasicVector(np.zeros(3 * k))),
            "found": self.DeclareDiscreteState(BasicVector(np.zeros(k))),
            "distance": self.DeclareDiscreteState(BasicVector(np.full(k, np.inf))),
            "status": self.DeclareDiscreteState(
                BasicVector(np.zeros(len(ExtractorStatus._fields)))
            ),
        }
        self._depth = [
            self.DeclareAbstractInputPort(
                "depth_image" if k == 0 else f"depth_image_{k}",
                AbstractValue.Make(ImageDepth32F(intr.width, intr.height)),
            )
            for k, (intr, _, _, _) in enumerate(self._views)
        ]
        self._arm_state = self.DeclareVectorInputPort("arm_state", 14)
        if poll > 0.0:
            self._capture = self.DeclareVectorInputPort("capture_time", 1)
            self._frame = self.DeclareDiscreteState(BasicVector([-np.inf]))
            self.DeclarePeriodicDiscreteUpdateEvent(float(poll), 0.0, self._on_poll)
            self.DeclareStateOutputPort("frame_time", self._frame)
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(
                float(self._camera.period), EXTRACTION_OFFSET, self._update
            )
        for port, group in (
            ("obstacle_points", "points"),
            ("obstacle_found", "found"),
            ("obstacle_distance", "distance"),
            ("status", "status"),
        ):
            self.DeclareStateOutputPort(port, self._groups[group])

    @property
    def params(self) -> ExtractorParams:
        return self._params

    @property
    def near_filter(self) -> tuple[float, float] | None:
        """(near_margin, link_distance) of the near self-filter, None when it is off: what
        a scenario's front_end section set, to check that it reached the extraction."""
        if self._surface is None:
            return None
        return self._front_end.near_margin, self._front_end.link_distance

    def _warn_once(self, kind: str, message: str) -> None:
        if kind not in self._warned:
            self._warned.add(kind)
            _log.warning("ObstacleExtractor: %s; treated as no obstacle", message)

    def depth_array(self, image, intrinsics: CameraIntrinsics | None = None) -> np.ndarray | None:
        """The (h, w) depth array of a frame (of the first camera, or of the camera with
        these intrinsics), or None (with one warning) if unusable."""
        intr = intrinsics or self._intr
        if not isinstance(image, ImageDepth32F):
            self._warn_once(
                "type", f"the depth image is a {type(image).__name__}, not ImageDepth32F"
            )
            return None
        if (image.width(), image.height()) != (intr.width, intr.height):
            self._warn_once(
                "size",
                f"the depth image is {image.width()}x{image.height()}, "
                f"not {intr.width}x{intr.height}",
            )
            return None
        return np.asarray(image.data)[:, :, 0]

    def extract(self, depth: np.ndarray, q) -> tuple[np.ndarray, np.ndarray]:
        """The extraction on one depth array of the first camera with the arm at q."""
        return self.extract_all([depth], q)

    def extract_all(self, depths, q) -> tuple[np.ndarray, np.ndarray]:
        """The extraction on one depth array per camera (None: that camera gave no usable
        frame) with the arm at q (as the update does): each camera's points filtered on
        their own, then fused."""
        if self._link_capsules is not None:
            capsules = self._link_capsules(q)
        else:
            capsules = ArmCapsules.from_points(self._arm.points(q), self._p_W_base, self._radii)
        near = None
        if self._surface is not None:

            def exact(points):
                return self._surface(q, points)

            fe = self._front_end
            near = NearFilter(fe.near_margin, fe.link_distance, exact)
        parts = [
            camera_points(depth, intr, R, p, capsules, self._params, cam, near, self._boxes)
            for depth, (intr, R, p, cam) in zip(depths, self._views)
            if depth is not None
        ]
        if len(parts) == 1:
            p_W, dist = parts[0]
        else:
            p_W = np.concatenate([p for p, _ in parts]) if parts else np.zeros((0, 3))
            dist = np.concatenate([d for _, d in parts]) if parts else np.zeros(0)
        return nearest_clusters(p_W, dist, self._params, self._k)

    def _on_poll(self, context, discrete_state):
        t = float(self._capture.Eval(context)[0])
        if not np.isfinite(t) or t == context.get_discrete_state(self._frame)[0]:
            return
        discrete_state.get_mutable_vector(self._frame).SetFromVector([t])
        self._update(context, discrete_state)

    @timed
    def _update(self, context, discrete_state):
        status = ExtractorStatus(*context.get_discrete_state(self._groups["status"]).value())
        frames, bad, with_obstacle = (
            status.frames + 1,
            status.bad_frames,
            status.frames_with_obstacle,
        )
        q = np.asarray(self._arm_state.Eval(context))[:7]
        depths = [
            self.depth_array(port.Eval(context), view[0])
            for port, view in zip(self._depth, self._views)
        ]
        points, dists = np.zeros((0, 3)), np.zeros(0)
        if any(depth is None for depth in depths):
            bad += 1
        for k, depth in enumerate(depths):
            if depth is not None and (not np.isfinite(depth).any() or not depth.any()):
                self._warn_once("empty", "a depth frame has no valid pixel (all NaN, inf or 0)")
                depths[k] = None
        if any(depth is not None for depth in depths) and np.all(np.isfinite(q)):
            points, dists = self.extract_all(depths, q)
        k, n = self._k, points.shape[0]
        p, found, distance = np.zeros(3 * k), np.zeros(k), np.full(k, np.inf)
        p[0 : 3 * n] = points.ravel()
        found[0:n] = 1.0
        distance[0:n] = dists
        if n:
            with_obstacle += 1
        g = self._groups
        discrete_state.set_value(g["points"], p)
        discrete_state.set_value(g["found"], found)
        discrete_state.set_value(g["distance"], distance)
        discrete_state.set_value(g["status"], [frames, bad, with_obstacle])
