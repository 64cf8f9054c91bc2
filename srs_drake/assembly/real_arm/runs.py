"""The real arm's process runs and what they report: the command process (run_control,
its metrics and its loop's wall-clock timing), the perception process (run_perception) and
the robot process (run_robot_sim, its ground-truth metrics), with the start check and the
one-line reports the commands print."""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from drake import lcmt_iiwa_command

from srs_drake.assembly.metrics import (
    acceleration_ratios,
    command_failures,
    ground_truth_metrics,
    joint_speed_ratio,
    read_logs,
)
from srs_drake.assembly.real_arm.controller_side import build_command, build_perception
from srs_drake.assembly.real_arm.protocol import (
    LINK_TIMEOUT_PERIODS,
    RealArmError,
    dropped_messages,
    image_bus,
    make_lcm,
)
from srs_drake.assembly.real_arm.robot_side import build_robot
from srs_drake.assembly.real_arm.runtime import (
    HostSteal,
    RealTimeLag,
    StatusListener,
    normal_priority,
    realtime_priority,
    realtime_simulator,
    warm_up,
)
from srs_drake.assembly.scenario import Scenario
from srs_drake.plant.lcm_guard import MessageGuard
from srs_drake.plant.lcm_messages import POSE_COMMAND_CHANNEL, encode_depth
from srs_drake.systems.command_safety import (
    STAGES,
    STATUS_TIMEOUT_PERIODS,
    STOPPED,
    WAITING,
    SafetyStatus,
)

_log = logging.getLogger("srs_drake")


# ---------------------------------------------------------------- the command process
def run_control(s: Scenario, method: str, duration: float, move_to_task: bool = False, child=None):
    """The command process: listens for the robot's status from its start (StatusListener)
    while it warms up and starts `child` (an object with start() and wait_ready(check),
    the perception process), checks the start, runs for duration seconds in real time.
    Returns (metrics, built, logs); RealArmError on a refusal (2), on no robot or a
    watchdog stop (3), with the metrics in its `metrics` once the loop ran."""
    listener = StatusListener(s)
    if child is not None:
        child.start()
    warm_up(lambda lcm: build_command(s, method, lcm, s.arm.q_task))
    if child is not None:
        child.wait_ready(listener.check)
    first = listener.fresh()
    q0 = np.asarray(first.joint_position_measured, float)
    lcm = make_lcm(s.lcm_url)
    # The loop's own wait for its first status: the listener has just seen the robot, so
    # none within START_SILENCE means it stopped (not driver.connect_timeout, longer than
    # a run: the loop would end still waiting, as if it had run).
    built = build_command(s, method, lcm, q0, move_to_task, StatusListener.START_SILENCE)
    check_start(s, built.arm, q0, move_to_task)
    safety = built.systems["command_safety"]

    def stop(root):
        ctx = safety.GetMyContextFromRoot(root)
        st = SafetyStatus(*safety.GetOutputPort("status").Eval(ctx))
        return "status watchdog" if st.stage == STOPPED else ""

    sim = realtime_simulator(built, stop)
    scheduling = realtime_priority()
    # The robot may have stopped while the loop was built: it starts only on a live
    # status (the listener raising if the robot stopped).
    listener.fresh()
    del listener  # its LCM closes
    sim.ResetStatistics()  # real time from now
    steal = HostSteal()
    sim.AdvanceTo(duration)
    normal_priority()
    if child is not None:  # its work ends with the loop, before the metrics are computed
        child.end()
    ctx = sim.get_context()
    st = SafetyStatus(*safety.GetOutputPort("status").Eval(safety.GetMyContextFromRoot(ctx)))
    logs = read_logs(built, ctx)
    timing = _control_timing(built, safety, st, s.driver.status_period, scheduling)
    timing["host_steal_share"] = steal.share()
    metrics = control_metrics(built, logs, st, timing, method, duration)
    if st.stage in (STOPPED, WAITING):  # waiting to the end: no status, nothing sent
        e = _stopped(s, st)
        e.metrics = metrics
        raise e
    return metrics, built, logs


