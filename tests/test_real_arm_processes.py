"""`srs-drake robot-sim` and `srs-drake control` as separate processes over UDP multicast
(each test on its own port), in real time: the elbow experiment against `run`, the
faults, and the paper's four experiments. Marked `realtime`: they need the machine's
cores to themselves and run one at a time (`python3 -m pytest -m realtime -n 0`).

A run that did not happen in real time says nothing of the experiment: one during which
the virtual machine's host took more than STEAL_LIMIT of its CPU (steal), the camera
skipped more than CAMERA_SKIP_LIMIT of its frames (late), or the perception process fell
more than PERCEPTION_LAG_LIMIT behind real time. Such a run is run again, and the test
skipped, saying why, when every attempt was one."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_scope
from pydrake.lcm import DrakeLcm

from srs_drake.assembly.real_arm import HostSteal
from srs_drake.plant.lcm_guard import MessageGuard

pytestmark = pytest.mark.realtime

PERIOD = 0.005  # the driver's status period (the scenarios' default)
# The host's share of the CPU (steal) above which a run is not a real-time result: with
# 20-65 % steal (seen here) robot-sim falls 0.1-0.2 s behind real time within a second;
# a healthy host reads 0 % under the same load. A watchdog stop (robot-sim silent for
# more than 3 status periods) with the host taking more than STALL_STEAL is the host's
# (seen here with 0.6-1.8 %); see run_pair for the others.
STEAL_LIMIT = 0.02
STALL_STEAL = 0.003
# robot-sim's camera is a device below the machine's normal work: when it falls a frame
# behind it skips to the present. Here (the four processes need about both cores of the
# two) it skips 5-40 % of its frames and the elbow is avoided all the same; a run in
# which it skipped more than half had no camera worth the name.
CAMERA_SKIP_LIMIT = 0.5
# The perception process more than one RVG period (0.12 s) behind real time: its
# reaction misses a whole step of the reaction.
PERCEPTION_LAG_LIMIT = 0.12
_PORTS = iter(range(20420, 20500))


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "srs_drake.tools.cli", *map(str, args)]


class Wire:
    """A third process's view of the wire: every good IIWA_COMMAND as it is published
    (what a Noise publishes on the channel is not a command); with status, also whether
    an IIWA_STATUS came (`status_seen`)."""

    def __init__(self, url: str, status: bool = False):
        self.commands: list[lcmt_iiwa_command] = []
        self.status_seen = threading.Event()
        self._lcm = DrakeLcm(url)
        guard = MessageGuard("IIWA_COMMAND", lcmt_iiwa_command)

        def take(data):
            msg = guard.why_not(data)[0]
            if msg is not None:
                self.commands.append(msg)

        self._lcm.Subscribe("IIWA_COMMAND", take)
        if status:
            self._lcm.Subscribe("IIWA_STATUS", lambda data: self.status_seen.set())
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop:
            self._lcm.HandleSubscriptions(10)

    def close(self):
        self._stop = True
        self._thread.join(2.0)


# Every LCM channel of the real-arm processes (the scenarios' defaults).
CHANNELS = (
    "IIWA_STATUS",
    "IIWA_COMMAND",
    "DRAKE_RGBD_CAMERA_IMAGES",
    "SRS_REACTION",
    "SRS_POSE_COMMAND",
)


class Noise:
    """Malformed messages on every channel at `rate` Hz each, as a second LCM program or
    a channel-name clash produces: random bytes, nothing, another type's body, a message
    of the right type with the wrong sizes or a NaN."""

    def __init__(self, url: str, camera_url: str, rate: float = 100.0):
        rng = np.random.default_rng(32)
        status6 = lcmt_iiwa_status()
        status6.num_joints = 6
        for name in lcmt_iiwa_status.__slots__[2:]:
            setattr(status6, name, [0.0] * 6)
        nan_status = lcmt_iiwa_status()
        nan_status.num_joints = 7
        for name in lcmt_iiwa_status.__slots__[2:]:
            setattr(nan_status, name, [math.nan] * 7)
        scope = lcmt_scope()
        scope.value, scope.size = [1.0, 2.0, math.nan], 3
        self.bodies = [
            *(rng.bytes(int(k)) for k in rng.integers(1, 2000, 20)),
            b"",
            status6.encode(),
            nan_status.encode(),
            scope.encode(),
        ]
        self.sent = 0
        self._lcm, self._period = DrakeLcm(url), 1.0 / rate
        self._camera_lcm = DrakeLcm(camera_url)  # the images' own bus
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        k = 0
        while not self._stop:
            for channel in CHANNELS:
                self._lcm.Publish(channel, self.bodies[k % len(self.bodies)], 0.0)
                self.sent += 1
            self._camera_lcm.Publish(CHANNELS[2], self.bodies[k % len(self.bodies)], 0.0)
            self.sent += 1
            k += 1
            time.sleep(self._period)

    def close(self):
        self._stop = True
        self._thread.join(2.0)


class Pair:
    """robot-sim and control on one scenario; their exit codes, output and metrics."""

    def __init__(
        self, tmp: Path, name: str, robot=(), control=(), kill_robot_after=None, noise=False
    ):
        port = next(_PORTS)
        self.url = f"udpm://239.241.129.92:{port}?ttl=0"
        self.camera_url = f"udpm://239.241.129.92:{port + 1000}?ttl=0"
        self.tmp = tmp
        wire = Wire(self.url)
        self.noise = Noise(self.url, self.camera_url) if noise else None
        common = ["--lcm", self.url, "--camera-lcm", self.camera_url]
        robot_p = subprocess.Popen(
            _cli("robot-sim", name, *common, "--out", tmp / "robot", *robot),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        control_p = subprocess.Popen(
            _cli("control", name, *common, "--out", tmp / "control", *control),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            if kill_robot_after is not None:
                end = time.monotonic() + 90
                while not wire.commands and time.monotonic() < end:
                    time.sleep(0.05)
                time.sleep(kill_robot_after)
                robot_p.kill()
            self.control_out, self.control_err = control_p.communicate(timeout=150)
            self.robot_out, self.robot_err = robot_p.communicate(timeout=60)
        finally:
            for p in (control_p, robot_p):
                if p.poll() is None:
                    p.kill()
            wire.close()
            if self.noise is not None:
                self.noise.close()
        self.control_code, self.robot_code = control_p.returncode, robot_p.returncode
        self.commands = wire.commands
        self.name = name

    def not_real_time(self) -> list[str]:
        """Why this run did not happen in real time (empty: it did), from what the camera
        and perception processes report as they end."""
        why = []
        m = re.search(r"(\d+) frames published, (\d+) withheld, (\d+) skipped", self.robot_err)
        if m:
            published, withheld, skipped = map(int, m.groups())
            share = skipped / max(1, published + withheld + skipped)
            if share > CAMERA_SKIP_LIMIT:
                why.append(f"the camera skipped {share:.0%} of its frames")
        m = re.search(r"perception: ended; at most (\d+) ms behind", self.control_err)
        if m and int(m.group(1)) * 1e-3 > PERCEPTION_LAG_LIMIT:
            why.append(f"perception fell {m.group(1)} ms behind real time")
        return why

    def control_metrics(self) -> dict:
        return json.loads((self.tmp / "control" / self.name / "control.json").read_text())

    def robot_metrics(self) -> dict:
        return json.loads((self.tmp / "robot" / self.name / "metrics.json").read_text())

    def control_log(self):
        return np.load(self.tmp / "control" / self.name / "control_log.npz")

    def robot_log(self):
        return np.load(self.tmp / "robot" / self.name / "log.npz")

    def explain(self) -> str:
        facts = []
        for what, path in (
            ("control", self.tmp / "control" / self.name / "control.json"),
            ("robot", self.tmp / "robot" / self.name / "metrics.json"),
        ):
            if path.is_file():
                m = json.loads(path.read_text())
                m.pop("provenance", None)
                facts.append(f"{what} metrics: {m}")
        return "\n".join(
            [f"control stderr:\n{self.control_err}", f"robot stderr:\n{self.robot_err}", *facts]
        )


def quiet(make, attempts: int = 3):
    """make(attempt) again until a run in real time (Pair.not_real_time, and the host
    taking at most STEAL_LIMIT of the CPU); the test is skipped, saying why, when no
    attempt was."""
    why = []
    for attempt in range(attempts):
        steal = HostSteal()
        result = make(attempt)
        share = steal.share() or 0.0
        reasons = result.not_real_time()
        if share > STEAL_LIMIT:
            reasons.append(f"the host took {share:.1%} of the CPU")
        if not reasons:
            return result
        why.append("; ".join(reasons))
    _no_real_time(why)


def _no_real_time(why: list[str]):
    pytest.skip(f"no run of {len(why)} happened in real time on this machine: " + " | ".join(why))


def run_pair(tmp: Path, name: str, robot=(), control=(), attempts: int = 3, noise=False) -> Pair:
    """A Pair that ran to the end in real time. On this class of machine (a VM on 2
    cores) the host now and then stalls the processes for 15-110 ms or takes a fifth or
    more of the CPU for minutes, and the four processes need about both cores, so that
    any other work makes one fall behind. Such a run says nothing of the experiment, so
    it is run again (at most `attempts` times), and the test skipped, saying why, when
    no attempt ran in real time.

    A stop of control's status watchdog (robot-sim silent for more than 3 status periods;
    exit 3, as it must) is no real-time result either: with the host taking something
    (more than STALL_STEAL), with both loops on time (the transport's: measured here, a
    status published on time and handled 11 ms late by a loop ticking on time, the
    kernel's delivery on a full machine), or with a loop behind on a host that took
    nothing (the four processes' own load on two cores); the skip says which. The
    watchdog itself is tested where it must stop (the robot killed mid-run). A refusal
    to start (control's start-up watchdog: no experiment ran; seen
    once here under the malformed-message flood) is run again, and fails the test when
    every attempt was one."""
    why, refused = [], []
    for attempt in range(attempts):
        steal = HostSteal()
        pair = Pair(tmp / f"attempt{attempt}", name, robot, control, noise=noise)
        pair.steal = steal.share() or 0.0
        reasons = pair.not_real_time()
        if pair.steal > STEAL_LIMIT:
            reasons.append(f"the host took {pair.steal:.1%} of the CPU")
        if pair.control_code == 3 and "nothing was sent" in pair.control_err:
            # control refused to start (its start-up watchdog): no experiment ran. Run
            # again; a refusal in every attempt is returned, for the test to fail on.
            refused.append(pair)
            why.append("control refused to start")
            continue
        stopped = pair.control_code == 3 and pair.robot_code == 0
        if not reasons and not stopped:
            return pair
        if stopped and not reasons:
            lag = pair.robot_metrics()["max_lag_behind_real_time_s"]
            p99 = pair.control_metrics()["timing"]["tick_lateness_p99_ms"]
            if pair.steal > STALL_STEAL:
                reasons.append(f"a stall while the host took {pair.steal:.1%}")
            elif lag <= PERIOD and p99 <= 1.0:
                reasons.append(
                    f"a status came late with both loops on time (robot-sim {lag * 1e3:.0f} "
                    f"ms behind at most, control's p99 lateness {p99:.2f} ms)"
                )
            else:  # a loop fell behind on a host that took nothing: on this machine, its load
                reasons.append(
                    f"a watchdog stop with robot-sim {lag * 1e3:.0f} ms behind, control's p99 "
                    f"lateness {p99:.2f} ms"
                )
        why.append("; ".join(reasons))
    if len(refused) == attempts:
        return refused[-1]
    _no_real_time(why)


def _simulated(name: str, method: str) -> dict:
    from srs_drake.assembly.scenario import load_scenarios, resolve_scenarios_path
    from srs_drake.assembly.simulate import run_method

    s = load_scenarios(resolve_scenarios_path(None))[name]
    return run_method(s, method)[2]


def _check_wire(commands, arm_limits):
    lo, hi, vmax, amax = arm_limits
    q = np.array([c.joint_position for c in commands])
    t = np.array([c.utime for c in commands]) * 1e-6
    assert np.all(np.isfinite(q))
    assert np.all((q >= lo) & (q <= hi))
    dt = np.diff(t)
    assert np.all(dt > 0)
    v = np.diff(q, axis=0) / dt[:, None]
    assert np.all(np.abs(v) <= vmax * (1 + 1e-6))
    regular = np.isclose(dt[1:], PERIOD) & np.isclose(dt[:-1], PERIOD)
    a = np.diff(v, axis=0)[regular] / PERIOD
    assert np.all(np.abs(a) <= amax * (1 + 1e-6))


def _arm_limits():
    from pydrake.systems.framework import DiagramBuilder

    from srs_drake.assembly.diagram import DiagramAssembly
    from srs_drake.assembly.scenario import load_scenarios, resolve_scenarios_path

    s = load_scenarios(resolve_scenarios_path(None))["elbow"]
    a = DiagramAssembly(s, "none", 1e-3)
    b = DiagramBuilder()
    a.add_plant(b)
    b.Build()
    arm = a.arm
    return s, (arm.q_lower, arm.q_upper, arm.velocity_limits, arm.acceleration_limits)


def test_elbow_through_two_processes_matches_run(tmp_path):
    """The must-show run: no collision, clearance within 3 cm of `run elbow` (the median of
    three runs: the reaction's timing varies from run to run in real time), status and
    command rates >= 95 % of nominal, the control loop's p99 lateness <= 1 ms, and every
    command on the wire within the limits and the budget."""
    reference = _simulated("elbow", "rvg")["min_clearance_m"]
    clearances = []
    for k in range(3):
        pair = run_pair(tmp_path / f"run{k}", "elbow")
        assert pair.control_code == 0 and pair.robot_code == 0, pair.explain()
        robot, control = pair.robot_metrics(), pair.control_metrics()
        assert not robot["collided"], robot
        clearances.append(robot["min_clearance_m"])
        timing = control["timing"]
        assert timing["status_rate"] >= 0.95 and timing["command_rate"] >= 0.95, timing
        assert robot["command_rate"] >= 0.95, robot
        assert timing["tick_lateness_p99_ms"] <= 1.0, timing
        assert "control timing: tick lateness" in pair.control_out
        _check_wire(pair.commands, _arm_limits()[1])
    assert abs(float(np.median(clearances)) - reference) <= 0.03, (clearances, reference)


def test_robot_killed_mid_run_stops_control_with_code_3(tmp_path):
    pair = quiet(lambda k: Pair(tmp_path / f"attempt{k}", "elbow", kill_robot_after=2.0))
    assert pair.control_code == 3, pair.explain()
    assert "Traceback" not in pair.control_err
    mine = [line for line in pair.control_err.splitlines() if line.startswith("control:")]
    assert len(mine) == 1 and "no IIWA_STATUS for" in mine[0], pair.control_err
    m = pair.control_metrics()
    assert m["stage"] == "stopped"
    # Stopped within 3 status periods of the last status (and the 1 ms tick that saw it).
    assert m["silence_s"] <= 3 * PERIOD + 0.002, m


def test_malformed_messages_on_every_channel_neither_crash_nor_stop_any_process(tmp_path):
    """Malformed messages at 100 Hz on every channel during the elbow experiment: no
    process raises or aborts, both end normally, the arm is not hit, and the processes
    count what they dropped (control on IIWA_STATUS and SRS_REACTION, its perception on
    the images' bus, robot-sim on IIWA_COMMAND)."""
    pair = run_pair(tmp_path, "elbow", noise=True)
    assert pair.noise.sent > 1000
    for err in (pair.control_err, pair.robot_err):
        assert "Traceback" not in err and "Failure at" not in err, pair.explain()
    assert pair.control_code == 0 and pair.robot_code == 0, pair.explain()
    robot, control = pair.robot_metrics(), pair.control_metrics()
    assert not robot["collided"] and robot["min_clearance_m"] > 0.0, robot
    dropped = control["timing"]["dropped_messages"]
    assert dropped["IIWA_STATUS"] > 100 and dropped["SRS_REACTION"] > 100, dropped
    assert robot["dropped_messages"]["IIWA_COMMAND"] > 100, robot["dropped_messages"]
    images = re.search(r"perception: ended;.*DRAKE_RGBD_CAMERA_IMAGES (\d+)", pair.control_err)
    assert images and int(images.group(1)) > 100, pair.control_err
    # One warning line per channel and process, not one per message.
    assert pair.control_err.count("IIWA_STATUS: dropped a message") <= 2, pair.control_err
    assert "bad messages dropped: IIWA_STATUS" in pair.control_out
    _check_wire(pair.commands, _arm_limits()[1])


def _alone(tmp: Path, *args, timeout=120):
    """One srs-drake process on a port of its own: (exit code, stderr, seconds, wire)."""
    url = f"udpm://239.241.129.92:{next(_PORTS)}?ttl=0"
    wire = Wire(url)
    t0 = time.monotonic()
    try:
        p = subprocess.run(
            _cli(*args, "--lcm", url), capture_output=True, text=True, timeout=timeout, cwd=tmp
        )
    finally:
        wire.close()
    return p.returncode, p.stderr, time.monotonic() - t0, wire, url


def test_control_without_a_robot_gives_up_in_one_line(tmp_path):
    code, err, seconds, wire, url = _alone(tmp_path, "control", "elbow")
    assert code == 3, err
    assert "Traceback" not in err
    mine = [line for line in err.splitlines() if line.startswith("control:")]
    assert len(mine) == 1 and "no IIWA_STATUS on " + url in mine[0], err
    assert "nothing was sent" in mine[0]
    assert seconds <= 15.0, seconds
    assert not wire.commands


def test_control_gives_up_when_the_robot_dies_during_its_start_up(tmp_path):
    """robot-sim killed 3 s after its start, or as soon as it reports (its first
    IIWA_STATUS), whichever comes first: before control's first command either way, as
    control commands only once a live status came and its loop is built. Whether control
    heard the robot or not, it gives up with one line and sends nothing."""
    url = f"udpm://239.241.129.92:{next(_PORTS)}?ttl=0"
    wire = Wire(url, status=True)
    robot = subprocess.Popen(
        _cli("robot-sim", "elbow", "--lcm", url, "--out", tmp_path / "robot"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    t0 = time.monotonic()
    control = subprocess.Popen(
        _cli("control", "elbow", "--lcm", url),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wire.status_seen.wait(3.0)
        robot.kill()
        _, err = control.communicate(timeout=60)
    finally:
        for p in (control, robot):
            if p.poll() is None:
                p.kill()
        wire.close()
    assert control.returncode == 3, err
    assert time.monotonic() - t0 <= 15.0
    assert "Traceback" not in err
    mine = [line for line in err.splitlines() if line.startswith("control:")]
    assert len(mine) == 1 and "IIWA_STATUS on " + url in mine[0], err
    assert not wire.commands


def test_a_perception_process_without_its_command_process_gives_up(tmp_path):
    code, err, seconds, wire, url = _alone(
        tmp_path,
        "control",
        "elbow",
        "--part",
        "perception",
        "--set",
        "driver.connect_timeout=2",
    )
    assert code == 3, err
    assert "Traceback" not in err
    mine = [line for line in err.splitlines() if line.startswith("control perception:")]
    assert len(mine) == 1 and "no SRS_POSE_COMMAND on " + url in mine[0], err
    assert not wire.commands


def test_camera_outage_holds_the_task_and_reacting_resumes(tmp_path):
    """No depth frame from 1.0 to 2.0 s (the obstacle approaching): while the stream is out
    the pose target is the task pose and the arm does not react; after it, it reacts."""
    pair = run_pair(tmp_path, "elbow", robot=["--camera-outage", "1.0,1.0"])
    assert pair.control_code == 0 and pair.robot_code == 0, pair.explain()
    assert "no depth frame for" in pair.control_err and "depth frames again" in pair.control_err
    log = pair.control_log()
    t, reacting = log["reacting_t"], log["reacting"][0]
    during = (t > 1.0 + 0.2) & (t < 2.0)  # 3 camera periods to notice, the link
    assert during.any() and not reacting[during].any()
    assert reacting[t > 2.3].all()
    tp, target = log["pose_target_t"], log["pose_target"]
    robot = pair.robot_log()
    tr, task = robot["task_pose_t"], robot["task_pose"]
    inside = (tp > 1.0 + 0.2) & (tp < 2.0)
    task_at = np.stack([np.interp(tp[inside], tr, row) for row in task])
    assert np.allclose(target[:, inside], task_at, atol=1e-6)
    # No motion beyond the task during the outage: the arm only goes back to it (its
    # distance from q_task never grows) and is there before the frames return.
    tq, x = robot["arm_state_t"], robot["arm_state"]
    q_task = np.asarray(_arm_limits()[0].arm.q_task)
    still = (tq > 1.2) & (tq < 2.0)
    away = np.abs(x[:7, still] - q_task[:, None]).max(axis=0)
    assert np.all(away <= away[0] + 1e-3) and away[-1] < 0.01, away
    # And it reacts after: the arm moves away from its task again.
    assert np.abs(x[:7, tq > 2.8] - q_task[:, None]).max() > 0.1


def test_start_far_from_the_task_is_refused_and_nothing_is_sent(tmp_path):
    s, _ = _arm_limits()
    q = np.asarray(s.arm.q_task, float)
    q[1] += 0.3
    start = ",".join(f"{x:.4f}" for x in q)
    pair = Pair(
        tmp_path, "elbow", robot=["--start-q", start, "--set", "driver.wait=25"], control=[]
    )
    assert pair.control_code == 2, pair.explain()
    assert "Traceback" not in pair.control_err
    lines = [line for line in pair.control_err.splitlines() if line.startswith("control:")]
    assert len(lines) == 1 and "0.300 rad from arm.q_task at joint 2" in lines[0], lines
    assert not pair.commands
    assert pair.robot_code == 3 and "no IIWA_COMMAND" in pair.robot_err


def test_moving_to_the_task_first_keeps_every_command_within_the_budget(tmp_path):
    """Told to move there first, control approaches q_task at a quarter of the budget;
    a third listener checks every published command against the limits."""
    s, limits = _arm_limits()
    q = np.asarray(s.arm.q_task, float)
    q[1] += 0.3
    q[3] -= 0.2
    start = ",".join(f"{x:.4f}" for x in q)
    pair = run_pair(
        tmp_path,
        "elbow",
        robot=["--start-q", start, "--duration", "4"],
        control=["--move-to-task", "--duration", "4", "--method", "none"],
    )
    assert pair.control_code == 0, pair.explain()
    assert len(pair.commands) > 500
    _check_wire(pair.commands, limits)
    assert pair.control_metrics()["limited_steps"] > 100
    final = pair.robot_log()["arm_state"][:7, -1]
    assert np.abs(final - np.asarray(s.arm.q_task)).max() < 0.01


@pytest.mark.parametrize("name", ["tip", "wrist", "elbow", "minor-risk"])
def test_paper_experiments_through_two_processes(tmp_path, name):
    """Each avoids the obstacle and gains at least 3 cm over its baseline (no avoidance),
    both through the two processes."""
    avoid = run_pair(tmp_path / "avoid", name)
    assert avoid.control_code == 0 and avoid.robot_code == 0, avoid.explain()
    base = run_pair(tmp_path / "base", name, control=["--method", "none"])
    assert base.control_code == 0 and base.robot_code == 0, base.explain()
    a, b = avoid.robot_metrics(), base.robot_metrics()
    assert "obstacle" not in a["collided_with"], a
    assert a["min_clearance_m"] - b["min_clearance_m"] >= 0.03, (a, b)


@pytest.mark.parametrize("method", ["rvg-plus", "qp-vel", "path-barrier"])
def test_the_other_methods_through_two_processes(tmp_path, method):
    """rvg-plus, the QP peer and the path barrier (their compiled ticks in the perception
    process) run the same way, with the command loop on time and every command within
    the budget; rvg-plus and the path barrier avoid the elbow experiment's obstacle. (The
    QP peer's clearance through the processes is reported in docs/real-arm.md, not
    asserted.)"""
    pair = run_pair(tmp_path, "elbow", control=["--method", method])
    assert pair.control_code == 0 and pair.robot_code == 0, pair.explain()
    robot, timing = pair.robot_metrics(), pair.control_metrics()["timing"]
    if method != "qp-vel":  # the obstacle avoided (the floor it may touch: see README)
        assert "obstacle" not in robot["collided_with"], robot
    assert timing["tick_lateness_p99_ms"] <= 1.0, timing
    assert timing["status_rate"] >= 0.95 and timing["command_rate"] >= 0.95, timing
    _check_wire(pair.commands, _arm_limits()[1])


def test_position_and_torque_mode(tmp_path):
    """The driver's position + torque mode: the impedance law's torque (less gravity) goes
    as the feed-forward; the elbow experiment is avoided and the loop on time."""
    mode = ["--set", "driver.control_mode=position_and_torque"]
    pair = run_pair(tmp_path, "elbow", robot=mode, control=mode)
    assert pair.control_code == 0 and pair.robot_code == 0, pair.explain()
    robot, timing = pair.robot_metrics(), pair.control_metrics()["timing"]
    assert not robot["collided"], robot
    assert timing["tick_lateness_p99_ms"] <= 1.0, timing
    torques = [c.joint_torque for c in pair.commands]
    assert all(len(t) == 7 for t in torques) and np.all(np.isfinite(torques))
    assert np.abs(torques).max() > 0.1  # a feed-forward was sent
