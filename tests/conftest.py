"""Shared fixtures: the two shipped arms, as SrsArm and as Drake plants."""

import os
import signal
import subprocess
import time

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from srs_drake.kinematics import srs_arm_from_plant
from srs_drake.plant.models import ARM, ARM_ELBOW_OFFSET, add_model_package, model_path

MODEL_FILES = [ARM, ARM_ELBOW_OFFSET]


class ParsedArm:
    """A Drake plant of one shipped model, with its SrsArm."""

    def __init__(self, filename):
        self.filename = filename
        self.plant = MultibodyPlant(0.0)
        parser = Parser(self.plant)
        add_model_package(parser)
        (self.instance,) = parser.AddModels(str(model_path(filename)))
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.arm = srs_arm_from_plant(self.plant, self.instance)

    def frame(self, name):
        return self.plant.GetFrameByName(name, self.instance)

    def set_q(self, q):
        self.plant.SetPositions(self.context, self.instance, np.asarray(q, float))

    def pose(self, name, q=None):
        """X_W<name> from Drake's own kinematics."""
        if q is not None:
            self.set_q(q)
        return self.plant.CalcRelativeTransform(
            self.context, self.plant.world_frame(), self.frame(name)
        )


@pytest.fixture(scope="session", params=MODEL_FILES)
def parsed(request):
    return ParsedArm(request.param)


@pytest.fixture(scope="session")
def arm():
    return ParsedArm(ARM).arm


def random_q(arm, rng, n, margin=0.0):
    """n random configurations inside the joint limits (shrunk by margin rad)."""
    return rng.uniform(arm.q_lower + margin, arm.q_upper - margin, (n, 7))


def headless_chromium(chromium: str, profile) -> list[str]:
    """Debian's Chromium, headless and offline: no background networking, a new profile."""
    return [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
    ]


def chromium_screenshot(chromium: str, flags: list[str], work_dir, timeout=100.0, tries=3):
    """Runs `headless_chromium` with `flags` (a --screenshot among them) until it has
    written the screenshot.

    Chromium now and then writes the screenshot and then never exits, or hangs before it
    renders: the process is stopped as soon as its log says the file is written, and a try
    that writes nothing within `timeout` s is repeated with a fresh profile."""
    for attempt in range(tries):
        log_path = work_dir / f"chromium{attempt}.log"
        with open(log_path, "w") as log:
            proc = subprocess.Popen(
                [*headless_chromium(chromium, work_dir / f"profile{attempt}"), *flags],
                stdout=subprocess.DEVNULL,
                stderr=log,
                start_new_session=True,
            )
            t0 = time.monotonic()
            written = False
            while proc.poll() is None and time.monotonic() - t0 < timeout:
                written = "bytes written to file" in log_path.read_text(errors="replace")
                if written:
                    time.sleep(0.5)  # the file is closed right after the log line
                    break
                time.sleep(0.2)
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        text = log_path.read_text(errors="replace")
        if written or "bytes written to file" in text:
            return
        if proc.returncode not in (0, -signal.SIGKILL):
            raise RuntimeError(f"chromium exited with {proc.returncode}: {text[-2000:]}")
    raise TimeoutError(f"chromium wrote no screenshot in {tries} tries of {timeout} s")
