"""The world beyond one flying sphere: a person's arm reaching in (core.human_arm), static
boxes the arm knows about (a table), and several depth cameras fused by the extractor."""

import math

import numpy as np
import pytest

from srs_drake.assembly.scenario import (
    ScenarioError,
    load_scenario,
    load_scenarios,
    resolve_scenarios_path,
)
from srs_drake.core.human_arm import HumanArmSpec, elbow_direction, minimum_jerk
from srs_drake.core.obstacle_path import BoxSpec, ObstacleSpec, obstacle_bodies

BEYOND = resolve_scenarios_path("beyond")
N_CASES = 3000


def _random_arm(rng) -> HumanArmSpec:
    shoulder = rng.uniform([-0.8, -0.8, 0.9], [0.8, 0.8, 1.5])
    lengths = rng.uniform([0.25, 0.22, 0.15], [0.36, 0.30, 0.21])
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    target = shoulder + direction * rng.uniform(0.1, 1.1) * lengths.sum()
    return HumanArmSpec(
        shoulder=list(shoulder),
        target=list(target),
        start=float(rng.uniform(0.0, 1.0)),
        duration=float(rng.uniform(0.3, 1.5)),
        hold=float(rng.uniform(0.0, 2.0)),
        swivel_deg=float(rng.uniform(-90.0, 90.0)),
        lengths=list(lengths),
    )


def test_human_arm_keeps_its_segments_and_follows_its_reach():
    rng = np.random.default_rng(35)
    for _ in range(N_CASES):
        arm = _random_arm(rng)
        t = float(rng.uniform(0.0, arm.end_time() + 1.0))
        S, E, W, F = arm.joints(t)
        np.testing.assert_allclose(S, arm.shoulder, atol=0)
        lengths = np.linalg.norm([E - S, W - E, F - W], axis=1)
        np.testing.assert_allclose(lengths, arm.lengths, rtol=1e-9, atol=1e-12)
        # The forearm and the hand are in line (a straight wrist).
        assert np.linalg.norm(np.cross(W - E, F - W)) < 1e-9
        # The fingertip is on the line rest -> target, at the reach's progress where the
        # arm can get there.
        F0, F1 = arm.rest_point(), np.asarray(arm.target)
        wanted = F0 + float(arm.progress(t)) * (F1 - F0)
        reach = np.linalg.norm(wanted - S)
        a, c = arm.lengths[0], arm.lengths[1] + arm.lengths[2]
        lo = abs(a - c) + 0.02 * min(a, c)  # the elbow folded as far as it goes
        if lo + 1e-6 < reach < 0.98 * arm.reach_length - 1e-6:
            np.testing.assert_allclose(F, wanted, atol=1e-9)
        else:  # as far as it goes along the same line from the shoulder
            u = (wanted - S) / reach
            assert np.linalg.norm(np.cross(F - S, u)) < 1e-9 and (F - S) @ u > 0
        # The elbow is turned by the swivel from the lowest elbow about the axis S -> F.
        axis = (F - S) / np.linalg.norm(F - S)
        out = (E - S) - ((E - S) @ axis) * axis
        if np.linalg.norm(out) > 1e-6:
            e = elbow_direction(axis, math.radians(arm.swivel_deg))
            np.testing.assert_allclose(out / np.linalg.norm(out), e, atol=1e-7)


def test_human_arm_rests_before_and_after_and_holds_at_the_target():
    rng = np.random.default_rng(36)
    for _ in range(300):
        arm = _random_arm(rng)
        rest = arm.joints(0.0 if arm.start > 0 else -1.0)
        np.testing.assert_allclose(arm.joints(arm.end_time() + 0.5), rest, atol=1e-12)
        hold = arm.joints(arm.start + arm.duration + 0.5 * arm.hold)
        np.testing.assert_allclose(arm.joints(arm.start + arm.duration), hold, atol=1e-12)


