"""The scenarios beyond the paper (srs_drake/scenarios/beyond.yaml): sensor faults, two
obstacles, a crossing obstacle with the return to the task, a partly hidden obstacle,
and the baselines. End to end: rendered depth images, the real plant, the analytic IK."""

import math

import numpy as np
import pytest

from srs_drake.assembly.scenario import load_scenario, load_scenarios, resolve_scenarios_path
from srs_drake.assembly.simulate import run_method
from srs_drake.systems.depth_sensor import DepthSensorStatus
from srs_drake.systems.reaction_vector_generator import RvgStatus

from .arm_files import assert_only_known_contacts

BEYOND = resolve_scenarios_path("beyond")
# Long enough for the elbow obstacle to arrive (2.47 s) and sit on the arm for 1.5 s.
FAULT_DURATION = 4.0
# With noise and dropped frames the minimum clearance stays within this of the clean run.
FAULT_MARGIN_M = 0.02
ELBOW_SPEED = 0.3  # m/s, the elbow obstacle's approach speed


def _run(name, method=None, duration=None):
    s = load_scenario(name, BEYOND if name not in ("elbow", "tip") else None)
    if duration:
        s.duration = duration
    return run_method(s, method or s.method, progress=False)


@pytest.fixture(scope="module")
def clean_elbow():
    return _run("elbow", duration=FAULT_DURATION)[2]


def _safe(m, name=""):
    assert m["all_finite"], "NaN or inf in the state"
    assert m["joint_limit_violations"] == 0
    assert m["ik_failures"] == 0
    assert_only_known_contacts(name, m)


def test_shipped_beyond_scenarios_load():
    names = set(load_scenarios(BEYOND))
    assert {"crossing", "two-obstacles", "hidden", "elbow-noise", "elbow-dropped-frames"} <= names
    assert {f"elbow-latency-{k}" for k in (1, 2, 3, 4)} <= names


@pytest.mark.slow
@pytest.mark.parametrize("name", ["elbow-noise", "elbow-dropped-frames"])
def test_noise_and_dropped_frames_stay_near_the_clean_run(name, clean_elbow):
    _, logs, m = _run(name, duration=FAULT_DURATION)
    _safe(m)
    assert m["min_clearance_m"] >= clean_elbow["min_clearance_m"] - FAULT_MARGIN_M
    status = DepthSensorStatus(*logs["camera_status"][1][:, -1])
    if name == "elbow-dropped-frames":
        assert status.dropped > 0.15 * status.captured, "frames were really dropped"


@pytest.mark.slow
@pytest.mark.parametrize("frames", [1, 2, 3, 4])
def test_latency_costs_at_most_the_obstacle_travel(frames, clean_elbow):
    _, _, m = _run(f"elbow-latency-{frames}", duration=FAULT_DURATION)
    _safe(m)
    # k frames of latency let the obstacle come k * 33 ms * 0.3 m/s closer before the arm
    # reacts (1 cm a frame); the clearance loses no more than that and 5 mm.
    travel = frames / 30.0 * ELBOW_SPEED
    assert m["min_clearance_m"] >= clean_elbow["min_clearance_m"] - travel - 0.005


@pytest.mark.slow
def test_crossing_obstacle_leaves_and_the_arm_returns():
    s = load_scenario("crossing", BEYOND)
    _, _, m = run_method(s, "rvg", progress=False)
    _safe(m)
    _, _, b = run_method(s, "none", progress=False)
    assert b["collided"] and m["min_clearance_m"] > 0.02
    # lambda = 0.2 brings the arm back within 1 cm / 0.02 rad of the task pose.
    assert math.isfinite(m["return_time_s"]) and 0.0 < m["return_time_s"] < 3.0


@pytest.mark.slow
def test_two_obstacles_are_both_seen_and_avoided():
    _, logs, m = _run("two-obstacles")
    _safe(m, "two-obstacles")
    found = logs["obstacle_found"][1]
    assert found.shape[0] == 2 and np.any(np.all(found > 0.5, axis=0)), "two clusters at once"
    _, _, b = _run("two-obstacles", "none")
    assert b["collided"]


@pytest.mark.slow
def test_hidden_obstacle_is_mostly_occluded_and_still_avoided():
    from pydrake.systems.analysis import Simulator

    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.core.perception import CameraIntrinsics, look_at

    s = load_scenario("hidden", BEYOND)
    # The rendered depth at the parking time, with the arm at the task pose, against the
    # sphere alone (ray-sphere intersection per pixel): how much of it the camera sees.
    s_cam = build_diagram(s, method="stop-only")
    sim = Simulator(s_cam.diagram)
    ctx = sim.get_mutable_context()
    ctx.SetTime(s.obstacle.waypoints[-1][0])
    camera = s_cam.systems["rgbd_sensor"]
    depth = camera.depth_image_32F_output_port().Eval(camera.GetMyContextFromRoot(ctx)).data
    depth = np.asarray(depth)[:, :, 0]
    cam = s.camera
    intr = CameraIntrinsics.from_fov_y(cam.width, cam.height, math.radians(cam.fov_y_deg))
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    ray_C = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], -1)
    d = ray_C @ look_at(cam.position, cam.target).T  # world rays, unit depth along z_C
    c = np.array(s.obstacle.waypoints[-1][1:]) - np.array(cam.position)
    b_ = np.einsum("hwi,i->hw", d, c)
    a_ = np.einsum("hwi,hwi->hw", d, d)
    disc = b_**2 - a_ * (c @ c - s.obstacle.radius**2)
    mask = disc > 0
    z_sphere = np.where(mask, (b_ - np.sqrt(np.maximum(disc, 0.0))) / a_, np.inf)
    visible = mask & (np.abs(depth - np.where(mask, z_sphere, 0.0)) < 0.005)
    fraction = visible.sum() / mask.sum()
    assert mask.sum() > 200 and 0.05 < fraction < 0.6, fraction
    _, _, m = _run("hidden")
    _safe(m)
    _, _, b = _run("hidden", "none")
    assert b["collided"]


@pytest.mark.slow
def test_event_trigger_cuts_the_latency_and_stop_only_cannot_move_away():
    s = load_scenario("elbow")
    s.duration = FAULT_DURATION
    _, logs_p, periodic = run_method(s, "rvg", progress=False)
    _, logs_e, event = run_method(s, "rvg-event", progress=False)
    _safe(periodic)
    _safe(event)
    # One camera frame plus the extraction and 2 ms, against up to a frame and 120 ms.
    assert event["reaction_latency_s"] <= 1 / 30 + 0.004
    assert event["reaction_latency_s"] < periodic["reaction_latency_s"]
    event_updates = RvgStatus(*logs_e["rvg_status"][1][:, -1]).event_updates
    assert event_updates > 0  # event-triggered updates happened
    # The reaction per second is the periodic one's: the clearance is comparable.
    assert abs(event["min_clearance_m"] - periodic["min_clearance_m"]) < 0.02
    _, logs_s, stop = run_method(s, "stop-only", progress=False)
    _, _, none = run_method(s, "none", progress=False)
    # The arm holds a still task pose: scaling its speed cannot move it away.
    assert stop["collided"] and abs(stop["min_clearance_m"] - none["min_clearance_m"]) < 1e-3
    scale = logs_s["speed_scale"][1][0]
    assert scale.min() < 0.01 and scale.max() == 1.0
