"""ImpedanceController: joint-space inverse-dynamics impedance control with gravity.

The law is inverse dynamics with a linear desired acceleration, so the controller is a
small stateless diagram of Drake's own C++ systems and costs the simulation no Python call
per step:

    [x, x_d, a_d] -> MatrixGain: vdot = a_d + K (q_r - q) + D (v_r - v)
    (x, vdot) -> InverseDynamics (the plant's force elements, so gravity and joint
                 damping, then CalcInverseDynamics) -> tau
    tau (+ b h vdot) -> Saturation -> actuation;  tau -> SaturationFlags -> saturation

Drake's InverseDynamicsController computes the same torque but carries a PID integral
state (continuous, even with a zero integral gain), which would make plant + controller a
hybrid system; this diagram keeps it a difference equation.

The reference (q_r, v_r) is the desired state itself, or, for a command stream sampled
every T whose v_d and a_d are backward differences of q_d (q_d[k] = q_d[k-1] + T v_d[k],
v_d[k] = v_d[k-1] + T a_d[k]: the analytic IK's and the QP's streams), the state the
tick's acceleration starts from: q_r = q_d - T v_d, v_r = v_d - T a_d. A discrete plant
of step T then follows the stream exactly, one tick late, and its acceleration is a_d.
Paired instead with the tick's own (q_d, v_d), a_d is one tick stale: each change of a_d
leaves a velocity error T |delta a_d| that the damping turns into extra acceleration (a
flip of a bang-bang command at 10 rad/s^2 with D = 40/s: 8 % over the command). The
substitution only changes the matrix. The b h vdot branch exists
only for a discrete plant with joint damping (see the class docstring); SaturationFlags is
the one Python system and runs only when its port is read.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import Adder, MatrixGain, Multiplexer, Saturation
from pydrake.systems.scalar_conversion import TemplateSystem


def impedance_gains(stiffness, damping_ratio):
    """(K, D) per joint: with exact inverse dynamics the error obeys
    e'' + D e' + K e = 0, so omega_n = sqrt(K) and D = 2 zeta sqrt(K)."""
    K = np.asarray(stiffness, float).reshape(-1)
    zeta = np.broadcast_to(np.asarray(damping_ratio, float), K.shape)
    if np.any(K <= 0.0) or np.any(zeta < 0.0):
        raise ValueError("stiffness must be > 0 and damping_ratio >= 0")
    return K, 2.0 * zeta * np.sqrt(K)