def test_minimum_jerk_reach_peaks_at_1_875_distance_over_time():
    assert minimum_jerk(0.0) == 0.0 and minimum_jerk(1.0) == 1.0
    arm = HumanArmSpec(shoulder=[0.3, 0.6, 1.2], target=[0.3, 0.1, 0.9], duration=0.8)
    t = np.linspace(arm.start, arm.start + arm.duration, 4001)
    F = np.array([arm.fingertip_at(x) for x in t])
    speed = np.linalg.norm(np.diff(F, axis=0), axis=1) / np.diff(t)
    assert speed.max() == pytest.approx(arm.peak_speed(), rel=1e-3)
    assert speed[0] < 1e-3 * speed.max() and speed[-1] < 1e-3 * speed.max()


def test_a_human_arm_is_three_capsules_posed_along_its_segments():
    spec = ObstacleSpec(shape="human_arm")
    bodies = obstacle_bodies([ObstacleSpec(), spec])
    assert [b.shape for b in bodies] == ["sphere", "capsule", "capsule", "capsule"]
    for k, body in enumerate(bodies[1:]):
        R, p = body.pose(1.0)
        J = spec.human_arm.joints(1.0)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(p + 0.5 * body.length * R[:, 2], J[k + 1], atol=1e-12)
        np.testing.assert_allclose(p - 0.5 * body.length * R[:, 2], J[k], atol=1e-12)


def _rotated_box(rng) -> BoxSpec:
    return BoxSpec(
        size=list(rng.uniform(0.05, 0.8, 3)),
        position=list(rng.uniform(-1, 1, 3)),
        rpy_deg=list(rng.uniform(-180, 180, 3)),
    )


def test_box_signed_distance_against_a_dense_surface():
    rng = np.random.default_rng(37)
    g = np.linspace(-0.5, 0.5, 41)
    for _ in range(40):
        box = _rotated_box(rng)
        faces = []
        for axis in range(3):
            for side in (-0.5, 0.5):
                a, b = np.meshgrid(g, g)
                local = np.insert(np.stack([a.ravel(), b.ravel()], 1), axis, side, axis=1)
                faces.append(local * box.size)
        surface = np.concatenate(faces) @ box.rotation().T + box.position
        points = box.position + rng.normal(0.0, 0.6, (50, 3))
        d = box.signed_distance(points)
        brute = np.linalg.norm(points[:, None] - surface[None], axis=2).min(axis=1)
        spacing = max(box.size) / 40
        np.testing.assert_allclose(np.abs(d), brute, atol=spacing)
        local = (points - box.position) @ box.rotation()
        inside = np.all(np.abs(local) < 0.5 * np.asarray(box.size), axis=1)
        assert np.array_equal(d < 0, inside)


def test_box_clearance_is_the_lowest_point_above_a_box_under_the_floor():
    from pydrake.systems.framework import DiagramBuilder

    from srs_drake.assembly.arm_setup import set_up_arm
    from srs_drake.plant.arm_contact import box_clearance, shape_heights

    s = load_scenario("elbow")
    a = set_up_arm(s, DiagramBuilder())
    rng = np.random.default_rng(38)
    q = np.asarray(s.arm.q_task) + rng.normal(0.0, 0.4, (300, 7))
    under = BoxSpec(size=[5.0, 5.0, 0.1], position=[0.0, 0.0, -1.05])  # top at z = -1
    d = box_clearance(a.model, q, [under])
    # What no joint beyond the first moves (the base) has one lowest point for every q.
    base_bottom = box_clearance(a.model, q[:1], [under])[0] - 1.0
    expected = np.minimum(shape_heights(a.geometry, q).min(axis=1), base_bottom) + 1.0
    np.testing.assert_allclose(d, expected, atol=1e-6)
    # A box through the elbow is entered; the same box far away is not.
    p = a.arm.points(np.asarray(s.arm.q_task))["E"]
    through = BoxSpec(size=[0.1, 0.1, 0.1], position=list(p))
    assert box_clearance(a.model, np.asarray(s.arm.q_task)[None], [through])[0] < -0.04
    assert np.isinf(box_clearance(a.model, q[:3], []).min())


