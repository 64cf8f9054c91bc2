"""Frequency analysis (`srs-drake analyze frequency`): what the vOTG does to the spectrum of the
joint commands and the tip path, and the Bode plot of the linearised joint tracking.

The joint commands of a run are the IK of the vOTG's pose command (1 kHz); the "raw"
commands are the IK of the RVG's targets held for 120 ms each, i.e. what the arm would be
asked to do without the vOTG. The spectra are Welch periodograms of the detrended signals;
the figure of merit is the share of power above 4 Hz (half the RVG's 8.33 Hz rate).
"""

from __future__ import annotations

import math

import numpy as np


def welch_psd(x: np.ndarray, fs: float, segment: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density of x (N,) or (N, m) summed over columns, by Welch's
    method (Hann windows, 50 % overlap, linear trend removed per segment)."""
    x = np.asarray(x, float)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    seg = min(segment, n)
    step = max(1, seg // 2)
    window = np.hanning(seg)
    scale = 1.0 / (fs * (window**2).sum())
    t = np.arange(seg)
    psd = np.zeros(seg // 2 + 1)
    count = 0
    for start in range(0, n - seg + 1, step):
        chunk = x[start : start + seg]
        coeffs = np.polyfit(t, chunk, 1)  # detrend each column
        chunk = chunk - (np.outer(t, coeffs[0]) + coeffs[1])
        spectrum = np.fft.rfft(chunk * window[:, None], axis=0)
        psd += (np.abs(spectrum) ** 2).sum(axis=1) * scale
        count += 1
    psd /= max(count, 1)
    psd[1:-1] *= 2.0
    return np.fft.rfftfreq(seg, 1.0 / fs), psd


def power_share_above(freqs: np.ndarray, psd: np.ndarray, f_cut: float) -> float:
    total = float(psd[1:].sum())
    return float(psd[freqs > f_cut].sum()) / total if total > 0 else 0.0


def joint_commands(arm, times, poses, q_hint) -> np.ndarray:
    """IK of logged pose vectors (13, N), nearest to the previous solution: (N, 7)."""
    q = np.asarray(q_hint, float)
    out = np.empty((poses.shape[1], 7))
    for k in range(poses.shape[1]):
        x = poses[:, k]
        try:
            q = arm.ik_nearest((x[3:12].reshape(3, 3), x[0:3]), x[12], q)
        except ValueError:
            pass  # hold the previous command
        out[k] = q
    return out


def held_targets(t_cmd: np.ndarray, t_target: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """The RVG targets sampled at the command times (zero-order hold)."""
    idx = np.clip(np.searchsorted(t_target, t_cmd, side="right") - 1, 0, targets.shape[1] - 1)
    return targets[:, idx]


def spectra_of_run(result) -> dict:
    """Joint-command and tip-path spectra of a run, with the vOTG and with raw targets."""
    arm = result.built.arm
    tc, cmd = result.logs["pose_command"]
    tt, targets = result.logs["pose_target"]
    raw = held_targets(tc, tt, targets)
    q0 = result.built.scenario.arm.q_task
    fs = 1.0 / float(np.median(np.diff(tc)))
    q_votg = joint_commands(arm, tc, cmd, q0)
    q_raw = joint_commands(arm, tc, raw, q0)
    f, p_votg = welch_psd(q_votg, fs)
    _, p_raw = welch_psd(q_raw, fs)
    _, tip_votg = welch_psd(cmd[0:3].T, fs)
    _, tip_raw = welch_psd(raw[0:3].T, fs)
    s = result.built.scenario
    return {
        "rvg_rate_hz": 1.0 / s.reaction.period,
        "camera_rate_hz": 1.0 / s.camera.period,
        "freqs": f,
        "joint_psd_votg": p_votg,
        "joint_psd_raw": p_raw,
        "tip_psd_votg": tip_votg,
        "tip_psd_raw": tip_raw,
        "power_above_4hz_share_votg": power_share_above(f, p_votg, 4.0),
        "power_above_4hz_share_raw": power_share_above(f, p_raw, 4.0),
        "tip_power_above_4hz_share_votg": power_share_above(f, tip_votg, 4.0),
        "tip_power_above_4hz_share_raw": power_share_above(f, tip_raw, 4.0),
    }


def tracking_bode(q_task, stiffness=400.0, damping_ratio=1.0, time_step=1e-3, joint=0, freqs=None):
    """Frequency response from the desired position of one joint to its measured position
    (desired velocity and acceleration zero, as for a raw position step), from Drake's
    Linearize of plant + controller: (freqs Hz, magnitude, phase rad)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Linearize

    from srs_drake.plant.arm_plant import add_arm_plant, make_controller_plant
    from srs_drake.plant.models import ARM
    from srs_drake.systems.impedance_controller import ImpedanceController

    q_task = np.asarray(q_task, float)
    builder = DiagramBuilder()
    plant, _, inst = add_arm_plant(builder, time_step=time_step, q0=q_task)
    ctrl = builder.AddSystem(
        ImpedanceController(
            make_controller_plant(ARM),
            stiffness,
            damping_ratio,
            has_reference_acceleration=False,
        )
    )
    builder.Connect(plant.get_state_output_port(inst), ctrl.GetInputPort("estimated_state"))
    builder.Connect(ctrl.GetOutputPort("actuation"), plant.get_actuation_input_port(inst))
    builder.ExportInput(ctrl.GetInputPort("desired_state"), "desired_state")
    builder.ExportOutput(plant.get_state_output_port(inst), "state")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(ctx, np.r_[q_task, np.zeros(7)])
    lin = Linearize(diagram, ctx, equilibrium_check_tolerance=1e-6)
    A, B, C, D = lin.A(), lin.B(), lin.C(), lin.D()
    h = lin.time_period()
    freqs = np.logspace(-1, math.log10(0.5 / h), 300) if freqs is None else np.asarray(freqs)
    n = A.shape[0]
    response = []
    for f in freqs:
        z = np.exp(1j * 2 * math.pi * f * h)
        H = C @ np.linalg.solve(z * np.eye(n) - A, B) + D
        response.append(H[joint, joint])
    response = np.array(response)
    return freqs, np.abs(response), np.angle(response)


def bandwidth_hz(freqs, magnitude) -> float:
    """The first frequency where the magnitude falls below 1/sqrt(2)."""
    below = np.flatnonzero(magnitude < 1.0 / math.sqrt(2.0))
    return float(freqs[below[0]]) if below.size else math.inf


def plot(spectra: dict, bode, path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 9))

    (a1, a2, a3) = fig.subplots(3, 1)
    f = spectra["freqs"]
    step_ms = 1e3 / spectra["rvg_rate_hz"]
    a1.semilogy(
        f[1:], spectra["joint_psd_raw"][1:], label=f"raw RVG targets ({step_ms:.0f} ms steps)"
    )
    a1.semilogy(f[1:], spectra["joint_psd_votg"][1:], label="with the vOTG")
    a1.set_xlim(0, 50)
    a1.set_ylabel("joint command PSD (rad²/Hz)")
    a1.axvline(4.0, color="gray", ls=":", label="4 Hz")
    a1.legend()
    fb, mag, phase = bode
    a2.semilogx(fb, 20 * np.log10(mag))
    a2.set_ylabel("|q / q_d| (dB)")
    a3.semilogx(fb, np.degrees(phase))
    a3.set_ylabel("phase (deg)")
    a3.set_xlabel("frequency (Hz)")
    for ax in (a2, a3):
        rvg_hz, camera_hz = spectra["rvg_rate_hz"], spectra["camera_rate_hz"]
        ax.axvline(rvg_hz, color="C1", ls="--", label=f"RVG {rvg_hz:.3g} Hz")
        ax.axvline(camera_hz, color="C2", ls="--", label=f"camera {camera_hz:.3g} Hz")
    a2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
