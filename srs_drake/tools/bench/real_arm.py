"""The real-arm loop in wall-clock time: robot-sim and control as two processes over UDP
multicast on the elbow experiment, and what the control loop measured of itself."""

from __future__ import annotations

import json
import random
import subprocess
import sys
import tempfile
from pathlib import Path

# The multicast group of LCM's default URL, on a port of this run's own.
_GROUP = "239.241.129.92"


def bench_real_arm(quick: bool = False) -> dict[str, float]:
    """Tick lateness of the 1 kHz command loop (median, p99, max, and p99 over the tick),
    status and command rates over nominal, the real-time rate; with the perception and
    the camera in their processes beside it, as `control` and `robot-sim` run them."""
    duration = 3.0 if quick else 6.0
    port = random.randint(21000, 29000)
    url = f"udpm://{_GROUP}:{port}?ttl=0"
    images = f"udpm://{_GROUP}:{port + 1}?ttl=0"  # the depth images' own bus
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        cli = [sys.executable, "-m", "srs_drake.tools.cli"]
        common = ["elbow", "--lcm", url, "--camera-lcm", images, "--duration", str(duration)]
        robot = subprocess.Popen(
            [*cli, "robot-sim", *common, "--out", str(out / "robot")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        control = subprocess.run(
            [*cli, "control", *common, "--out", str(out / "control")],
            capture_output=True,
            text=True,
            timeout=300,
        )
        robot.communicate(timeout=120)
        if control.returncode != 0:
            raise RuntimeError(f"control failed ({control.returncode}): {control.stderr.strip()}")
        m = json.loads((out / "control" / "elbow" / "control.json").read_text())
        r = json.loads((out / "robot" / "elbow" / "metrics.json").read_text())
    t = m["timing"]
    return {
        "real_arm_tick_lateness_median_ms": t["tick_lateness_median_ms"],
        "real_arm_tick_lateness_p99_ms": t["tick_lateness_p99_ms"],
        "real_arm_tick_lateness_max_ms": t["tick_lateness_max_ms"],
        "real_arm_p99_over_tick": t["tick_lateness_p99_ms"] / 1.0,
        "real_arm_realtime_rate": t["realtime_rate"],
        "real_arm_status_rate": t["status_rate"],
        "real_arm_command_rate": t["command_rate"],
        "real_arm_fifo": float(t.get("scheduling") == "fifo"),
        "real_arm_min_clearance_m": r["min_clearance_m"],
        # The host's share of the CPU meanwhile: above a few per cent, the lateness above
        # is the hypervisor's, not the loop's.
        "real_arm_host_steal_share": t.get("host_steal_share") or 0.0,
    }