def _control_timing(built, safety, st: SafetyStatus, period: float, scheduling: str) -> dict:
    """The loop's timing (timing_report of CommandSafety's tick log), how it was
    scheduled, the bad messages dropped, and the largest gaps between statuses as they
    arrived and as the robot stamped them."""
    timing = timing_report(safety.ticks, st, period)
    timing["scheduling"] = scheduling
    timing["dropped_messages"] = dropped_messages(built)
    if len(safety.arrivals) > 1:
        utime, wall = np.asarray(safety.arrivals).T
        timing["status_arrival_gap_max_ms"] = float(np.diff(wall).max() * 1e3)
        timing["status_utime_gap_max_ms"] = float(np.diff(utime).max() * 1e-3)
    return timing


def _stopped(s: Scenario, st: SafetyStatus) -> RealArmError:
    """The one line of a watchdog stop: no status ever in the loop (the robot stopped
    reporting during the start-up), or the status stopping mid-run."""
    d = s.driver
    if st.status_messages == 0:
        return RealArmError(
            f"control: no {d.status_channel} on {s.lcm_url} within "
            f"{StatusListener.START_SILENCE:g} s of the control loop's start (the robot "
            "stopped reporting during the start-up); nothing was sent",
            3,
        )
    return RealArmError(
        f"control: no {d.status_channel} for {st.silence * 1e3:.1f} ms (more than "
        f"{STATUS_TIMEOUT_PERIODS} status periods of {d.status_period * 1e3:g} ms) at "
        f"t={st.stop_time:.3f} s: held the last command and stopped",
        3,
    )


def control_metrics(built, logs, st: SafetyStatus, timing, method, duration) -> dict:
    """The command process's metrics: the safety layer's counts, the measured speeds and
    accelerations against the limits, the IK's failures and the loop's timing."""
    arm = built.arm
    t, x = logs["arm_state"]
    m = {
        "method": method,
        "duration_s": duration,
        "stage": STAGES[int(st.stage)],
        "stop_time_s": st.stop_time if math.isfinite(st.stop_time) else None,
        "last_status_time_s": st.last_status_time,
        "silence_s": st.silence if st.stage == STOPPED else None,
        "limited_steps": int(st.limited_steps),
        "nonfinite_steps": int(st.nonfinite),
        "ik_failures": command_failures(logs),
        "max_joint_speed_ratio": joint_speed_ratio(arm, x[7:]),
        **acceleration_ratios(arm, t, x[7:], logs.get("desired_acceleration")),
        "timing": timing,
    }
    if "reacting" in logs:
        r = logs["reacting"][1][0]
        m["reacting_share"] = float(r.mean()) if r.size else 0.0
    return m


def check_start(s: Scenario, arm, q, move_to_task: bool) -> None:
    """RealArmError (exit 2) if the measured q is outside the joint limits, or farther
    than driver.start_tolerance from arm.q_task without move_to_task."""
    q = np.asarray(q, float)
    if q.shape != (7,) or not np.all(np.isfinite(q)):
        raise RealArmError(
            f"control: the measured configuration {list(q)} is not 7 finite angles", 2
        )
    if not arm.within_limits(q):
        raise RealArmError(
            f"control: the measured configuration {np.round(q, 3).tolist()} is outside the "
            "joint limits; move the arm inside them first",
            2,
        )
    err = np.abs(q - np.asarray(s.arm.q_task, float))
    j = int(np.argmax(err))
    if err[j] > s.driver.start_tolerance and not move_to_task:
        raise RealArmError(
            f"control: the arm is {err[j]:.3f} rad from arm.q_task at joint {j + 1} "
            f"(measured {q[j]:.3f}, task {s.arm.q_task[j]:.3f}; driver.start_tolerance "
            f"{s.driver.start_tolerance:g}); move it there first, or pass --move-to-task to "
            "go there at a quarter of the budget",
            2,
        )


