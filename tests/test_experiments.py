"""The whole diagram: the paper's four experiments end to end (slow), scenario files,
the command line, and the committed diagram picture."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from srs_drake.assembly.diagram import build_diagram
from srs_drake.assembly.scenario import ScenarioError, load_scenario, load_scenarios
from srs_drake.assembly.simulate import METRIC_KEYS, run_scenario, simulate
from srs_drake.plant.arm_geometry import ArmGeometry
from srs_drake.tools.report import normalized_dot

from .arm_files import assert_only_known_contacts
from .conftest import chromium_screenshot

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def paper():
    return load_scenarios(ROOT / "srs_drake" / "scenarios" / "paper.yaml")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tip", "wrist", "elbow", "minor-risk"])
def test_paper_experiment(paper, name):
    """Avoidance beats the baseline's minimum clearance by >= 3 cm without touching the
    obstacle or itself (the floor only in wrist: tests.arm_files.FLOOR_CONTACT),
    the baseline comes within 2 cm or collides; no NaN, no joint-limit violation, no IK
    failure; reaction latency <= one camera frame + one RVG period; in minor-risk the tip
    stays within 1 mm and 1 mrad of the task pose."""
    s = paper[name]
    s.duration = min(s.duration, 4.0)  # the obstacle is parked on the arm by then
    r = run_scenario(s, progress=False)
    m = r.metrics
    assert set(m) == set(METRIC_KEYS)
    print(json.dumps(m))
    assert m["min_clearance_baseline_m"] < 0.02
    assert_only_known_contacts(name, m)
    assert m["min_clearance_m"] >= m["min_clearance_baseline_m"] + 0.03
    assert r.extra["all_finite"]
    assert m["joint_limit_violations"] == 0 and m["ik_failures"] == 0
    assert 0.0 <= m["reaction_latency_s"] <= 1 / 30 + 0.12 + 1e-9
    assert m["camera_frames"] == round(s.duration * 30) and m["rvg_updates"] > 0
    if name == "minor-risk":
        assert m["max_tip_position_deviation_m"] < 1e-3
        assert m["max_tip_orientation_deviation_rad"] < 1e-3
        assert m["max_arm_angle_excursion_rad"] > 0.3


def test_offline_clearance_equals_the_clearance_monitor(paper):
    s = paper["elbow"]
    s.duration = 1.5
    built = build_diagram(s, method="none")
    logs, _ = simulate(built, progress=False)
    geometry = ArmGeometry(built.plant, built.scene_graph, built.instance, built.arm)
    t, x = logs["arm_state"]
    offline = geometry.clearance(x[:7].T, logs["obstacle_center"][1].T, 0.05)
    tm, monitor = logs["clearance"]
    idx = np.searchsorted(t, tm)
    np.testing.assert_allclose(offline[idx], monitor[0], atol=1e-9)


# ---------------------------------------------------------------- scenario files


def write(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_a_small_scenario_gets_every_default(tmp_path):
    path = write(
        tmp_path,
        """
        my-approach:
          duration: 5.0
          arm: { q_task: [0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0] }
          obstacle:
            radius: 0.05
            waypoints:
              - [0.0, 0.9, 0.0, 0.9]
              - [3.0, 0.55, 0.0, 0.75]
          reaction: { modes: [tip, wrist, arm] }
        second: {}
        """,
    )
    scenarios = load_scenarios(path)
    assert list(scenarios) == ["my-approach", "second"]
    s = scenarios["second"]
    assert s.reaction.d_max == 0.8 and s.reaction.rho == 0.25 and s.reaction.period == 0.12
    assert s.votg.period == 0.001 and s.camera.width == 640 and s.name == "second"


@pytest.mark.parametrize(
    "body, words",
    [
        ("bad: { duraton: 3.0 }", ["duraton"]),
        ("bad: { duration: fast }", ["duration"]),
        ("bad: { duration: -1.0 }", ["'duration'", "positive"]),
        ("bad: { obstacle: { radius: -0.05 } }", ["obstacle.radius"]),
        ("bad: { obstacle: { waypoints: [[0.0, 1.0, 2.0]] } }", ["obstacle.waypoints[0]"]),
        (
            "bad: { obstacle: { waypoints: [[1.0, 0, 0, 1], [0.5, 0, 0, 1]] } }",
            ["obstacle.waypoints[1]", "increase"],
        ),
        ("bad: { reaction: { modes: [tip, elbow] } }", ["reaction.modes", "elbow"]),
        ("bad: [1, 2]", ["mapping"]),
        ("bad: { method: fastest }", ["'method'", "rvg-event"]),
        ("bad: { baseline: moveit }", ["'baseline'", "stop-only"]),
        ("bad: { reaction: { trigger: often } }", ["reaction.trigger"]),
        ("bad: { reaction: { num_points: 2, weights: [1.0] } }", ["reaction.weights"]),
        ("bad: { task: { waypoints: [[0.0, 0.1, 0.0, 0.0]] } }", ["task.waypoints[0]", "5"]),
        ("bad: { obstacles: [{ radius: 0.0 }] }", ["obstacles[0].radius"]),
        ("bad: { obstacle: {}, obstacles: [{}] }", ["either 'obstacle' or 'obstacles'"]),
        ("bad: { stop_only: { d_thr: 0.0 } }", ["stop_only"]),
    ],
)
def test_malformed_scenarios_are_refused_in_one_line(tmp_path, body, words):
    path = write(tmp_path, body + "\n")
    with pytest.raises(ScenarioError) as info:
        load_scenarios(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and "'bad'" in message
    for w in words:
        assert w in message


def test_cli_refuses_a_malformed_file_with_one_line_and_exit_2(tmp_path):
    path = write(tmp_path, "bad: { obstacle: { radius: -1 } }\n")
    out = subprocess.run(
        [sys.executable, "-m", "srs_drake.tools.cli", "run", "--scenarios", str(path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "obstacle.radius" in lines[0] and "Traceback" not in out.stderr
    out = subprocess.run(
        [sys.executable, "-m", "srs_drake.tools.cli", "list"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "minor-risk" in out.stdout


@pytest.mark.slow
def test_cli_runs_a_user_written_scenario(tmp_path):
    path = write(
        tmp_path,
        """
        side-pass:
          description: "a new obstacle path: across the forearm from the side"
          duration: 1.5
          obstacle:
            waypoints:
              - [0.0, 0.40, 0.6, 0.59]
              - [1.5, 0.40, 0.15, 0.59]
        """,
    )
    out_dir = tmp_path / "out"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "srs_drake.tools.cli",
            "run",
            "side-pass",
            "--scenarios",
            str(path),
            "--out",
            str(out_dir),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    folder = out_dir / "side-pass"
    metrics = json.loads((folder / "metrics.json").read_text())
    keys = [k for k in metrics if k != "provenance" and not k.endswith("_why")]
    assert keys == list(METRIC_KEYS) and metrics["scenario"] == "side-pass"
    for name in ("trajectories.png", "clearance.png", "replay.html", "log.npz"):
        assert (folder / name).stat().st_size > 1000, name
    html = (folder / "replay.html").read_text()
    assert "<script src" not in html  # self-contained: it opens offline
    assert (out_dir / "summary.md").read_text().count("side-pass") == 1


@pytest.mark.slow
@pytest.mark.xdist_group("chromium")  # one Chromium at a time: each renders on the CPU
def test_replay_opens_offline_in_headless_chromium_and_shows_the_arm(tmp_path):
    """replay.html rendered by Debian's chromium from file:// with every host name
    unresolvable: the screenshot is not blank and shows the arm's orange joints."""
    import shutil

    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("chromium is not installed (.ci/run installs it)")
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = "localhost"
    meshcat = Meshcat(params)
    s = load_scenario("elbow")
    s.duration = 0.5
    run_scenario(s, baseline=False, meshcat=meshcat)
    html = tmp_path / "replay.html"
    html.write_text(meshcat.StaticHtml())
    shot = tmp_path / "replay.png"
    chromium_screenshot(
        chromium,
        [
            "--use-gl=swiftshader",
            "--enable-unsafe-swiftshader",
            "--host-resolver-rules=MAP * ~NOTFOUND",
            "--window-size=800,600",
            # A real-time stop, not --virtual-time-budget: with the virtual clock this
            # Chromium (156) hung before its screenshot in 5 of 6 runs of the same page.
            "--timeout=8000",
            f"--screenshot={shot}",
            html.as_uri(),
        ],
        tmp_path,
    )
    import matplotlib.image

    img = matplotlib.image.imread(str(shot))[:, :, :3]
    assert img.std() > 0.05  # not a blank page
    orange = (
        (img[:, :, 0] > 0.8) & (img[:, :, 1] > 0.3) & (img[:, :, 1] < 0.6) & (img[:, :, 2] < 0.3)
    )
    assert np.count_nonzero(orange) > 50  # the arm's joint spheres


# ---------------------------------------------------------------- the diagram picture


def test_committed_diagram_is_current():
    """diagrams/srs_drake.dot is what `srs-drake diagram` writes for today's code."""
    built = build_diagram(load_scenario("tip"))
    committed = (ROOT / "diagrams" / "srs_drake.dot").read_text()
    assert normalized_dot(built.diagram) == committed, "run `srs-drake diagram`"
    # The pipeline's systems, each once, and beside them only the task source and logs.
    names = [s.get_name() for s in built.diagram.GetSystems()]
    pipeline = {
        "plant",
        "scene_graph",
        "scripted_obstacle",
        "rgbd_sensor",
        "depth_sensor",
        "obstacle_extractor",
        "reaction_vector_generator",
        "command_stream",
        "impedance_controller",
        "clearance_monitor",
        "task_pose",
    }
    assert len(names) == len(set(names))
    assert pipeline <= set(names), pipeline - set(names)
    assert all(n.startswith("log_") for n in set(names) - pipeline), set(names) - pipeline
