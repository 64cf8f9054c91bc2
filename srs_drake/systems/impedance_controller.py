"""ImpedanceController: joint-space inverse-dynamics impedance control with gravity."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.multibody.tree import MultibodyForces_
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from srs_drake.core.callback_timing import timed


def impedance_gains(stiffness, damping_ratio):
    """(K, D) per joint: with exact inverse dynamics the error obeys
    e'' + D e' + K e = 0, so omega_n = sqrt(K) and D = 2 zeta sqrt(K)."""
    K = np.asarray(stiffness, float).reshape(-1)
    zeta = np.broadcast_to(np.asarray(damping_ratio, float), K.shape)
    if np.any(K <= 0.0) or np.any(zeta < 0.0):
        raise ValueError("stiffness must be > 0 and damping_ratio >= 0")
    return K, 2.0 * zeta * np.sqrt(K)


class _ImpedanceLaw:
    """The controller's computations, shared by every scalar type of ImpedanceController_."""

    @property
    def gains(self):
        return self._K.copy(), self._D.copy()

    def _unclamped(self, context):
        n = self._n
        x = self._x.Eval(context)
        xd = self._xd.Eval(context)
        ad = self._ad.Eval(context) if self._ad.HasValue(context) else np.zeros(n)
        self._plant.SetPositionsAndVelocities(self._ctx, x)
        vdot = ad + self._K * (xd[:n] - x[:n]) + self._D * (xd[n:] - x[n:])
        self._plant.CalcForceElementsContribution(self._ctx, self._forces)
        tau = self._plant.CalcInverseDynamics(self._ctx, vdot, self._forces)
        if self._implicit is not None:  # the discrete plant damps v_next = v + h vdot
            tau = tau + self._implicit * vdot
        return tau

    @timed
    def _calc_tau(self, context, output):
        tau = self._unclamped(context)
        if self._clamp and self._T is float:  # the same clamp, vectorised
            tau = np.clip(tau, -self._limits, self._limits)
        elif self._clamp:
            tau = np.array(
                [
                    t if abs(_value(t)) <= lim else type(t)(np.sign(_value(t)) * lim)
                    for t, lim in zip(tau, self._limits)
                ]
            )
        output.SetFromVector(tau)

    def _calc_saturation(self, context, output):
        tau = self._unclamped(context)
        sat = [1.0 if abs(_value(t)) > lim else 0.0 for t, lim in zip(tau, self._limits)]
        output.SetFromVector(np.array([self._T(s) for s in sat]) if self._T is not float else sat)


@TemplateSystem.define("ImpedanceController_", T_list=[float, AutoDiffXd])
def ImpedanceController_(T):
    class Impl(LeafSystem_[T], _ImpedanceLaw):
        """tau = ID(q, v, a_d + K (q_d - q) + D (v_d - v)), gravity included, every step.

        The plant's own inverse dynamics (CalcForceElementsContribution, so gravity and
        joint damping, then CalcInverseDynamics), per-joint stiffness K (1/s^2) and a
        damping ratio (D = 2 zeta sqrt(K)); the torque is clamped to the effort limits
        (flagged per joint on `saturation`). With `plant_time_step` h > 0 (the simulated
        plant is discrete), joint damping b is compensated at the end-of-step velocity,
        as Drake's discrete solver applies it implicitly: tau += b h vdot (nothing changes
        for joints without damping; on light distal links with damping it matters).
        Scalar-convertible (float, AutoDiffXd) so that Drake's Linearize works on plant +
        controller.

        .. pydrake_system::

            name: ImpedanceController
            input_ports:
            - estimated_state
            - desired_state
            - desired_acceleration
            output_ports:
            - actuation
            - saturation

        estimated_state and desired_state are [q, v] (2 n); desired_acceleration is n
        (zero when unconnected); plant: a finalized MultibodyPlant of the arm alone.
        """

        def _construct(
            self,
            plant,
            stiffness,
            damping_ratio,
            effort_limits=None,
            clamp=True,
            plant_time_step=0.0,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not plant.is_finalized():
                raise ValueError("ImpedanceController needs a finalized plant")
            self._plant_f = plant
            self._T = T
            self._plant = plant if T is float else plant.ToScalarType[T]()
            self._ctx = self._plant.CreateDefaultContext()
            self._forces = MultibodyForces_[T](self._plant)
            n = plant.num_velocities()
            self._n = n
            self._stiffness = np.asarray(stiffness, float)
            self._zeta = damping_ratio
            self._K, self._D = impedance_gains(np.broadcast_to(stiffness, (n,)), damping_ratio)
            if effort_limits is None:
                effort_limits = np.full(n, np.inf)
                for i in plant.GetJointActuatorIndices():
                    act = plant.get_joint_actuator(i)
                    effort_limits[act.joint().velocity_start()] = act.effort_limit()
            self._limits = np.asarray(effort_limits, float)
            self._clamp = bool(clamp)
            self._time_step = float(plant_time_step)
            b = _joint_damping(plant)
            self._implicit = b * self._time_step if self._time_step > 0 and b.any() else None
            self._x = self.DeclareVectorInputPort("estimated_state", 2 * n)
            self._xd = self.DeclareVectorInputPort("desired_state", 2 * n)
            self._ad = self.DeclareVectorInputPort("desired_acceleration", n)
            tickets = {self._x.ticket(), self._xd.ticket(), self._ad.ticket()}
            self.DeclareVectorOutputPort("actuation", n, self._calc_tau, tickets)
            self.DeclareVectorOutputPort("saturation", n, self._calc_saturation, tickets)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other._plant_f,
                other._stiffness,
                other._zeta,
                other._limits,
                other._clamp,
                other._time_step,
                converter=converter,
            )

    return Impl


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


ImpedanceController = ImpedanceController_[None]