def timing_report(ticks, status: SafetyStatus, period: float, tick: float = 1e-3) -> dict:
    """The command loop's wall-clock timing from (sim time, wall time) pairs of its ticks:
    lateness (how long after its due time a tick ran, against the earliest tick) median,
    p99 and max (ms), the real-time rate, and the status and command rates."""
    if len(ticks) < 2:
        return {"ticks": len(ticks)}
    t, w = np.asarray(ticks).T
    late = (w - t) - np.min(w - t)
    span = t[-1] - t[0]
    expected = span / period
    return {
        "ticks": int(t.size),
        "tick_lateness_median_ms": float(np.median(late) * 1e3),
        "tick_lateness_p99_ms": float(np.percentile(late, 99) * 1e3),
        "tick_lateness_max_ms": float(late.max() * 1e3),
        "ticks_late_over_1ms": int(np.count_nonzero(late > 1e-3)),
        "realtime_rate": float(span / (w[-1] - w[0])),
        "status_messages": int(status.status_messages),
        "status_rate": float(status.status_messages / expected) if expected else math.nan,
        "status_missed": int(status.status_gaps),
        "commands": int(status.commands),
        "command_rate": float(status.commands / expected) if expected else math.nan,
    }


def format_timing(timing: dict) -> str:
    """The line `control` prints of its loop's timing (and the bad messages dropped)."""
    if "tick_lateness_p99_ms" not in timing:
        return "control timing: too few ticks"
    steal = timing.get("host_steal_share")
    host = "" if steal is None else f"; the host took {steal:.1%} of the CPU (steal)"
    return format_dropped(
        timing.get("dropped_messages", {}),
        (
            "control timing: tick lateness median {tick_lateness_median_ms:.3f} ms, p99 "
            "{tick_lateness_p99_ms:.3f} ms, max {tick_lateness_max_ms:.2f} ms; real-time rate "
            "{realtime_rate:.3f}; status {status_rate:.1%} of nominal ({status_missed} missed); "
            "commands {command_rate:.1%} of nominal; scheduling {scheduling}"
        ).format(**{"scheduling": "?", **timing})
        + host,
    )


def format_dropped(dropped: dict[str, int], line: str) -> str:
    """line, followed by the bad messages dropped per channel where there were any."""
    bad = {channel: n for channel, n in dropped.items() if n}
    if not bad:
        return line
    return line + "; bad messages dropped: " + ", ".join(f"{c} {n}" for c, n in bad.items())


# ------------------------------------------------------------- the perception process
def run_perception(s: Scenario, method: str, duration: float, ready=None, stop=None) -> None:
    """The perception process: builds and warms up (then calls ready()) and runs for
    duration seconds (or until its parent ends it)."""
    lcm = make_lcm(s.lcm_url)
    image_lcm = image_bus(s, lcm)
    c = s.first_camera()

    def a_frame(lcm):  # a wall 2 m away, for the extractor's kernels
        frame = encode_depth(np.full((c.height, c.width), 2.0, np.float32), 0)
        lcm.Publish(c.channel, frame.encode(), 0.0)

    warm_up(lambda lcm: build_perception(s, method, lcm), feed=a_frame)
    built = build_perception(s, method, lcm, image_lcm)
    link = built.systems["pose_command_link"]
    timeout = s.driver.connect_timeout
    ended = []

    def age(root):  # of the newest pose command from the command process (inf: none yet)
        return link.GetOutputPort("age").Eval(link.GetMyContextFromRoot(root))[0]

    def stop_or_orphaned(root):
        reason = stop(root) if stop is not None else ""
        if not reason and root.get_time() > timeout:
            reason = "" if math.isfinite(age(root)) else "no command process"
        if reason:
            ended.append(reason)
        return reason

    live = LINK_TIMEOUT_PERIODS * c.period  # the command loop running: its commands coming
    lag = RealTimeLag(lambda root: age(root) <= live)
    sim = realtime_simulator(built, stop_or_orphaned, lag)
    if ready is not None:
        ready()
    sim.ResetStatistics()  # real time from now, not from the warm-up
    lag.start()
    sim.AdvanceTo(duration)
    if ended and ended[0] == "no command process":
        raise RealArmError(
            f"control perception: no {POSE_COMMAND_CHANNEL} on {s.lcm_url} within "
            f"driver.connect_timeout {timeout:g} s of its start (is its command process "
            "running?); nothing was sent",
            3,
        )
    _log.warning(
        format_dropped(
            dropped_messages(built),
            f"control perception: ended; at most {lag.worst * 1e3:.0f} ms behind real time"
            f" (at t={lag.at:.2f} s)",
        )
    )


