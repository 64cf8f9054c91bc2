"""Frequency analysis recovers known answers: a synthetic spectrum, the closed-form
frequency response of the discrete joint tracking, and the vOTG's effect on a run."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from srs_drake.assembly.scenario import DEFAULT_Q_TASK
from srs_drake.tools.analysis.frequency import (
    bandwidth_hz,
    power_share_above,
    tracking_bode,
    welch_psd,
)


def _refuse(token):
    raise ValueError(f"{token} is not JSON")


def test_power_share_of_a_synthetic_signal():
    """a1 sin(2 pi 1 Hz t) + a2 sin(2 pi 10 Hz t) + a trend: the share above 4 Hz is
    a2^2 / (a1^2 + a2^2)."""
    fs = 1000.0
    t = np.arange(0, 8.0, 1 / fs)
    a1, a2 = 1.0, 0.3
    x = a1 * np.sin(2 * np.pi * 1.0 * t) + a2 * np.sin(2 * np.pi * 10.0 * t) + 0.5 * t
    f, p = welch_psd(x, fs, segment=4096)
    assert power_share_above(f, p, 4.0) == pytest.approx(a2**2 / (a1**2 + a2**2), rel=0.02)
    peak = f[np.argmax(p)]
    assert abs(peak - 1.0) < fs / 4096


def test_tracking_bode_equals_the_discrete_transfer_function():
    """With exact inverse dynamics each joint's q / q_d is
    h^2 K z / (z^2 - (2 - D h - K h^2) z + (1 - D h)) (semi-implicit Euler, 1 ms)."""
    K, zeta, h = 400.0, 1.0, 1e-3
    D = 2 * zeta * math.sqrt(K)
    freqs = np.array([0.1, 1.0, 2.0, 8.33, 30.0, 200.0])
    for joint in (0, 3, 6):
        f, mag, phase = tracking_bode(DEFAULT_Q_TASK, K, zeta, h, joint=joint, freqs=freqs)
        z = np.exp(1j * 2 * np.pi * f * h)
        H = h * h * K * z / (z * z - (2 - D * h - K * h * h) * z + (1 - D * h))
        np.testing.assert_allclose(mag, np.abs(H), rtol=1e-6)
        np.testing.assert_allclose(phase, np.angle(H), atol=1e-6)
    f, mag, _ = tracking_bode(DEFAULT_Q_TASK)
    # Critically damped at omega_n = 20 rad/s: -3 dB at about 0.64 omega_n = 2.05 Hz.
    assert bandwidth_hz(f, mag) == pytest.approx(0.6436 * 20 / (2 * np.pi), rel=0.03)


@pytest.mark.slow
def test_the_votg_removes_the_rvg_rate_from_the_joint_commands(tmp_path):
    out = tmp_path / "f.json"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "srs_drake.tools.cli",
            "analyze",
            "frequency",
            "elbow",
            "--json",
            str(out),
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    rep = json.loads(out.read_text(), parse_constant=_refuse)  # strict JSON
    assert rep["provenance"]["srs_drake"]
    assert rep["power_above_4hz_share_votg"] < 0.1 * rep["power_above_4hz_share_raw"]
    assert rep["power_above_4hz_share_raw"] > 0.05
    assert (tmp_path / "elbow" / "frequency.png").stat().st_size > 1000