def test_scenario_keys_of_the_world_are_checked(tmp_path):
    def load(text):
        path = tmp_path / "s.yaml"
        path.write_text(text)
        return load_scenarios(path)

    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.human_arm\.duration"):
        load("x:\n  obstacles:\n    - shape: human_arm\n      human_arm: {duration: 0}\n")
    with pytest.raises(ScenarioError, match=r"boxes\[0\]\.size"):
        load("x:\n  boxes:\n    - size: [1, 0, 1]\n")
    with pytest.raises(ScenarioError, match=r"cameras\[1\]\.period"):
        load("x:\n  cameras:\n    - {}\n    - {period: 0.05}\n")
    with pytest.raises(ScenarioError, match="'camera' and cameras are both given"):
        load("x:\n  camera: {noise: true}\n  cameras:\n    - {}\n")
    s = load("x:\n  cameras:\n    - {}\n    - {position: [-1.3, 0, 1.2]}\n")["x"]
    assert len(s.all_cameras()) == 2 and s.first_camera() is s.cameras[0]
    with pytest.raises(ScenarioError, match="real-arm processes take one"):
        s.one_camera()


def test_shipped_world_scenarios_load():
    scenarios = load_scenarios(BEYOND)
    reach = scenarios["human-reach"]
    assert reach.obstacle.shape == "human_arm" and len(reach.boxes) == 1
    assert 0.5 <= reach.obstacle.human_arm.peak_speed() <= 1.5  # a person's hand
    assert len(scenarios["hidden-two-cameras"].all_cameras()) == 2


def _diagram_at(s, t, method="stop-only"):
    from pydrake.systems.analysis import Simulator

    from srs_drake.assembly.diagram import build_diagram

    built = build_diagram(s, method=method)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    ctx.SetTime(t)
    return built, ctx


def _depth(built, ctx, name):
    camera = built.systems[name]
    image = camera.depth_image_32F_output_port().Eval(camera.GetMyContextFromRoot(ctx))
    return np.asarray(image.data)[:, :, 0].copy()


def test_the_second_camera_sees_what_the_arm_hides_from_the_first():
    """The hidden scenario's sphere, parked behind the forearm: the extraction on the
    first camera alone finds it only partly or not at all; fused with the opposite
    camera, the nearest point is the sphere's, at its true distance from the arm."""
    s = load_scenario("hidden-two-cameras", BEYOND)
    t_park = s.obstacle.waypoints[-1][0]
    built, ctx = _diagram_at(s, t_park)
    extractor = built.systems["obstacle_extractor"]
    q = np.asarray(s.arm.q_task)
    depths = [_depth(built, ctx, n) for n in ("rgbd_sensor", "rgbd_sensor_1")]
    kinect = s.first_camera()
    depths = [np.where((d >= kinect.z_min) & (d <= kinect.z_max), d, 0.0) for d in depths]
    one, d_one = extractor.extract_all([depths[0], None], q)
    both, d_both = extractor.extract_all(depths, q)
    centre = np.asarray(s.obstacle.waypoints[-1][1:])
    assert both.shape[0] == 1
    assert abs(np.linalg.norm(both[0] - centre) - s.obstacle.radius) < 0.01
    assert d_one.size == 0 or d_both[0] <= d_one[0]
    seen_by_second = extractor.extract_all([None, depths[1]], q)[0]
    assert seen_by_second.shape[0] == 1


def test_a_declared_table_is_seen_but_is_not_an_obstacle():
    s = load_scenario("human-reach", BEYOND)
    s.obstacle = ObstacleSpec(waypoints=[[0.0, 3.0, 3.0, 3.0]])  # far outside the box
    built, ctx = _diagram_at(s, 0.0)
    depth = _depth(built, ctx, "rgbd_sensor")
    extractor = built.systems["obstacle_extractor"]
    q = np.asarray(s.arm.q_task)
    assert extractor.extract(depth, q)[0].shape[0] == 0
    box = s.boxes[0]
    s.boxes = []
    built_blind, ctx_blind = _diagram_at(s, 0.0)
    unknown = built_blind.systems["obstacle_extractor"]
    points = unknown.extract(depth, q)[0]  # the same image, the table not declared
    assert points.shape[0] == 1 and abs(box.signed_distance(points[0])) < 0.01