class ImpedanceController(Diagram):
    """tau = ID(q, v, a_d + K (q_r - q) + D (v_r - v)), gravity included, every step.

    The plant's own inverse dynamics (Drake's InverseDynamics system), per-joint
    stiffness K (1/s^2) and a damping ratio (D = 2 zeta sqrt(K)); the torque is clamped to
    the effort limits (flagged per joint on `saturation`). With `plant_time_step` h > 0
    (the simulated plant is discrete), joint damping b is compensated at the end-of-step
    velocity, as Drake's discrete solver applies it implicitly: tau += b h vdot (nothing
    changes for joints without damping; on light distal links with damping it matters).
    With `reference_period` T > 0 the reference is the state the command stream's tick
    starts from, (q_d - T v_d, v_d - T a_d) (module docstring); with 0, (q_d, v_d).
    Built from scalar-convertible systems (float, AutoDiffXd) so that Drake's Linearize
    works on plant + controller.

    .. pydrake_system::

        name: ImpedanceController
        input_ports:
        - estimated_state
        - desired_state
        - desired_acceleration
        output_ports:
        - actuation
        - saturation

    estimated_state and desired_state are [q, v] (2 n); desired_acceleration is n and,
    as for Drake's InverseDynamicsController, must be connected; with
    has_reference_acceleration=False the port does not exist and a_d = 0. plant: a
    finalized MultibodyPlant of the arm alone.
    """

    def __init__(
        self,
        plant,
        stiffness,
        damping_ratio,
        effort_limits=None,
        clamp: bool = True,
        plant_time_step: float = 0.0,
        has_reference_acceleration: bool = True,
        reference_period: float = 0.0,
    ):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("ImpedanceController needs a finalized plant")
        n = plant.num_velocities()
        K, D = impedance_gains(np.broadcast_to(stiffness, (n,)), damping_ratio)
        self._K, self._D = K, D
        self._plant = plant  # InverseDynamics refers to it: it must outlive this diagram
        if effort_limits is None:
            effort_limits = np.full(n, np.inf)
            for i in plant.GetJointActuatorIndices():
                act = plant.get_joint_actuator(i)
                effort_limits[act.joint().velocity_start()] = act.effort_limit()
        limits = np.asarray(effort_limits, float)
        if limits.shape != (n,) or np.any(np.isnan(limits)) or np.any(limits < 0.0):
            raise ValueError(f"effort_limits must be {n} numbers >= 0, got {effort_limits!r}")
        self._limits = limits
        b = _joint_damping(plant)
        implicit = b * float(plant_time_step) if plant_time_step > 0 and b.any() else None

        builder = DiagramBuilder()
        # vdot = a_d + K (q_d - q) + D (v_d - v): one matrix on [x, x_d, a_d].
        sizes = [2 * n, 2 * n] + ([n] if has_reference_acceleration else [])
        names = ["estimated_state", "desired_state", "desired_acceleration"][: len(sizes)]
        mux = builder.AddNamedSystem("stack", Multiplexer(sizes))
        for i, name in enumerate(names):
            builder.ExportInput(mux.get_input_port(i), name)
        T = float(reference_period)
        if not (np.isfinite(T) and T >= 0.0) or (T > 0.0 and not has_reference_acceleration):
            raise ValueError(
                "reference_period must be >= 0 s, and 0 without a reference acceleration;"
                f" got {reference_period!r}"
            )
        I = np.eye(n)
        # q_r = q_d - T v_d, v_r = v_d - T a_d, substituted into the law.
        blocks = [-K * I, -D * I, K * I, (D - K * T) * I]
        if has_reference_acceleration:
            blocks.append((1.0 - D * T) * I)
        law = builder.AddNamedSystem("impedance_law", MatrixGain(np.hstack(blocks)))
        builder.Connect(mux.get_output_port(), law.get_input_port())
        vdot = law.get_output_port()
        inverse = builder.AddNamedSystem("inverse_dynamics", InverseDynamics(plant))
        builder.ConnectInput("estimated_state", inverse.get_input_port_estimated_state())
        builder.Connect(vdot, inverse.get_input_port_desired_acceleration())
        tau = inverse.get_output_port_generalized_force()
        if implicit is not None:  # tau += b h vdot
            gain = builder.AddNamedSystem("implicit_damping", MatrixGain(np.diag(implicit)))
            total = builder.AddNamedSystem("add", Adder(2, n))
            builder.Connect(vdot, gain.get_input_port())
            builder.Connect(tau, total.get_input_port(0))
            builder.Connect(gain.get_output_port(), total.get_input_port(1))
            tau = total.get_output_port()
        flags = builder.AddNamedSystem("saturation_flags", SaturationFlags(limits))
        builder.Connect(tau, flags.get_input_port())
        builder.ExportOutput(_clamped(builder, tau, limits) if clamp else tau, "actuation")
        builder.ExportOutput(flags.get_output_port(), "saturation")
        builder.BuildInto(self)

    @property
    def gains(self):
        return self._K.copy(), self._D.copy()

    @property
    def effort_limits(self) -> np.ndarray:
        return self._limits.copy()


def _clamped(builder, tau, limits):
    sat = builder.AddNamedSystem("clamp", Saturation(-limits, limits))
    builder.Connect(tau, sat.get_input_port())
    return sat.get_output_port()


@TemplateSystem.define("SaturationFlags_", T_list=[float, AutoDiffXd])
def SaturationFlags_(T):
    class Impl(LeafSystem_[T]):
        """1 per joint whose torque magnitude exceeds its effort limit, else 0."""

        def _construct(self, limits, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._limits = np.asarray(limits, float)
            n = len(self._limits)
            self._tau = self.DeclareVectorInputPort("tau", n)
            self.DeclareVectorOutputPort("flags", n, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._limits, converter=converter)

        def _calc(self, context, output):
            tau = self._tau.Eval(context)
            values = np.array([_value(t) for t in tau]) if T is not float else tau
            flags = (np.abs(values) > self._limits).astype(float)
            output.SetFromVector(flags if T is float else np.array([T(f) for f in flags]))

    return Impl


SaturationFlags = SaturationFlags_[None]


def _joint_damping(plant) -> np.ndarray:
    """Viscous damping per velocity (N m s / rad) of the plant's joints."""
    b = np.zeros(plant.num_velocities())
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        if joint.num_velocities():
            b[joint.velocity_start() : joint.velocity_start() + joint.num_velocities()] = (
                joint.default_damping_vector()
            )
    return b


def _value(t):
    return t.value() if hasattr(t, "value") else float(t)