# ------------------------------------------------------------------ the robot process
def run_robot_sim(s: Scenario, duration: float, q_start=None):
    """The robot process: publishes status from the start, holds the experiment's clock
    until the first command, then runs duration seconds of it. Returns (built, logs,
    metrics) with the logs of the experiment's window; RealArmError if no command came
    within driver.wait seconds."""
    lcm = make_lcm(s.lcm_url)
    warm_up(lambda lcm: build_robot(s, lcm, q_start))
    built = build_robot(s, lcm, q_start)
    # Every command as LCM hands it over (the command rate; the receiver keeps only the
    # newest, so counting what it holds would miss two that arrive within one step).
    arrivals = []
    check = MessageGuard(s.driver.command_channel, lcmt_iiwa_command)

    def arrived(data):
        if check.why_not(data)[0] is not None:
            arrivals.append(time.perf_counter())

    lcm.Subscribe(s.driver.command_channel, arrived)
    clock = built.systems["experiment_clock"]
    wait = s.driver.wait

    def stop(root):
        t = root.get_time()
        start = clock.start_time(clock.GetMyContextFromRoot(root))
        if math.isfinite(start):
            return "done" if t >= start + duration - 1e-9 else ""
        return "no command" if t > wait else ""

    lag = RealTimeLag.from_start_of(clock)
    sim = realtime_simulator(built, stop, lag)
    scheduling = realtime_priority()
    sim.ResetStatistics()  # real time from now
    steal = HostSteal()
    t0 = time.perf_counter()
    lag.start()
    sim.AdvanceTo(wait + duration + 1.0)
    wall = time.perf_counter() - t0
    normal_priority()
    ctx = sim.get_context()
    start = clock.start_time(clock.GetMyContextFromRoot(ctx))
    if not math.isfinite(start):
        raise RealArmError(
            f"robot-sim: no {s.driver.command_channel} on {s.lcm_url} within {wait:g} s", 3
        )
    logs = read_logs(built, ctx, start, start + duration)
    metrics = robot_metrics(built, logs, duration)
    arrived = np.asarray(arrivals)
    within = int(np.count_nonzero(arrived < arrived[0] + duration)) if arrived.size else 0
    metrics["commands_received"] = within
    metrics["command_rate"] = float(within * s.driver.status_period / duration)
    metrics["realtime_factor"] = float(ctx.get_time() / wall)
    metrics["scheduling"] = scheduling
    metrics["max_lag_behind_real_time_s"] = lag.worst
    metrics["max_lag_at_s"] = lag.at - start if math.isfinite(lag.at) else 0.0
    metrics["host_steal_share"] = steal.share()
    metrics["dropped_messages"] = dropped_messages(built)
    return built, logs, metrics


def robot_metrics(built, logs, duration) -> dict:
    """run's metrics from the robot's ground truth (the IK's failures are the
    controller's: not known here)."""
    shared, _ = ground_truth_metrics(built, logs)
    del shared["ik_failures"]
    return {
        "scenario": built.scenario.name,
        "method": "robot-sim",
        "duration_s": duration,
        **shared,
    }
