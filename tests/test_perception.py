"""Perception on images rendered by Drake's RgbdSensor: the self-filter, the closest
obstacle point, hidden / touching / out-of-range obstacles, the DepthSensor's Kinect
model, bad images, and the ground-truth clearance."""

import dataclasses as dc
import logging
import math

import numpy as np
import pytest
from pydrake.geometry import Cylinder as DrakeCylinder
from pydrake.geometry import (
    GeometryInstance,
    ProximityProperties,
    SceneGraph,
)
from pydrake.geometry import Sphere as DrakeSphere
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from srs_drake.core.geometry import cylinder_signed_distance
from srs_drake.core.obstacle_path import ObstacleSpec
from srs_drake.core.perception import (
    ArmCapsules,
    CameraConfig,
    ExtractorParams,
    kinect_axial_sigma,
)
from srs_drake.kinematics import srs_arm_from_model_file
from srs_drake.plant.arm_plant import add_arm_plant
from srs_drake.plant.models import ARM, model_path
from srs_drake.plant.scene import add_depth_camera
from srs_drake.systems.clearance_monitor import ClearanceMonitor
from srs_drake.systems.depth_sensor import DepthSensor, DepthSensorStatus
from srs_drake.systems.obstacle_extractor import ObstacleExtractor
from srs_drake.systems.scripted_obstacle import OBSTACLE_LABEL_BASE, ScriptedObstacle

ARM_MODEL = srs_arm_from_model_file(model_path(ARM))
Q = np.array([0.1, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1])


class Scene:
    """Arm + floor + one obstacle + the Kinect, rendered on demand (depth and label)."""

    def __init__(self, radius=0.05, shape="sphere", length=0.0):
        b = DiagramBuilder()
        self.plant, self.sg, self.inst = add_arm_plant(b, q0=Q, floor=True)
        self.obstacle = b.AddSystem(
            ScriptedObstacle(
                self.sg, [ObstacleSpec(((0.0, 5.0, 5.0, 5.0),), radius, shape, length)]
            )
        )
        b.Connect(
            self.obstacle.GetOutputPort("geometry_pose"),
            self.sg.get_source_pose_port(self.obstacle.source_id),
        )
        self.camera, self.intr, self.R_WC, self.p_WC = add_depth_camera(b, self.sg)
        self.monitor = b.AddSystem(ClearanceMonitor(self.sg, self.plant, self.inst, self.obstacle))
        b.Connect(self.sg.get_query_output_port(), self.monitor.GetInputPort("geometry_query"))
        self.diagram = b.Build()
        self.ctx = self.diagram.CreateDefaultContext()
        self.extractor = ObstacleExtractor(ARM_MODEL, self.intr, self.R_WC, self.p_WC)
        self.radius = radius

    def set(self, q, p_WO):
        """Arm at q, obstacle held at p_WO. The obstacle's pose output depends on time
        only, so the test moves its (single) waypoint and then the clock."""
        self.plant.SetPositions(self.plant.GetMyMutableContextFromRoot(self.ctx), self.inst, q)
        object.__setattr__(self.obstacle.specs[0], "waypoints", ((0.0, *p_WO),))
        self.ctx.SetTime(self.ctx.get_time() + 1.0)

    def depth(self):
        c = self.camera.GetMyContextFromRoot(self.ctx)
        return np.asarray(self.camera.depth_image_32F_output_port().Eval(c).data)[:, :, 0]

    def label(self):
        c = self.camera.GetMyContextFromRoot(self.ctx)
        return np.asarray(self.camera.label_image_output_port().Eval(c).data)[:, :, 0]

    def clearance(self):
        return self.monitor.GetOutputPort("clearance").Eval(
            self.monitor.GetMyContextFromRoot(self.ctx)
        )[0]


def kinect(depth):
    """The DepthSensor's range rule (outside 0.8-4 m, or no return: 0)."""
    return np.where((depth >= 0.8) & (depth <= 4.0), depth, 0.0).astype(np.float32)


