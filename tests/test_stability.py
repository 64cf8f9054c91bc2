"""Stability analysis recovers known answers: the closed loop's poles and gain bound, the
RVG iteration on a case solved by hand, and vOTG convergence."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from srs_drake.assembly.scenario import DEFAULT_Q_TASK
from srs_drake.core.reaction import RvgParams, repulsive_magnitude
from srs_drake.kinematics import srs_arm_from_model_file
from srs_drake.plant.models import ARM, model_path
from srs_drake.tools.analysis.stability import (
    RvgIteration,
    analyze_iteration,
    closed_loop_modes,
    discrete_joint_poles,
    linearize_closed_loop,
    pole_pair_to_frequency,
    stable_stiffness_limit,
    votg_convergence,
)

ARM_MODEL = srs_arm_from_model_file(model_path(ARM))


def _refuse(token):
    raise ValueError(f"{token} is not JSON")


def test_pole_pair_of_a_known_second_order_system():
    """A continuous pair s = -zeta w +- i w sqrt(1 - zeta^2), sampled exactly (z = e^{sh}),
    maps back to (w, zeta)."""
    w, zeta, h = 30.0, 0.3, 1e-3
    s = complex(-zeta * w, w * math.sqrt(1 - zeta**2))
    got = pole_pair_to_frequency(np.exp(s * h), np.exp(np.conj(s) * h), h)
    assert got == pytest.approx((w, zeta), rel=1e-12)


@pytest.mark.parametrize("stiffness, zeta", [(400.0, 1.0), (900.0, 0.5)])
def test_closed_loop_modes_match_the_gains_and_the_bound_holds(stiffness, zeta):
    modes = closed_loop_modes(DEFAULT_Q_TASK, stiffness, zeta)  # confirms the bound too
    expected = discrete_joint_poles(stiffness, zeta, 1e-3)
    assert modes.max_abs_eigenvalue == pytest.approx(np.abs(expected).max(), abs=1e-6)
    assert np.allclose(modes.natural_frequencies, math.sqrt(stiffness), rtol=0.02)
    assert np.allclose(modes.damping_ratios, zeta, rtol=0.03)
    K = stable_stiffness_limit(zeta, 1e-3)
    assert np.abs(discrete_joint_poles(0.999 * K, zeta, 1e-3)).max() < 1.0
    assert np.abs(discrete_joint_poles(1.001 * K, zeta, 1e-3)).max() > 1.0


def test_linearize_is_unstable_beyond_the_bound():
    K = stable_stiffness_limit(1.0, 1e-3)
    ev, _ = linearize_closed_loop(DEFAULT_Q_TASK, 1.2 * K, 1.0)
    assert np.abs(ev).max() > 1.0


def test_rvg_iteration_on_a_case_solved_by_hand():
    """Gamma = {tip}, the tip measured at T, an obstacle d0 = 15 cm from the task tip along
    y: on that line s <- s + rv(d0 + s) - lambda s, so the equilibrium solves
    rv(d0 + s) = lambda s, and the Jacobian's eigenvalues are 1 + rv'(d) - lambda (along the
    line), 1 + rv(d)/d - lambda (twice, across it) and 1 - lambda (orientation, psi)."""
    q = DEFAULT_Q_TASK
    T = ARM_MODEL.points(q)["T"]
    d0, lam = 0.15, 0.2
    params = RvgParams(modes=("tip",), tip_point="tip", attraction=lam)
    O = T - d0 * np.array([0.0, 1.0, 0.0])
    lo, hi = 0.0, 1.0
    for _ in range(200):  # rv(d0 + s) - lambda s is decreasing in s
        mid = 0.5 * (lo + hi)
        if repulsive_magnitude(d0 + mid, params.d_max, params.rho) > lam * mid:
            lo = mid
        else:
            hi = mid
    s, d = lo, d0 + lo
    r = analyze_iteration(ARM_MODEL, q, O, params)
    np.testing.assert_allclose(r.equilibrium, [0, s, 0, 0, 0, 0, 0], atol=1e-9)
    drv = -4.0 * params.d_max / math.cosh(4 * params.rho - 8 * d) ** 2
    expected = sorted(
        [1 + drv - lam] + [1 + repulsive_magnitude(d, 0.8, 0.25) / d - lam] * 2 + [1 - lam] * 4
    )
    J = RvgIteration(ARM_MODEL, q, O, params).jacobian(np.array(r.equilibrium))
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(J).real), expected, atol=1e-6)
    assert r.spectral_radius == pytest.approx(max(abs(e) for e in expected), abs=1e-6)
    assert r.kind == "monotone" and r.simulated == "converged, monotone"


@pytest.mark.parametrize(
    "lam, d_max, rho, kind",
    [(0.2, 0.8, 0.25, "monotone"), (0.8, 0.8, 0.5, "oscillating"), (0.0, 0.8, 0.25, None)],
)
def test_the_local_classification_is_what_iterating_shows(lam, d_max, rho, kind):
    q = DEFAULT_Q_TASK
    O = ARM_MODEL.points(q)["E"] + np.array([0.0, 0.15, 0.0])
    r = analyze_iteration(ARM_MODEL, q, O, RvgParams(attraction=lam, d_max=d_max, rho=rho))
    if kind is None:
        # lambda = 0 (eq. (9) as printed): with Gamma = {arm} the elbow swings until the
        # obstacle is out of range and then nothing moves; with every mode the tip stays
        # within the 0.5 m range of this obstacle and the target keeps accumulating.
        arm_only = analyze_iteration(ARM_MODEL, q, O, RvgParams(modes=("arm",)))
        assert arm_only.kind == "out of range" and arm_only.simulated.startswith("converged")
        assert r.kind == "accumulating"
        return
    assert r.kind == kind and r.simulated == f"converged, {kind}"
    assert r.spectral_radius < 1.0


def test_votg_converges_at_the_optimum_without_overshoot():
    v = votg_convergence(100)
    assert v["arrival_over_optimum_max"] <= 1.0 + 1e-9
    assert v["overshoot_max"] <= 1e-12 and v["stop_ticks_after_arrival_max"] == 2


def test_cli_analyze_stability_writes_the_json_keys(tmp_path):
    out = tmp_path / "s.json"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "srs_drake.tools.cli",
            "analyze",
            "stability",
            "--quick",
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
    assert rep["max_abs_eigenvalue"] < 1.0
    for key in (
        "eigenvalues",
        "natural_frequencies_rad_s",
        "damping_ratios",
        "stable_stiffness_limit",
        "rvg_iteration",
        "votg",
    ):
        assert key in rep
    assert all(r["simulated"].endswith(r["kind"]) for r in rep["rvg_iteration"])
    assert (tmp_path / "stability.png").stat().st_size > 1000