def test_the_capsule_clearance_over_several_shapes_is_the_exhaustive_search():
    """segment_to_convex_shapes_min (the monitor's clearance of a capsule obstacle) is
    the least of segment_to_convex_min over every shape, on random spheres, cylinders
    and segments: the pruned search never misses the shape that holds the minimum."""
    from srs_drake.core.geometry import (
        cylinder_signed_distance,
        segment_to_convex_min,
        segment_to_convex_shapes_min,
        sphere_signed_distance,
    )
    from srs_drake.core.human_arm import axis_rotation

    rng = np.random.default_rng(39)
    for _ in range(2000):
        fns = []
        for _ in range(int(rng.integers(1, 9))):
            c = rng.uniform(-0.5, 0.5, 3)
            if rng.uniform() < 0.4:
                r = rng.uniform(0.02, 0.1)
                fns.append(lambda p, c=c, r=r: sphere_signed_distance(p, c, r))
            else:
                X = np.eye(4)
                X[:3, :3], X[:3, 3] = axis_rotation(rng.normal(size=3)), c
                r, L = rng.uniform(0.02, 0.1), rng.uniform(0.05, 0.4)
                fns.append(lambda p, X=X, r=r, L=L: cylinder_signed_distance(p, X, r, L))
        a, b = rng.uniform(-0.6, 0.6, 3), rng.uniform(-0.6, 0.6, 3)
        exhaustive = min(segment_to_convex_min(fn, a, b) for fn in fns)
        assert segment_to_convex_shapes_min(fns, a, b) == pytest.approx(exhaustive, abs=1e-9)


def test_human_reach_draws_are_a_persons_reach_at_the_arm():
    """heldout-human's draws: the same for the two-camera campaign, the fingertip's peak
    speed within a person's range, the shoulder away from the base, the fingertip at a
    point of the arm, a table in some draws and then clear of the arm's task."""
    from srs_drake.tools.campaign.config import load_campaign, resolve_campaign_path
    from srs_drake.tools.campaign.sampling import sample_run

    one = load_campaign(resolve_campaign_path("heldout-human"))
    two = load_campaign(resolve_campaign_path("heldout-human-2cam"))
    tables, runs = 0, 0
    for index in range(24):
        try:
            s, draws = sample_run(one, index)
        except ValueError:  # a start pose or task out of reach: an error row, as ever
            continue
        s2, draws2 = sample_run(two, index)
        assert draws == draws2 and s.obstacle.human_arm == s2.obstacle.human_arm
        assert s.boxes == s2.boxes and len(s2.all_cameras()) == 2
        reach = s.obstacle.human_arm
        assert one.human.peak_speed[0] <= reach.peak_speed() <= one.human.peak_speed[1] + 1e-9
        assert math.hypot(*reach.shoulder[:2]) >= one.human.min_standoff
        np.testing.assert_allclose(reach.fingertip_at(reach.start + reach.duration), reach.target)
        assert s.duration >= reach.end_time()
        runs += 1
        tables += bool(s.boxes)
    assert runs >= 18 and 3 <= tables <= runs - 3


@pytest.mark.slow
@pytest.mark.parametrize(
    "method, box",
    [
        # where each method's avoidance of the elbow experiment's obstacle carries the arm
        ("path-barrier", BoxSpec(size=[0.3, 0.2, 0.3], position=[0.27, -0.38, 0.5])),
        ("qp-vel", BoxSpec(size=[0.3, 0.1, 0.3], position=[0.27, -0.22, 0.6])),
        ("rvg-plus", BoxSpec(size=[0.3, 0.2, 0.3], position=[0.27, -0.38, 0.5])),
    ],
)
def test_a_method_that_knows_a_declared_box_avoids_around_it(method, box):
    """The elbow experiment with a box where the method's swing would take the arm: run
    without the box, the arm enters the box's volume; with the box declared (the known
    world), the method keeps off it and still avoids the obstacle."""
    from srs_drake.assembly.simulate import run_method
    from srs_drake.plant.arm_contact import box_clearance

    s = load_scenario("elbow")
    s.method = method
    built, logs, free = run_method(s, method, progress=False)
    q = np.asarray(logs["arm_state"][1])[:7].T[::20]
    assert not free["collided"]
    assert min(float(box_clearance(built.model, x, [box]).min()) for x in q) < -0.05
    s.boxes = [box]
    _, _, known = run_method(s, method, progress=False)
    assert known["min_box_clearance_m"] > 0.0
    assert not known["collided"] and known["min_clearance_m"] > 0.0, known["min_clearance_m"]
