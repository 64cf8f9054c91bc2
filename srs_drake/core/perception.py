"""Depth image to obstacle points: back-projection, static-scene and self-filtering, the
point nearest to the arm, k nearest clusters, the Kinect v1 noise model, and exact
primitive distances for the ground-truth clearance.

The per-pixel pass (range, workspace box, world point, distance to the arm's capsules) is
one loop compiled by numba (`_workspace_points`): as numpy it made about ten passes over
the 300,000 pixels of a 640x480 frame and cost most of the extraction; compiled it makes
one. What follows it (the self-filter, the clusters) works on the few thousand points
that survive, in numpy.

The self-filter is geometric: points within each arm segment's radius plus a margin of
the segment (a capsule around S-E, E-W, W-T and the base column), computed from the
measured joint state. Unlike a label image this works on a real sensor too.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

from srs_drake.core.checks import Parameters

__all__ = [
    "ArmCapsules",
    "CameraConfig",
    "CameraIntrinsics",
    "ExtractorParams",
    "NearFilter",
    "extract_obstacles",
    "kinect_axial_sigma",
    "look_at",
]


@dataclass
class CameraConfig(Parameters):
    """The depth camera: where it is, its image, its rate and its Kinect v1 sensor model.
    Defaults: the paper's Kinect, 1.85 m from the base horizontally and 1 m high, looking
    at the arm's workspace, 640x480 with a 43 degree vertical field of view, 30 Hz, valid
    from 0.8 to 4.0 m. Every fault is off by default and seeded when on."""

    position: list[float] = field(default_factory=lambda: [1.85, 0.0, 1.0])  # p_WC (m)
    target: list[float] = field(default_factory=lambda: [0.35, 0.0, 0.65])  # looked at (m)
    width: int = 640
    height: int = 480
    fov_y_deg: float = 43.0
    period: float = 1.0 / 30.0  # frame period (s)
    z_min: float = 0.8  # valid range (m); outside it a pixel reads 0 (no return)
    z_max: float = 4.0
    noise: bool = False  # axial noise sigma_z = 0.0012 + 0.0019 (z - 0.4)^2
    pixel_dropout: float = 0.0  # probability that a pixel reads 0
    frame_drop: float = 0.0  # probability that a frame is lost (the output holds)
    latency_frames: int = 0  # the output is the frame captured k periods earlier
    seed: int = 0
    # Blind windows [[start, end], ...] (s): a frame captured in one reads no return at
    # every pixel (the obstacle hidden from the camera; a fault for tests and scenarios).
    blind: list[list[float]] = field(default_factory=list)
    # On a real arm: the LCM channel of the camera's lcmt_image_array messages (depth as
    # float metres or uint16 millimetres; intrinsics and pose are the fields above).
    channel: str = "DRAKE_RGBD_CAMERA_IMAGES"

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""

        self.require(
            len(self.position) == 3 and len(self.target) == 3,
            "position",
            "and target need 3 numbers",
        )
        self.require(self.width > 0 and self.height > 0, "width", "and height must be > 0")
        self.require(
            0.0 < self.fov_y_deg < 180.0, "fov_y_deg", f"must be in (0, 180), got {self.fov_y_deg}"
        )
        self.require(self.period > 0.0, "period", f"must be > 0, got {self.period}")
        self.require(
            0.0 < self.z_min < self.z_max,
            "z_min",
            f"must satisfy 0 < z_min < z_max, got {self.z_min}, {self.z_max}",
        )
        for name in ("pixel_dropout", "frame_drop"):
            self.require(0.0 <= getattr(self, name) < 1.0, name, "must be in [0, 1)")
        ok = int(self.latency_frames) == self.latency_frames and self.latency_frames >= 0
        self.require(ok, "latency_frames", "must be a whole number >= 0")
        for i, w in enumerate(self.blind):
            ok = len(w) == 2 and all(math.isfinite(x) for x in w) and w[0] <= w[1]
            self.require(ok, f"blind[{i}]", f"must be [start, end] with start <= end, got {w}")

    def is_blind(self, t: float) -> bool:
        """Whether a frame captured at time t falls in a blind window."""
        return any(a <= t <= b for a, b in self.blind)

    @property
    def fov_y(self) -> float:
        """The vertical field of view (rad)."""
        return math.radians(self.fov_y_deg)


@dataclass(frozen=True)
class CameraIntrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov_y(cls, width: int, height: int, fov_y: float) -> "CameraIntrinsics":
        """Square pixels, principal point at the centre (Drake's CameraInfo(w, h, fov_y))."""
        f = 0.5 * height / math.tan(0.5 * fov_y)
        return cls(width, height, f, f, 0.5 * width - 0.5, 0.5 * height - 0.5)

    @classmethod
    def from_camera_info(cls, info) -> "CameraIntrinsics":
        return cls(
            info.width(),
            info.height(),
            info.focal_x(),
            info.focal_y(),
            info.center_x(),
            info.center_y(),
        )


def look_at(p_WC, p_WTarget, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """R_WC of a camera at p_WC looking at p_WTarget (+z forward, +x right, +y down)."""
    z = np.asarray(p_WTarget, float) - np.asarray(p_WC, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("the camera looks along its up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def kinect_axial_sigma(z):
    """Kinect v1 axial noise, sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 m (Nguyen et al.)."""
    z = np.asarray(z, float)
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


# ---------------------------------------------------------------- arm capsules

# Capsule radii (base column, upper arm, forearm, hand) of the shipped models: the largest
# collision primitive on each segment (m).
SHIPPED_CAPSULE_RADII = (0.085, 0.075, 0.07, 0.065)


@dataclass(frozen=True)
class ArmCapsules:
    """The arm as capsules (a_i, b_i, r_i) in the world frame, from its points."""

    a: np.ndarray  # (n, 3)
    b: np.ndarray  # (n, 3)
    r: np.ndarray  # (n,)

    @classmethod
    def from_points(cls, pts, p_W_base=(0.0, 0.0, 0.0), radii=None) -> "ArmCapsules":
        """Capsules base-S, S-E, E-W, W-T with `radii` (4 numbers, m): those of the arm's
        collision geometry (plant.arm_geometry.ArmGeometry.capsule_radii); the default
        covers the shipped models."""
        S, E, W, T = (np.asarray(pts[k], float) for k in ("S", "E", "W", "T"))
        base = np.asarray(p_W_base, float)
        a = np.array([base, S, E, W])
        b = np.array([S, E, W, T])
        r = np.asarray(SHIPPED_CAPSULE_RADII if radii is None else radii, float)
        return cls(a, b, r)

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point (N, 3) to the nearest capsule surface (< 0 inside)."""
        points = np.ascontiguousarray(points, float)
        d = np.empty(points.shape[0])
        _capsule_distances(points, self.a, self.b, self.r, d)
        return d


# ---------------------------------------------------------------- extraction


@dataclass
class ExtractorParams(Parameters):
    """Obstacle extraction settings (the camera's valid range comes from CameraConfig, the
    number of clusters from how many obstacle points the RVG reacts to)."""

    # Workspace box, world frame (m); its z_min is above the floor.
    box_min: list[float] = field(default_factory=lambda: [-1.5, -1.5, 0.03])
    box_max: list[float] = field(default_factory=lambda: [1.5, 1.5, 2.0])
    self_margin: float = 0.03  # points this close to an arm capsule are the arm's (m)
    stride: int = 1  # use every stride-th pixel in both directions
    cluster_radius: float = 0.15  # points within this of a cluster's point belong to it
    min_points: int = 3  # fewer surviving points than this: no obstacle (noise, edges)
    # The near self-filter's numbers are not here: they live in the front end's settings
    # (obstacle_memory.FrontEndParams, the scenario's front_end section) and reach the
    # extraction as a NearFilter.

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""

        self.require(
            len(self.box_min) == 3 and len(self.box_max) == 3,
            "box_min",
            "and box_max need 3 numbers",
        )
        self.require(
            int(self.stride) == self.stride and self.stride >= 1,
            "stride",
            "must be a whole number >= 1",
        )
        self.require(self.min_points >= 1, "min_points", "must be >= 1")
        self.require(self.self_margin >= 0.0, "self_margin", "must be >= 0")
        self.require(self.cluster_radius > 0.0, "cluster_radius", "must be > 0")


class _RayCache:
    """World-frame rays R_WC [(u - cx) / fx, (v - cy) / fy, 1] of every used pixel, per
    camera and stride (the last few kept: a process sees one to a few cameras): a point
    is then p_W = z ray + p_WC."""

    KEEP = 8

    def __init__(self):
        self._rays = {}

    def rays(self, intr: CameraIntrinsics, stride: int, R_WC: np.ndarray):
        key = (intr, stride, R_WC.tobytes())
        if key not in self._rays:
            v, u = np.mgrid[0 : intr.height : stride, 0 : intr.width : stride]
            ray_C = np.stack(
                [(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], axis=-1
            )
            ray_W = ray_C @ R_WC.T
            if len(self._rays) >= self.KEEP:
                self._rays.pop(next(iter(self._rays)))
            self._rays[key] = tuple(np.ascontiguousarray(ray_W[..., i]) for i in range(3))
        return self._rays[key]


_RAYS = _RayCache()


class NearFilter(NamedTuple):
    """[ext, the shared front end's "near filter"] The near self-filter of one frame: a
    point within self_margin of the capsules is measured against the arm's collision
    geometry itself and kept if it is beyond self_margin from it, or beyond `margin` and
    joined, through points `link_distance` apart, to the obstacle's other points (an
    obstacle close to the arm is not hidden; the arm's own noisy pixels, which join
    nothing, still are). The numbers are the scenario's front_end.near_margin and
    front_end.link_distance (their one home); margin 0 is off."""

    margin: float  # m, in [0, self_margin]
    link_distance: float  # m, > 0
    # Distances of points (M, 3) to the arm's collision geometry at the frame's q.
    exact_distance: Callable[[np.ndarray], np.ndarray]


def self_filter(
    p_W: np.ndarray, dist: np.ndarray, params: ExtractorParams, near: NearFilter | None = None
) -> np.ndarray:
    """Which points (N, 3) at capsule surface distances `dist` (N,) are not the arm's:
    those beyond self_margin; and with a near filter whose margin is > 0, the points
    within self_margin of the capsules whose exact distance exceeds self_margin, and those
    whose exact distance exceeds near.margin and that join the others through a chain of
    points near.link_distance apart."""
    keep = dist > params.self_margin
    if near is None or near.margin <= 0.0:
        return keep
    shell = np.flatnonzero(~keep)
    exact = np.asarray(near.exact_distance(p_W[shell]), float)
    keep[shell[exact > params.self_margin]] = True
    if not keep.any():
        return keep
    candidate = shell[(exact > near.margin) & (exact <= params.self_margin)]
    frontier = p_W[keep]
    r2 = near.link_distance**2
    while candidate.size and frontier.shape[0]:
        c = np.ascontiguousarray(p_W[candidate])
        near_any = _near_any(c, np.ascontiguousarray(frontier), r2)
        keep[candidate[near_any]] = True
        frontier, candidate = c[near_any], candidate[~near_any]
    return keep


@njit(cache=True)
def _near_any(c, f, r2):
    """For each point of c (M, 3), whether some point of f (F, 3) is within sqrt(r2) (the
    squared distance summed x, y, z, as numpy would). The points of f are binned in a
    grid of cells a little larger than sqrt(r2), so each point of c is tested only
    against the points of its own and the 26 neighbouring cells: O((M + F) log F), where
    testing every pair took O(M F), the largest single cost of the perception process's
    frames once the obstacle is beside the arm (thousands of shell points against
    thousands of kept points)."""
    m, nf = c.shape[0], f.shape[0]
    near = np.zeros(m, np.bool_)
    if m == 0 or nf == 0 or not r2 >= 0.0:
        return near
    # Cells of side h > sqrt(r2): two points within sqrt(r2) are at most one cell apart
    # along each axis, also after the rounding of (x - lo) / h.
    h = max(np.sqrt(r2) * (1.0 + 1e-6), 1e-9)
    lo = np.empty(3)
    hi = np.empty(3)
    for k in range(3):
        lo[k] = min(c[:, k].min(), f[:, k].min())
        hi[k] = max(c[:, k].max(), f[:, k].max())
    # Cell indices from 1 (0 and n + 1 are the empty border the neighbours reach into).
    dims = np.empty(3, np.int64)
    for k in range(3):
        dims[k] = np.int64((hi[k] - lo[k]) / h) + 3
    keys = np.empty(nf, np.int64)
    for j in range(nf):
        ix = np.int64((f[j, 0] - lo[0]) / h) + 1
        iy = np.int64((f[j, 1] - lo[1]) / h) + 1
        iz = np.int64((f[j, 2] - lo[2]) / h) + 1
        keys[j] = (ix * dims[1] + iy) * dims[2] + iz
    order = np.argsort(keys, kind="mergesort")
    sorted_keys = keys[order]
    for i in range(m):
        ix = np.int64((c[i, 0] - lo[0]) / h) + 1
        iy = np.int64((c[i, 1] - lo[1]) / h) + 1
        iz = np.int64((c[i, 2] - lo[2]) / h) + 1
        found = False
        for ax in range(ix - 1, ix + 2):
            for ay in range(iy - 1, iy + 2):
                for az in range(iz - 1, iz + 2):
                    key = (ax * dims[1] + ay) * dims[2] + az
                    j = np.searchsorted(sorted_keys, key)
                    while j < nf and sorted_keys[j] == key:
                        q = order[j]
                        dx = c[i, 0] - f[q, 0]
                        dy = c[i, 1] - f[q, 1]
                        dz = c[i, 2] - f[q, 2]
                        if dx * dx + dy * dy + dz * dz <= r2:
                            found = True
                            break
                        j += 1
                    if found:
                        break
                if found:
                    break
            if found:
                break
        near[i] = found
    return near


def extract_obstacles(
    depth: np.ndarray,
    intr: CameraIntrinsics,
    R_WC,
    p_WC,
    arm: ArmCapsules,
    params: ExtractorParams | None = None,
    camera: CameraConfig | None = None,
    num_clusters: int = 1,
    near: NearFilter | None = None,
    boxes=(),
):
    """Obstacle points closest to the arm from one depth image (h, w) in metres.

    Drops invalid pixels (0, NaN, inf, outside [z_min, z_max]), the static scene (outside
    the workspace box, and within self_margin of a known static box: `boxes`, each with
    a signed_distance of points, e.g. obstacle_path.BoxSpec), and the arm's own pixels
    (within its capsules plus the margin); then reports the k nearest clusters: for each,
    its point nearest to the arm and that point's distance to the arm's surface. Returns
    (points (k', 3), distances (k',)), nearest first; empty when nothing survives. near:
    the near self-filter of this frame (None: the margin rule alone).
    """
    params = params or ExtractorParams()
    p_W, dist = camera_points(depth, intr, R_WC, p_WC, arm, params, camera, near, boxes)
    return nearest_clusters(p_W, dist, params, num_clusters)


def camera_points(
    depth: np.ndarray,
    intr: CameraIntrinsics,
    R_WC,
    p_WC,
    arm: ArmCapsules,
    params: ExtractorParams | None = None,
    camera: CameraConfig | None = None,
    near: NearFilter | None = None,
    boxes=(),
):
    """The obstacle's points in one depth image, world frame, and their distances to the
    arm's capsules: (points (n, 3), distances (n,)), every filter of extract_obstacles
    applied (none when fewer than min_points survive one). Several cameras' points are
    fused by concatenating them before nearest_clusters."""
    params = params or ExtractorParams()
    camera = camera or CameraConfig()
    s = params.stride
    R_WC = np.asarray(R_WC, float)
    p_WC = np.asarray(p_WC, float)
    rx, ry, rz = _RAYS.rays(intr, s, R_WC)
    d = depth[::s, ::s]
    # The range test in the image's own precision (a float32 image compares against the
    # float32 nearest to z_min, as numpy does).
    z_lo, z_hi = d.dtype.type(camera.z_min), d.dtype.type(camera.z_max)
    box = np.array([*params.box_min, *params.box_max], float)
    p_W = np.empty((d.size, 3))
    dist = np.empty(d.size)
    valid, n = _workspace_points(
        d, rx, ry, rz, p_WC, z_lo, z_hi, box, arm.a, arm.b, arm.r, p_W, dist
    )
    none = np.zeros((0, 3)), np.zeros(0)
    if valid < params.min_points or n < params.min_points:
        return none
    p_W, dist = p_W[:n], dist[:n]
    for known in boxes:
        off = known.signed_distance(p_W) > params.self_margin
        p_W, dist = p_W[off], dist[off]
    keep = self_filter(p_W, dist, params, near)
    p_W, dist = p_W[keep], dist[keep]
    if p_W.shape[0] < params.min_points:
        return none
    return p_W, dist


def nearest_clusters(p_W: np.ndarray, dist: np.ndarray, params: ExtractorParams, num_clusters=1):
    """The k nearest clusters of obstacle points p_W (n, 3) at arm distances dist (n,):
    for each, its point nearest to the arm and that distance, nearest first."""
    points, distances = [], []
    r2 = params.cluster_radius**2
    for _ in range(num_clusters):
        if p_W.shape[0] < params.min_points:
            break
        i = int(np.argmin(dist))
        c = p_W[i]
        member = np.einsum("ij,ij->i", p_W - c, p_W - c) <= r2
        if np.count_nonzero(member) >= params.min_points:
            points.append(c.copy())
            distances.append(float(dist[i]))
        p_W, dist = p_W[~member], dist[~member]
    return np.array(points).reshape(-1, 3), np.array(distances)


@njit(cache=True)
def _workspace_points(d, rx, ry, rz, p_WC, z_lo, z_hi, box, a, b, r, p_W, dist):
    """One pass over the (strided) depth image d: the pixels within [z_lo, z_hi] whose
    world point lies in the workspace box (box_min, box_max), in image order, into p_W
    with their distances to the nearest capsule surface (a_i, b_i, r_i) in dist.
    Returns (pixels within range and the box's height, points written)."""
    valid = 0
    n = 0
    for i in range(d.shape[0]):
        for j in range(d.shape[1]):
            dz = d[i, j]
            if not (dz >= z_lo and dz <= z_hi):  # also drops NaN
                continue
            z = np.float64(dz)
            # The world height first: it removes the floor (most valid pixels) cheaply.
            zw = z * rz[i, j] + p_WC[2]
            if not (zw >= box[2] and zw <= box[5]):
                continue
            valid += 1
            x = z * rx[i, j] + p_WC[0]
            y = z * ry[i, j] + p_WC[1]
            if not (x >= box[0] and x <= box[3] and y >= box[1] and y <= box[4]):
                continue
            p_W[n, 0], p_W[n, 1], p_W[n, 2] = x, y, zw
            dist[n] = _capsule_distance(x, y, zw, a, b, r)
            n += 1
    return valid, n


@njit(cache=True)
def _capsule_distance(x, y, z, a, b, r):
    """Distance of the point (x, y, z) to the nearest capsule surface (a_i, b_i, r_i)."""
    best = np.inf
    for k in range(a.shape[0]):
        abx, aby, abz = b[k, 0] - a[k, 0], b[k, 1] - a[k, 1], b[k, 2] - a[k, 2]
        apx, apy, apz = x - a[k, 0], y - a[k, 1], z - a[k, 2]
        L2 = abx * abx + aby * aby + abz * abz
        t = (apx * abx + apy * aby + apz * abz) / L2 if L2 > 0.0 else 0.0
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        ex, ey, ez = apx - t * abx, apy - t * aby, apz - t * abz
        dk = np.sqrt(ex * ex + ey * ey + ez * ez) - r[k]
        if dk < best:
            best = dk
    return best


@njit(cache=True)
def _capsule_distances(points, a, b, r, out):
    for i in range(points.shape[0]):
        out[i] = _capsule_distance(points[i, 0], points[i, 1], points[i, 2], a, b, r)