def random_q(rng):
    return rng.uniform(ARM_MODEL.q_lower * 0.9, ARM_MODEL.q_upper * 0.9)


def project(scene, p_W):
    p_C = scene.R_WC.T @ (np.asarray(p_W) - scene.p_WC)
    u = scene.intr.fx * p_C[0] / p_C[2] + scene.intr.cx
    v = scene.intr.fy * p_C[1] / p_C[2] + scene.intr.cy
    return u, v, p_C[2]


@pytest.fixture(scope="module")
def scene():
    return Scene()


def test_only_the_arm_in_view_reports_nothing_and_filter_rates(scene):
    """>= 200 random configurations with the obstacle out of view: no obstacle; against
    the label image, the share of arm pixels the geometric filter misses and of obstacle
    pixels it wrongly removes (obstacle 5-30 cm from the arm)."""
    rng = np.random.default_rng(1)
    found = arm_px = arm_kept = 0
    obst_px = obst_removed = 0
    n = 0
    while n < 200:
        q = random_q(rng)
        pts = ARM_MODEL.points(q)
        if min(p[2] for p in pts.values()) < 0.05:  # keep the arm above the floor
            continue
        n += 1
        scene.set(q, (5.0, 5.0, 5.0))
        depth = kinect(scene.depth())
        points, _ = scene.extractor.extract(depth, q)
        found += points.shape[0] > 0
        # Filter rates on this frame, with the label image as ground truth.
        label = scene.label()
        arm_mask = (label >= 1) & (label <= 8) & (depth > 0)
        p_W = backproject(scene, depth, arm_mask)
        caps = ArmCapsules.from_points(pts)
        arm_px += p_W.shape[0]
        arm_kept += int(np.count_nonzero(caps.surface_distance(p_W) > 0.03))
        if n % 4 == 0:  # an obstacle near the arm, for the wrong-removal rate
            u = rng.normal(0, 1, 3)
            O = pts["E"] + u / np.linalg.norm(u) * rng.uniform(0.13, 0.35)
            scene.set(q, O)
            depth = kinect(scene.depth())
            mask = (scene.label() == OBSTACLE_LABEL_BASE) & (depth > 0)
            p_O = backproject(scene, depth, mask)
            obst_px += p_O.shape[0]
            obst_removed += int(np.count_nonzero(caps.surface_distance(p_O) <= 0.03))
    print(
        f"self-filter: arm pixels missed {arm_kept}/{arm_px}; obstacle pixels removed "
        f"{obst_removed}/{obst_px} ({100 * obst_removed / max(obst_px, 1):.2f} %)"
    )
    assert found == 0
    assert arm_kept == 0
    # Removed obstacle pixels are the surface inside the arm capsules + margin (measured
    # 5.8 % for centres 13-35 cm from the elbow).
    assert obst_px > 1000 and obst_removed / obst_px < 0.10


def backproject(scene, depth, mask):
    v, u = np.nonzero(mask)
    z = depth[v, u].astype(float)
    p_C = np.stack(
        [(u - scene.intr.cx) / scene.intr.fx * z, (v - scene.intr.cy) / scene.intr.fy * z, z],
        axis=1,
    )
    return p_C @ scene.R_WC.T + scene.p_WC


