"""Stability analysis (`srs-drake analyze stability`): the linearised closed loop of plant and
impedance controller, the RVG update as a discrete iteration, and vOTG convergence.

(a) Drake's Linearize of plant + ImpedanceController at the task pose gives the discrete
    eigenvalues; each joint's pair maps to s = ln(z) / h, hence omega_n = sqrt(s1 s2) and
    zeta = -(s1 + s2) / (2 omega_n). With exact inverse dynamics the joints decouple into
    e_{k+1} dynamics of the 1 ms semi-implicit Euler plant, z^2 - (2 - D h - K h^2) z +
    (1 - D h) = 0, which gives the stable stiffness range for a damping ratio; Linearize
    confirms it on both sides of the bound.
(b) The RVG update x <- x + RV(x) + lambda (x_task - x) with a static obstacle, the arm
    following its target exactly (kinematic): the equilibrium by iteration, the spectral
    radius of the map's Jacobian there (central differences in local coordinates: tip
    position, rotation vector, arm angle), and a map over (lambda, D_max, rho) of where the
    iteration converges monotonically, oscillates or diverges, confirmed by iterating.
(c) vOTG convergence: rest-to-rest arrival against the bang-bang optimum, and the stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from srs_drake.core.kinematics import IkError, SrsArm
from srs_drake.core.reaction import RvgParams, RvgState, reaction, update_target
from srs_drake.core.so3 import rotation_exp, rotation_log
from srs_drake.core.votg_groups import LinearGroup

# ---------------------------------------------------------------- (a) the closed loop


def discrete_joint_poles(stiffness: float, damping_ratio: float, h: float) -> np.ndarray:
    """Roots of z^2 - (2 - D h - K h^2) z + (1 - D h), D = 2 zeta sqrt(K)."""
    D = 2.0 * damping_ratio * math.sqrt(stiffness)
    return np.roots([1.0, -(2.0 - D * h - stiffness * h * h), 1.0 - D * h])


def pole_pair_to_frequency(z1: complex, z2: complex, h: float) -> tuple[float, float]:
    """(omega_n, zeta) of the continuous pair equivalent to discrete poles z1, z2."""
    s1, s2 = np.log(complex(z1)) / h, np.log(complex(z2)) / h
    omega = math.sqrt(abs((s1 * s2).real))
    return omega, float(-(s1 + s2).real / (2.0 * omega))


def stable_stiffness_limit(damping_ratio: float, h: float) -> float:
    """The stiffness K above which the discrete closed loop is unstable (bisection on
    the largest pole magnitude of the per-joint error dynamics)."""
    lo, hi = 1.0, 1.0
    while max(abs(discrete_joint_poles(hi, damping_ratio, h))) < 1.0:
        lo, hi = hi, hi * 2.0
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if max(abs(discrete_joint_poles(mid, damping_ratio, h))) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def linearize_closed_loop(
    q_task,
    stiffness: float = 400.0,
    damping_ratio: float = 1.0,
    time_step: float = 1e-3,
    model: str | None = None,
):
    """Discrete eigenvalues of plant + ImpedanceController linearised at q_task (Drake's
    Linearize; the desired state is the task configuration at rest)."""
    from pydrake.systems.framework import DiagramBuilder, InputPortSelection, OutputPortSelection
    from pydrake.systems.primitives import ConstantVectorSource, Linearize

    from srs_drake.plant.arm_plant import add_arm_plant, make_controller_plant
    from srs_drake.plant.models import ARM
    from srs_drake.systems.impedance_controller import ImpedanceController

    model = model or ARM
    q_task = np.asarray(q_task, float)
    builder = DiagramBuilder()
    plant, _, inst = add_arm_plant(builder, time_step=time_step, model=model, q0=q_task)
    ctrl = builder.AddSystem(
        ImpedanceController(
            make_controller_plant(model),
            stiffness,
            damping_ratio,
            has_reference_acceleration=False,
        )
    )
    src = builder.AddSystem(ConstantVectorSource(np.r_[q_task, np.zeros(7)]))
    builder.Connect(plant.get_state_output_port(inst), ctrl.GetInputPort("estimated_state"))
    builder.Connect(src.get_output_port(), ctrl.GetInputPort("desired_state"))
    builder.Connect(ctrl.GetOutputPort("actuation"), plant.get_actuation_input_port(inst))
    diagram = builder.Build()
    lin = Linearize(
        diagram,
        diagram.CreateDefaultContext(),
        input_port_index=InputPortSelection.kNoInput,
        output_port_index=OutputPortSelection.kNoOutput,
        equilibrium_check_tolerance=1e-6,
    )
    return np.linalg.eigvals(lin.A()), lin.time_period()


@dataclass
class ClosedLoopModes:
    eigenvalues: np.ndarray
    max_abs_eigenvalue: float
    natural_frequencies: list[float]  # rad/s, one per joint pair
    damping_ratios: list[float]
    stiffness_limit: float  # K beyond which the loop is unstable, for this damping ratio


def closed_loop_modes(
    q_task, stiffness=400.0, damping_ratio=1.0, time_step=1e-3, confirm: bool = True
) -> ClosedLoopModes:
    ev, h = linearize_closed_loop(q_task, stiffness, damping_ratio, time_step)
    # Pair the 14 eigenvalues: conjugate pairs, or the real pairs of the 7 joints (equal
    # joints have equal poles: pair the sorted real parts two by two over the joints).
    order = np.argsort(ev.real + 1e-9 * ev.imag)
    ev_sorted = ev[order]
    pole = discrete_joint_poles(stiffness, damping_ratio, h)
    freqs, zetas = [], []
    small = ev_sorted[: len(ev) // 2]
    large = ev_sorted[len(ev) // 2 :]
    for z1, z2 in zip(small, large[::-1]):
        w, zeta = pole_pair_to_frequency(z1, z2, h)
        freqs.append(w)
        zetas.append(zeta)
    if np.iscomplexobj(pole) and abs(pole.imag).max() > 0:  # conjugates: pair by conjugacy
        freqs, zetas = [], []
        upper = ev[ev.imag > 0]
        for z in upper:
            w, zeta = pole_pair_to_frequency(z, np.conj(z), h)
            freqs.append(w)
            zetas.append(zeta)
    limit = stable_stiffness_limit(damping_ratio, h)
    if confirm:  # Linearize agrees with the bound on both sides of it
        inside, _ = linearize_closed_loop(q_task, 0.9 * limit, damping_ratio, time_step)
        outside, _ = linearize_closed_loop(q_task, 1.1 * limit, damping_ratio, time_step)
        if not (np.abs(inside).max() < 1.0 < np.abs(outside).max()):
            raise RuntimeError("Linearize disagrees with the stiffness bound")
    return ClosedLoopModes(ev, float(np.abs(ev).max()), freqs, zetas, limit)


# ---------------------------------------------------------------- (b) the RVG iteration


class RvgIteration:
    """x <- x + RV(x) + lambda (x_task - x) for a static obstacle point, the arm at the
    IK of its target on the task branch (kinematic), in local coordinates
    xi = (p - p_task, Log(R R_task^T), psi - psi_task) (7 numbers)."""

    def __init__(self, arm: SrsArm, q_task, p_WO, params: RvgParams):
        self.arm, self.params = arm, params
        self.q_task = np.asarray(q_task, float)
        self.branch = arm.branch(self.q_task)
        R, p = arm.tip_pose_matrix(self.q_task)
        self.task = (p, R, arm.arm_angle(self.q_task))
        self.p_WO = np.asarray(p_WO, float)
        # The psi sign the RVG would latch at the task pose, kept fixed for the map.
        self.state = RvgState()
        reaction(arm.points(self.q_task), R, self.p_WO, params, self.state)

    def pose(self, xi):
        p_t, R_t, s_t = self.task
        return p_t + xi[0:3], np.array(rotation_exp(xi[3:6])).reshape(3, 3) @ R_t, s_t + xi[6]

    def coordinates(self, pose) -> np.ndarray:
        p, R, s = pose
        p_t, R_t, s_t = self.task
        w = rotation_log(tuple((R @ R_t.T).ravel()))
        return np.r_[p - p_t, w, s - s_t]

    def step(self, xi) -> np.ndarray:
        """F(xi); raises IkError where the target has no solution on the branch."""
        pose = self.pose(xi)
        q = np.asarray(
            self.arm.ik_on_branch(pose[1], pose[0], pose[2], self.branch, self.q_task.tolist())
        )
        st = RvgState(
            list(self.state.psi_sign),
            [True] * len(self.state.latched),
            list(self.state.tip_direction),
        )
        rv = reaction(self.arm.points(q), pose[1], self.p_WO, self.params, st)
        return self.coordinates(update_target(pose, rv, self.task, self.params.attraction))

    def jacobian(self, xi, eps: float = 1e-6) -> np.ndarray:
        J = np.empty((7, 7))
        for i in range(7):
            d = np.zeros(7)
            d[i] = eps
            J[:, i] = (self.step(xi + d) - self.step(xi - d)) / (2 * eps)
        return J


@dataclass
class IterationResult:
    attraction: float
    d_max: float
    rho: float
    equilibrium: list[float]  # xi*
    spectral_radius: float
    dominant_eigenvalue: complex
    kind: str  # "monotone", "oscillating", "diverging", "out of range"
    simulated: str  # what iterating 300 times showed: "converged", "oscillating", ...


def classify(eigenvalues: np.ndarray, tol: float = 1e-9) -> tuple[float, complex, str]:
    k = int(np.argmax(np.abs(eigenvalues)))
    lam = complex(eigenvalues[k])
    rho = abs(lam)
    if rho >= 1.0 - tol:
        return rho, lam, "diverging" if rho > 1.0 + tol else "marginal"
    if abs(lam.imag) < 1e-9 and lam.real >= 0.0:  # the slowest mode decays without sign
        return rho, lam, "monotone"  # changes
    return rho, lam, "oscillating"


def simulate_iteration(it: RvgIteration, max_iterations: int = 5000, tol: float = 1e-11):
    """Iterates from the task pose until the step is below tol. Returns (path, verdict):
    "converged, monotone" (the steps keep their direction), "converged, oscillating"
    (they alternate), "oscillating" (no convergence, bounded) or "diverging"."""
    xi = np.zeros(7)
    path, steps = [xi], []
    for _ in range(max_iterations):
        nxt = it.step(xi)
        steps.append(nxt - xi)
        path.append(nxt)
        xi = nxt
        if np.linalg.norm(steps[-1]) < tol:
            break
    path = np.array(path)
    steps = np.array(steps)
    norms = np.linalg.norm(steps, axis=1)
    if norms[-1] >= tol:
        grows = norms[-1] > 10 * norms[len(norms) // 2]
        return path, "diverging" if grows else "oscillating"
    # Near the equilibrium (steps below 1e-3 of the largest) the dominant mode decides:
    # consecutive steps point the same way (monotone) or alternate (oscillating).
    tail = steps[(norms < 1e-3 * norms.max()) & (norms > 10 * tol)]
    if len(tail) < 3:
        return path, "converged, monotone"
    dots = np.einsum("ij,ij->i", tail[1:], tail[:-1])
    alternating = np.count_nonzero(dots < 0) > len(dots) // 2
    return path, "converged, oscillating" if alternating else "converged, monotone"


def analyze_iteration(arm, q_task, p_WO, params: RvgParams) -> IterationResult:
    it = RvgIteration(arm, q_task, p_WO, params)
    try:
        path, simulated = simulate_iteration(it)
    except IkError:
        return IterationResult(
            params.attraction,
            params.d_max,
            params.rho,
            [math.nan] * 7,
            math.nan,
            complex(math.nan),
            "infeasible",
            "left the workspace",
        )
    xi = path[-1]
    if params.attraction == 0.0:
        # Eq. (9) as printed has no equilibrium inside the reaction range: the target moves
        # until the obstacle is out of range (converged) or keeps accumulating.
        kind = "out of range" if simulated.startswith("converged") else "accumulating"
        return IterationResult(
            0.0, params.d_max, params.rho, xi.tolist(), 1.0, 1.0 + 0j, kind, simulated
        )
    J = it.jacobian(xi)
    rho, lam, kind = classify(np.linalg.eigvals(J))
    return IterationResult(
        params.attraction, params.d_max, params.rho, xi.tolist(), rho, lam, kind, simulated
    )


def iteration_map(arm, q_task, p_WO, base: RvgParams, attractions, d_maxs, rhos):
    return [
        analyze_iteration(arm, q_task, p_WO, replace(base, attraction=a, d_max=d, rho=r))
        for a in attractions
        for d in d_maxs
        for r in rhos
    ]


# ---------------------------------------------------------------- (c) vOTG convergence


def votg_convergence(cases: int = 100, seed: int = 0, dt: float = 1e-3) -> dict:
    """Rest-to-rest moves: arrival tick over the bang-bang optimum, and the stop."""
    rng = np.random.default_rng(seed)
    ratios, overshoot, stop_after = [], 0.0, []
    for _ in range(cases):
        e = rng.normal(0, 1, 3) * rng.uniform(0.01, 0.4)
        a_max = float(rng.uniform(1.0, 4.0))
        g = LinearGroup([0.0, 0.0, 0.0], a_max, dt)
        g.set_target(e.tolist())
        path, k = [np.zeros(3)], 0
        while g.step()[2]:
            path.append(np.array(g.P))
            k += 1
        path.append(np.array(g.P))
        path = np.array(path)
        D = float(np.linalg.norm(e))
        arrival = int(np.flatnonzero(np.all(path == e, axis=1))[0])
        ratios.append(arrival / (2 * math.sqrt(D / a_max) / dt))
        overshoot = max(overshoot, float((path @ (e / D)).max() / D - 1.0))
        stop_after.append(len(path) - 1 - arrival)
    return {
        "arrival_over_optimum_max": max(ratios),
        "arrival_over_optimum_mean": float(np.mean(ratios)),
        "overshoot_max": overshoot,
        "stop_ticks_after_arrival_max": max(stop_after),
    }


# ---------------------------------------------------------------- the report


def stability_report(quick: bool = False) -> dict:
    """Everything `srs-drake analyze stability` prints and writes as JSON."""
    from srs_drake.assembly.scenario import DEFAULT_Q_TASK
    from srs_drake.plant.arm_reader import load_srs_arm
    from srs_drake.plant.models import ARM

    q_task = DEFAULT_Q_TASK
    modes = closed_loop_modes(q_task)
    arm = load_srs_arm(ARM)
    pts = arm.points(q_task)
    # A static obstacle 15 cm from the elbow, across the arm plane (the elbow experiment's
    # approach direction), and the full RVG with attraction.
    p_WO = pts["E"] + np.array([0.0, 0.15, 0.0])
    grid = (
        ([0.1, 0.3], [0.4, 0.8], [0.25])
        if quick
        else ([0.05, 0.1, 0.2, 0.4, 0.8], [0.2, 0.4, 0.8], [0.1, 0.25, 0.5])
    )
    rows = iteration_map(arm, q_task, p_WO, RvgParams(), *grid)
    return {
        "max_abs_eigenvalue": modes.max_abs_eigenvalue,
        "eigenvalues": [[float(z.real), float(z.imag)] for z in modes.eigenvalues],
        "natural_frequencies_rad_s": modes.natural_frequencies,
        "damping_ratios": modes.damping_ratios,
        "stiffness": 400.0,
        "damping_ratio": 1.0,
        "stable_stiffness_limit": modes.stiffness_limit,
        "rvg_iteration": [
            {
                "attraction": r.attraction,
                "d_max": r.d_max,
                "rho": r.rho,
                "spectral_radius": r.spectral_radius,
                "dominant_eigenvalue": [r.dominant_eigenvalue.real, r.dominant_eigenvalue.imag],
                "kind": r.kind,
                "simulated": r.simulated,
                "equilibrium": r.equilibrium,
            }
            for r in rows
        ],
        "votg": votg_convergence(40 if quick else 200),
    }


def format_report(rep: dict) -> str:
    lines = [
        "closed loop (plant + impedance controller, K = 400, zeta = 1, 1 ms):",
        f"  max |eigenvalue| {rep['max_abs_eigenvalue']:.6f}; omega_n "
        f"{np.mean(rep['natural_frequencies_rad_s']):.2f} rad/s, zeta "
        f"{np.mean(rep['damping_ratios']):.3f}; stable for K < {rep['stable_stiffness_limit']:.4g}",
        "RVG iteration x <- x + RV(x) + lambda (x_task - x), obstacle 15 cm from the elbow:",
        "  lambda  D_max  rho   spectral radius  kind          iterating shows",
    ]
    for r in rep["rvg_iteration"]:
        lines.append(
            f"  {r['attraction']:<6.2f}  {r['d_max']:<5.2f}  {r['rho']:<4.2f}  "
            f"{r['spectral_radius']:<15.4f}  {r['kind']:<12}  {r['simulated']}"
        )
    v = rep["votg"]
    lines.append(
        f"vOTG: arrival / bang-bang optimum max {v['arrival_over_optimum_max']:.4f}, overshoot "
        f"{v['overshoot_max']:.1e}, stops {v['stop_ticks_after_arrival_max']} ticks after arrival"
    )
    return "\n".join(lines)


def plot(rep: dict, path) -> None:
    """Closed-loop eigenvalues with the unit circle, and the RVG iteration's spectral
    radius over lambda for each (D_max, rho), marked by what iterating showed."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4))

    (a1, a2) = fig.subplots(1, 2)
    ev = np.array(rep["eigenvalues"])
    th = np.linspace(0, 2 * np.pi, 400)
    a1.plot(np.cos(th), np.sin(th), color="gray", lw=0.8)
    a1.scatter(ev[:, 0], ev[:, 1], marker="x", color="C3")
    a1.set_aspect("equal")
    a1.set_title(f"closed loop: max |z| = {rep['max_abs_eigenvalue']:.5f}")
    inset = a1.inset_axes([0.05, 0.05, 0.4, 0.4])
    inset.scatter(ev[:, 0], ev[:, 1], marker="x", color="C3")
    inset.set_title("near z = 1", fontsize=7)
    rows = rep["rvg_iteration"]
    combos = sorted({(r["d_max"], r["rho"]) for r in rows})
    for d_max, rho in combos:
        sel = sorted(
            (r for r in rows if r["d_max"] == d_max and r["rho"] == rho),
            key=lambda r: r["attraction"],
        )
        lam = [r["attraction"] for r in sel]
        (line,) = a2.plot(
            lam, [r["spectral_radius"] for r in sel], lw=0.8, label=f"D_max {d_max}, rho {rho}"
        )
        for r in sel:
            a2.scatter(
                r["attraction"],
                r["spectral_radius"],
                color=line.get_color(),
                marker="o" if r["kind"] == "monotone" else "^",
            )
    a2.axhline(1.0, color="black", lw=0.8)
    a2.set_xlabel("attraction lambda")
    a2.set_ylabel("spectral radius (o monotone, ^ oscillating)")
    a2.set_title("RVG iteration, obstacle 15 cm from the elbow")
    a2.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