def visible_surface_truth(scene, O, r, q, depth, label):
    """Two ground truths for the obstacle point nearest to the arm's capsules:
    (1) the nearest of the obstacle's pixels per the label image (back-projected), and
    (2) the distance of the nearest point of the sphere's continuous surface among the
    samples that face the camera and fall on an obstacle pixel."""
    caps = ArmCapsules.from_points(ARM_MODEL.points(q))
    p_pix = backproject(scene, depth, (label == OBSTACLE_LABEL_BASE) & (depth > 0))
    d_pix = caps.surface_distance(p_pix)
    rng = np.random.default_rng(0)
    n = rng.normal(0, 1, (200_000, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    pts = O + r * n
    pts = pts[np.einsum("ij,ij->i", n, scene.p_WC - pts) > 0.0]
    p_C = (pts - scene.p_WC) @ scene.R_WC
    u = np.rint(scene.intr.fx * p_C[:, 0] / p_C[:, 2] + scene.intr.cx).astype(int)
    v = np.rint(scene.intr.fy * p_C[:, 1] / p_C[:, 2] + scene.intr.cy).astype(int)
    ok = (u >= 0) & (u < scene.intr.width) & (v >= 0) & (v < scene.intr.height)
    pts, u, v = pts[ok], u[ok], v[ok]
    pts = pts[label[v, u] == OBSTACLE_LABEL_BASE]
    return p_pix[np.argmin(d_pix)], float(caps.surface_distance(pts).min())


def test_closest_point_within_1cm_of_the_truth_at_1_to_1_5_m(scene):
    """40 obstacles 1-1.5 m from the camera beside the arm (surface >= 4 cm from it)."""
    rng = np.random.default_rng(2)
    checked = 0
    while checked < 40:
        q = Q + rng.normal(0, 0.15, 7)
        pts = ARM_MODEL.points(q)
        key = rng.choice(["E", "A", "W", "T"])
        toward_camera = scene.p_WC - pts[key]
        toward_camera /= np.linalg.norm(toward_camera)
        side = np.cross(toward_camera, [0, 0, 1.0])
        O = pts[key] + rng.uniform(0.12, 0.3) * (
            0.7 * side * rng.choice([-1, 1]) + 0.7 * toward_camera
        )
        rng_cam = np.linalg.norm(O - scene.p_WC)
        if not 1.0 <= rng_cam <= 1.5:
            continue
        # Keep the sphere's surface beyond the self-filter's margin (3 cm) of the arm:
        # closer surface is removed with the arm's own pixels by design.
        gap = ArmCapsules.from_points(pts).surface_distance(O[None, :])[0] - scene.radius
        if gap < 0.04:
            continue
        scene.set(q, O)
        depth = kinect(scene.depth())
        points, dist = scene.extractor.extract(depth, q)
        assert points.shape[0] == 1
        p_true, d_true = visible_surface_truth(scene, O, scene.radius, q, depth, scene.label())
        assert np.linalg.norm(points[0] - p_true) < 0.01, (points[0], p_true)
        assert abs(dist[0] - d_true) < 0.005
        assert abs(np.linalg.norm(points[0] - O) - scene.radius) < 0.003  # on the sphere
        checked += 1


def test_hidden_touching_and_out_of_range_obstacles(scene):
    q = Q
    pts = ARM_MODEL.points(q)
    toward = (scene.p_WC - pts["A"]) / np.linalg.norm(scene.p_WC - pts["A"])
    # Partly hidden behind the forearm: found, and the point is on the visible part.
    up = np.cross(toward, np.cross([0, 0, 1.0], toward))
    side = np.cross(toward, up / np.linalg.norm(up))  # across the forearm in the image
    O = pts["A"] - 0.25 * toward + 0.06 * side
    scene.set(q, O)
    depth = kinect(scene.depth())
    label = scene.label()
    visible = np.count_nonzero(label == OBSTACLE_LABEL_BASE)
    # ...and partly hidden: with the arm folded away the camera sees more of it.
    scene.set(np.array([2.5, 0.7, -0.2, -1.4, 0.3, 0.9, 0.1]), O)
    alone = np.count_nonzero(scene.label() == OBSTACLE_LABEL_BASE)
    assert 20 < visible < 0.9 * alone, (visible, alone)
    scene.set(q, O)
    points, _ = scene.extractor.extract(depth, q)
    assert points.shape[0] == 1
    assert abs(np.linalg.norm(points[0] - O) - scene.radius) < 0.005  # on the sphere
    u, v, zc = project(scene, points[0])
    assert abs(depth[int(round(v)), int(round(u))] - zc) < 0.01  # and visible
    # Touching the arm (the sphere's surface on the forearm cylinder's): found, close.
    n = np.cross(pts["W"] - pts["E"], toward)
    n /= np.linalg.norm(n)
    O = pts["A"] + n * (0.06 + scene.radius)
    scene.set(q, O)
    assert scene.clearance() == pytest.approx(0.0, abs=1e-9)
    points, dist = scene.extractor.extract(kinect(scene.depth()), q)
    assert points.shape[0] == 1 and dist[0] < 0.03 + 0.01
    # Outside the field of view: nothing.
    scene.set(q, pts["E"] + [0.0, 1.4, 0.0])
    u, v, _ = project(scene, pts["E"] + [0.0, 1.4, 0.0])
    assert not (0 <= u < 640 and 0 <= v < 480)
    assert scene.extractor.extract(kinect(scene.depth()), q)[0].shape[0] == 0
    # Closer to the camera than 0.8 m: no return, nothing.
    O = scene.p_WC + 0.6 * (pts["E"] - scene.p_WC) / np.linalg.norm(pts["E"] - scene.p_WC)
    scene.set(q, O)
    raw = scene.depth()
    assert np.count_nonzero((raw > 0) & (raw < 0.8)) > 100  # the renderer sees it
    assert scene.extractor.extract(kinect(raw), q)[0].shape[0] == 0


# ---------------------------------------------------------------- DepthSensor


class SensorAlone:
    """A DepthSensor alone, with a constant input image, stepped frame by frame."""

    def __init__(self, config, value=1.0, size=(64, 48)):
        self.s = DepthSensor(dc.replace(config, width=size[0], height=size[1]))
        self.sim = Simulator(self.s)
        self.ctx = self.sim.get_mutable_context()
        self.s.GetInputPort("depth_image_in").FixValue(self.ctx, ImageDepth32F(*size, value))
        self.k = 0

    def advance(self):
        """Runs the next frame's update (frames at t = 0, 1/30, ...)."""
        self.sim.AdvanceTo(self.k * self.s.config.period + 1e-6)
        self.k += 1

    def frame(self):
        return np.asarray(self.s.GetOutputPort("depth_image").Eval(self.ctx).data)[:, :, 0].copy()

    def status(self):
        return DepthSensorStatus(*self.s.GetOutputPort("status").Eval(self.ctx))


@pytest.mark.parametrize("z", [1.0, 2.0])
def test_noise_sigma_matches_the_kinect_model(z):
    s = SensorAlone(CameraConfig(noise=True, seed=3), z, (320, 240))
    s.advance()
    err = s.frame() - z
    sigma = float(np.std(err))
    assert sigma == pytest.approx(float(kinect_axial_sigma(z)), rel=0.10)


def test_range_clipping_dropouts_seed_and_latency():
    # Range: outside 0.8-4.0 m, and no return (inf), read 0.
    for value, expected in [(0.5, 0.0), (5.0, 0.0), (np.inf, 0.0), (2.0, 2.0)]:
        s = SensorAlone(CameraConfig(), value)
        s.advance()
        assert np.all(s.frame() == expected)
    s = SensorAlone(CameraConfig(pixel_dropout=0.2, seed=1), 2.0, (320, 240))
    s.advance()
    assert np.mean(s.frame() == 0.0) == pytest.approx(0.2, abs=0.01)
    # The same seed gives the same images; another seed different ones.
    images = []
    for seed in (7, 7, 8):
        s = SensorAlone(CameraConfig(noise=True, pixel_dropout=0.1, seed=seed))
        for _ in range(3):
            s.advance()
        images.append(s.frame())
    assert np.array_equal(images[0], images[1]) and not np.array_equal(images[0], images[2])


def _rendered_sensor_run(config, duration=0.5):
    b = DiagramBuilder()
    plant, sg, inst = add_arm_plant(b, q0=Q, floor=True)
    cam, intr, R_WC, p_WC = add_depth_camera(b, sg)
    ds = b.AddSystem(DepthSensor(config))
    b.Connect(cam.depth_image_32F_output_port(), ds.GetInputPort("depth_image_in"))
    log = LogVectorOutput(ds.GetOutputPort("capture_time"), b, publish_period=1e-3)
    status = LogVectorOutput(ds.GetOutputPort("status"), b, publish_period=1e-3)
    sim = Simulator(b.Build())
    sim.AdvanceTo(duration)
    return log.FindLog(sim.get_context()), status.FindLog(sim.get_context())


def test_rendered_frames_at_exactly_30_hz_and_latency_delays_by_k_frames():
    log, status = _rendered_sensor_run(CameraConfig())
    times = np.unique(log.data()[0][np.isfinite(log.data()[0])])
    np.testing.assert_allclose(np.diff(times), 1 / 30, rtol=0, atol=1e-12)
    captured = status.data()[DepthSensorStatus._fields.index("captured"), -1]
    assert captured == 15  # t = 0, 1/30, ..., 14/30 within 0.5 s
    for k in (1, 3):
        log_k, _ = _rendered_sensor_run(CameraConfig(latency_frames=k))
        t, c = log_k.sample_times(), log_k.data()[0]
        # (Log samples that coincide with a frame instant are ambiguous: skipped.)
        ok = np.isfinite(c) & (np.abs(t * 30 - np.rint(t * 30)) > 1e-6)
        # At every instant the frame delivered was captured k frames before the newest.
        newest = np.floor(t[ok] * 30 + 1e-9) / 30
        np.testing.assert_allclose(newest - c[ok], k / 30, atol=1e-12)


def test_dropped_frames_hold_the_output():
    s = SensorAlone(CameraConfig(frame_drop=0.5, seed=2))
    for _ in range(200):
        s.advance()
    captured, dropped, delivered = s.status()
    assert captured == 200 and dropped + delivered == 200
    assert 0.4 < dropped / 200 < 0.6


# ---------------------------------------------------------------- bad images


@pytest.mark.parametrize(
    "image, kind",
    [
        (ImageDepth32F(640, 480, np.nan), "no valid pixel"),
        (ImageDepth32F(640, 480, 0.0), "no valid pixel"),
        (ImageDepth32F(320, 240, 2.0), "320x240"),
    ],
)
def test_bad_images_give_no_obstacle_and_one_warning(scene, image, kind, caplog):
    ex = ObstacleExtractor(ARM_MODEL, scene.intr, scene.R_WC, scene.p_WC)
    ctx = ex.CreateDefaultContext()
    ex.GetInputPort("arm_state").FixValue(ctx, np.r_[Q, np.zeros(7)])
    from pydrake.common.value import AbstractValue

    ex.GetInputPort("depth_image").FixValue(ctx, AbstractValue.Make(image))
    with caplog.at_level(logging.WARNING):
        for _ in range(3):
            nxt = ex.EvalUniquePeriodicDiscreteUpdate(ctx)
            ctx.SetDiscreteState(nxt)
            ex._update(ctx, ex.AllocateDiscreteVariables())  # again, as in a long run
    assert ex.GetOutputPort("obstacle_found").Eval(ctx)[0] == 0.0
    warnings = [r for r in caplog.records if "ObstacleExtractor" in r.getMessage()]
    assert len(warnings) == 1 and kind in warnings[0].getMessage()


@pytest.mark.parametrize("image", [ImageRgba8U(640, 480), ImageLabel16I(640, 480)])
def test_an_image_of_the_wrong_type_is_refused_clearly(scene, image, caplog):
    """Drake's typed port refuses it when wired or fixed, naming the port; the extractor's
    own entry point (for use outside a diagram) warns once and reports nothing."""
    from pydrake.common.value import AbstractValue

    ex = ObstacleExtractor(ARM_MODEL, scene.intr, scene.R_WC, scene.p_WC)
    ctx = ex.CreateDefaultContext()
    with pytest.raises(RuntimeError, match="depth_image"):
        ex.GetInputPort("depth_image").FixValue(ctx, AbstractValue.Make(image))
    with caplog.at_level(logging.WARNING):
        assert ex.depth_array(image) is None and ex.depth_array(image) is None
    warnings = [r for r in caplog.records if "ObstacleExtractor" in r.getMessage()]
    assert len(warnings) == 1 and type(image).__name__ in warnings[0].getMessage()


# ---------------------------------------------------------------- ClearanceMonitor


def test_clearance_matches_drakes_signed_distance_and_an_analytic_capsule():
    """Sphere obstacle: against SceneGraph's own sphere-cylinder and sphere-sphere
    signed distance (an independent implementation), including penetration. Capsule
    obstacle: against the analytic capsule-to-sphere distance."""
    scene = Scene()
    rng = np.random.default_rng(4)
    inspector = scene.sg.model_inspector()
    for _ in range(60):
        q = Q + rng.normal(0, 0.2, 7)
        pts = ARM_MODEL.points(q)
        O = pts[rng.choice(["S", "E", "A", "W", "T"])] + rng.normal(0, 0.08, 3)
        scene.set(q, O)
        ours = scene.clearance()
        # Drake: a standalone SceneGraph with the arm's shapes at their poses and the ball.
        query = scene.sg.get_query_output_port().Eval(scene.sg.GetMyContextFromRoot(scene.ctx))
        sg = SceneGraph()
        src = sg.RegisterSource("check")
        ids = []
        for b in scene.plant.GetBodyIndices(scene.inst):
            from pydrake.geometry import Role

            for g in inspector.GetGeometries(scene.plant.GetBodyFrameIdOrThrow(b), Role.kProximity):
                inst = GeometryInstance(
                    query.GetPoseInWorld(g), inspector.GetShape(g), f"g{g.get_value()}"
                )
                inst.set_proximity_properties(ProximityProperties())
                ids.append(sg.RegisterAnchoredGeometry(src, inst))
        ball = GeometryInstance(RigidTransform(O), DrakeSphere(0.05), "ball")
        ball.set_proximity_properties(ProximityProperties())
        ball_id = sg.RegisterAnchoredGeometry(src, ball)
        q_obj = sg.get_query_output_port().Eval(sg.CreateDefaultContext())
        drake = min(q_obj.ComputeSignedDistancePairClosestPoints(ball_id, g).distance for g in ids)
        assert ours == pytest.approx(drake, abs=1e-6)
    # Capsule obstacle near the elbow sphere (radius 0.07 at E): analytic distance.
    cap = Scene(radius=0.03, shape="capsule", length=0.3)
    q = Q
    E = ARM_MODEL.points(q)["E"]
    for offset, expected_sign in [(0.15, 1), (0.09, -1)]:
        c = E + np.array([0.0, offset, 0.0])
        cap.set(q, c)
        # Vertical capsule axis through c: its distance to E is offset (horizontal).
        expected = min(offset - 0.03 - 0.07, _cap_to_arm_cylinders(cap, c, 0.3, 0.03))
        assert cap.clearance() == pytest.approx(expected, abs=1e-6)
        assert np.sign(cap.clearance()) == expected_sign


def _cap_to_arm_cylinders(scene, c, length, radius):
    """Capsule (vertical axis) to the arm's cylinders, by dense sampling of the axis."""
    from pydrake.geometry import Role

    inspector = scene.sg.model_inspector()
    query = scene.sg.get_query_output_port().Eval(scene.sg.GetMyContextFromRoot(scene.ctx))
    axis = c + np.outer(np.linspace(-0.5, 0.5, 20001) * length, [0, 0, 1.0])
    best = math.inf
    for b in scene.plant.GetBodyIndices(scene.inst):
        for g in inspector.GetGeometries(scene.plant.GetBodyFrameIdOrThrow(b), Role.kProximity):
            shape = inspector.GetShape(g)
            if isinstance(shape, DrakeCylinder):
                X = query.GetPoseInWorld(g).GetAsMatrix4()
                d = cylinder_signed_distance(axis, X, shape.radius(), shape.length()).min()
                best = min(best, d - radius)
    return best


def test_extractor_params_are_validated():
    with pytest.raises(ValueError, match="stride"):
        ExtractorParams(stride=0)
    with pytest.raises(ValueError, match="z_min"):
        CameraConfig(z_min=5.0)
    with pytest.raises(ValueError, match="radius"):
        ObstacleSpec(((0.0, 1.0, 0.0, 0.5),), radius=-0.1)
    with pytest.raises(ValueError, match="increasing"):
        ObstacleSpec(((1.0, 0, 0, 0), (0.5, 0, 0, 0)))
    with pytest.raises(ValueError, match="latency"):
        CameraConfig(latency_frames=-1)


def test_compiled_pixel_pass_equals_numpy_on_random_frames():
    """The extractor's compiled per-pixel pass against a numpy rendering of its definition
    (range in the image's precision, workspace box, world point, nearest capsule surface)
    on 40 random 120x160 frames with NaN, inf and out-of-range pixels, float32 and float64,
    strides 1 and 2: the same points in the same order, distances to 1e-12."""
    from srs_drake.core.geometry import segment_distances
    from srs_drake.core.perception import _RAYS, CameraIntrinsics, _workspace_points, look_at

    rng = np.random.default_rng(31)
    intr = CameraIntrinsics.from_fov_y(160, 120, math.radians(43.0))
    camera = CameraConfig()
    p_WC = np.array(camera.position)
    R_WC = look_at(camera.position, camera.target)
    box = np.array([-1.0, -1.2, 0.03, 1.5, 1.2, 1.6])
    for k in range(40):
        dtype = np.float32 if k % 2 else np.float64
        depth = rng.uniform(0.5, 4.5, (120, 160)).astype(dtype)
        depth[rng.random(depth.shape) < 0.05] = np.nan
        depth[rng.random(depth.shape) < 0.02] = np.inf
        depth[rng.random(depth.shape) < 0.05] = 0.0
        a, b = rng.uniform(-0.5, 0.8, (5, 3)), rng.uniform(-0.5, 0.8, (5, 3))
        b[0] = a[0]  # a degenerate capsule (a sphere)
        r = rng.uniform(0.03, 0.1, 5)
        s = 1 + k % 2
        rx, ry, rz = _RAYS.rays(intr, s, R_WC)
        d = depth[::s, ::s]
        z_lo, z_hi = d.dtype.type(camera.z_min), d.dtype.type(camera.z_max)
        p_W, dist = np.empty((d.size, 3)), np.empty(d.size)
        valid, n = _workspace_points(d, rx, ry, rz, p_WC, z_lo, z_hi, box, a, b, r, p_W, dist)
        with np.errstate(invalid="ignore"):
            zw = d * rz + p_WC[2]
            ok = (d >= camera.z_min) & (d <= camera.z_max) & (zw >= box[2]) & (zw <= box[5])
        z = d[ok].astype(float)
        ref = np.stack([z * rx[ok] + p_WC[0], z * ry[ok] + p_WC[1], zw[ok]], axis=1)
        inside = (ref[:, 0] >= box[0]) & (ref[:, 0] <= box[3])
        inside &= (ref[:, 1] >= box[1]) & (ref[:, 1] <= box[4])
        ref = ref[inside]
        ref_dist = np.min([segment_distances(a[i], b[i], ref) - r[i] for i in range(5)], axis=0)
        assert valid == np.count_nonzero(ok) and n == ref.shape[0] > 100
        np.testing.assert_array_equal(p_W[:n], ref)
        np.testing.assert_allclose(dist[:n], ref_dist, rtol=0.0, atol=1e-12)
