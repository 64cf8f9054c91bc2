"""Exact kinematics of a 7-DoF S-R-S arm: FK, the arm angle psi and the analytic IK.

The arm is a canonical chain whose zero pose points straight up, with joint axes z, y, z,
y, z, y, z (user angle q_i = sigma_i theta_i) and an optional in-plane elbow offset; the
arm angle psi is defined through the elbow axis, so it stays defined for a stretched
elbow. SrsArm holds the arm's parameters and validates inputs; the math lives in module
functions: srs_fk (FK, psi, branch flags), srs_ik (closed-form IK of one pose),
srs_ik_batch (the same kernel over many poses), arm_angles (joint angles along psi and the feasible
psi intervals). Plain floats and numpy, no pydrake: reading an arm from a MultibodyPlant
is a plant adapter (srs_drake.plant.arm_reader), offered to users as the builder
functions srs_arm_from_plant and srs_arm_from_model_file of srs_drake.kinematics.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from srs_drake.core import arm_angles, srs_fk, srs_ik, srs_ik_batch
from srs_drake.core.ik_common import (
    BRANCHES,
    IkBatch,
    IkError,
    IkSolution,
    IkSolutions,
    SingularReferenceError,
    UnreachableError,
    as_rotation_and_position,
    check_branch,
    check_psi,
    check_q,
    vec7,
)
from srs_drake.core.so3 import require_rotation, rotation_angle_between

if TYPE_CHECKING:  # pragma: no cover
    from pydrake.math import RigidTransform

__all__ = [
    "BRANCHES",
    "IkBatch",
    "IkError",
    "IkSolution",
    "IkSolutions",
    "SingularReferenceError",
    "SrsArm",
    "UnreachableError",
    "rotation_angle_between",
]


def _check_lengths(d_bs, d_se, d_ew, d_wt, a_se, a_ew) -> None:
    values = {"d_bs": d_bs, "d_se": d_se, "d_ew": d_ew, "d_wt": d_wt, "a_se": a_se, "a_ew": a_ew}
    for name, val in values.items():
        if not math.isfinite(val):
            raise ValueError(f"{name} must be finite, got {val}")
    if not (d_se > 0.0 and d_ew > 0.0):
        raise ValueError(f"d_se and d_ew must be positive, got {d_se}, {d_ew}")


def _frame(X, name: str, default_p) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of an optional frame argument, checked to be a rotation (to 1e-9)."""
    if X is None:
        return np.eye(3), np.asarray(default_p, float)
    R, p = as_rotation_and_position(X, name)
    require_rotation(name, R, 1e-9)
    return R.copy(), p.copy()


class SrsArm:
    """A 7-DoF spherical-revolute-spherical arm: FK, arm angle, analytic IK, feasible psi.

    Build it from its parameters, or read it from a MultibodyPlant or a model file
    (srs_drake.plant.arm_reader; srs_arm_from_plant on the public srs_drake.kinematics).
    Lengths in m, angles in rad; all poses are in the world frame W (the arm's base
    frame B is X_WB, found from the model).

    Args:
        d_bs, d_se, d_ew: base to shoulder, shoulder to elbow, elbow to wrist (m).
        d_wt: wrist point W to the tip along the last axis (m); ignored if X_7T is given.
        a_se, a_ew: in-plane elbow offset on the upper-arm and forearm sides (m).
        sigma: joint axis signs, q_i = sigma_i * theta_i.
        q_lower, q_upper: joint position limits (rad).
        velocity_limits, acceleration_limits, effort_limits: per joint (rad/s, rad/s^2,
            N m); inf if unknown.
        X_WB: base pose (4x4 or RigidTransform); identity if None.
        X_7T: tip pose in the canonical wrist frame at W (identity rotation at q = 0);
            translation (0, 0, d_wt) if None.
        joint_names: for messages.
    """

    def __init__(
        self,
        d_bs: float = 0.36,
        d_se: float = 0.42,
        d_ew: float = 0.40,
        d_wt: float = 0.126,
        a_se: float = 0.0,
        a_ew: float = 0.0,
        sigma=(1, 1, 1, -1, 1, 1, 1),
        q_lower=None,
        q_upper=None,
        velocity_limits=None,
        effort_limits=None,
        X_WB=None,
        X_7T=None,
        joint_names=None,
        acceleration_limits=None,
    ):
        _check_lengths(d_bs, d_se, d_ew, d_wt, a_se, a_ew)
        sigma = tuple(int(s) for s in sigma)
        if len(sigma) != 7 or any(s not in (1, -1) for s in sigma):
            raise ValueError(f"sigma must be seven signs +1/-1, got {sigma}")
        self.d_bs, self.d_se, self.d_ew = float(d_bs), float(d_se), float(d_ew)
        self.a_se, self.a_ew = float(a_se), float(a_ew)
        self.sigma = sigma
        self.q_lower = vec7(q_lower, -math.pi, "q_lower")
        self.q_upper = vec7(q_upper, math.pi, "q_upper")
        if np.any(self.q_lower > self.q_upper):
            raise ValueError("q_lower must not exceed q_upper")
        self.velocity_limits = vec7(velocity_limits, math.inf, "velocity_limits")
        self.effort_limits = vec7(effort_limits, math.inf, "effort_limits")
        self.acceleration_limits = vec7(acceleration_limits, math.inf, "acceleration_limits")
        if np.any(self.velocity_limits <= 0.0):
            raise ValueError("velocity_limits must be positive")
        if np.any(self.acceleration_limits <= 0.0):
            raise ValueError("acceleration_limits must be positive")
        self.joint_names = (
            tuple(joint_names) if joint_names else tuple(f"joint_{i + 1}" for i in range(7))
        )
        self.R_WB, self.p_WB = _frame(X_WB, "X_WB", np.zeros(3))
        self.R_7T, self.p_7T = _frame(X_7T, "X_7T", [0.0, 0.0, float(d_wt)])
        self.d_wt = float(np.linalg.norm(self.p_7T))
        self._derive_constants()
        self.position_indices = tuple(range(7))

    def _derive_constants(self) -> None:
        """The constants the IK kernels read, bound once as plain floats."""
        self.L_se = math.hypot(self.a_se, self.d_se)
        self.L_ew = math.hypot(self.a_ew, self.d_ew)
        self.delta = math.atan2(
            self.a_se * self.d_ew + self.a_ew * self.d_se,
            self.d_se * self.d_ew - self.a_se * self.a_ew,
        )
        self.cos_delta, self.sin_delta = math.cos(self.delta), math.sin(self.delta)
        self.base_identity = bool(np.array_equal(self.R_WB, np.eye(3)) and not self.p_WB.any())
        self.tool_identity_rotation = bool(np.array_equal(self.R_7T, np.eye(3)))
        # W = p_tip - R_tip w_T with w_T = R_7T^T p_7T (the wrist in tip coordinates).
        self.w_T = tuple(float(x) for x in self.R_7T.T @ self.p_7T)
        self.lo = tuple(float(x) for x in self.q_lower)
        self.hi = tuple(float(x) for x in self.q_upper)
        # Joints whose range reaches beyond (-pi, pi] may need a 2 pi shift.
        self.needs_shift = tuple(lo < -math.pi or hi > math.pi for lo, hi in zip(self.lo, self.hi))
        self.any_shift = any(self.needs_shift)
        self.ik_kernel_constants = srs_ik.kernel_constants(self)

    def __repr__(self) -> str:
        return (
            f"SrsArm(d_bs={self.d_bs:g}, d_se={self.d_se:g}, d_ew={self.d_ew:g}, "
            f"d_wt={self.d_wt:g}, a_se={self.a_se:g}, a_ew={self.a_ew:g}, sigma={self.sigma})"
        )

    # ------------------------------------------------------------------ checks and FK

    def within_limits(self, q, tolerance: float = 0.0) -> bool:
        """True if every joint of q is within its position limits (plus tolerance)."""
        lo, hi = self.lo, self.hi
        if tolerance:
            return all(a - tolerance <= x <= b + tolerance for x, a, b in zip(q, lo, hi))
        return (
            lo[0] <= q[0] <= hi[0]
            and lo[1] <= q[1] <= hi[1]
            and lo[2] <= q[2] <= hi[2]
            and lo[3] <= q[3] <= hi[3]
            and lo[4] <= q[4] <= hi[4]
            and lo[5] <= q[5] <= hi[5]
            and lo[6] <= q[6] <= hi[6]
        )

    def tip_pose(self, q) -> RigidTransform:
        """X_WT, the tip pose in the world frame."""
        from pydrake.math import RigidTransform, RotationMatrix

        R, p = self.tip_pose_matrix(q)
        return RigidTransform(RotationMatrix(R), p)

    def tip_pose_matrix(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(R_WT, p_WT) as numpy arrays (no pydrake needed)."""
        q = check_q(q)
        _, _, _, T, _, _, R_tip = srs_fk.fk_base(self, q)
        return self.R_WB @ R_tip, self.R_WB @ T + self.p_WB

    def points(self, q) -> dict[str, np.ndarray]:
        """The paper's representative points S, P, E, A, W, T in the world frame."""
        q = check_q(q)
        S, E, W, T, _, _, _ = srs_fk.fk_base(self, q)
        pts = {"S": S, "P": 0.5 * (S + E), "E": E, "A": 0.5 * (E + W), "W": W, "T": T}
        return {k: self.R_WB @ v + self.p_WB for k, v in pts.items()}

    def fk_batch(self, Q) -> dict[str, np.ndarray]:
        """Points, tip pose and arm angle of many configurations; see srs_fk.fk_batch."""
        return srs_fk.fk_batch(self, Q)

    def arm_angle(self, q) -> float:
        """psi(q) in (-pi, pi]: the angle, about the shoulder-wrist axis SW, from the normal
        of the vertical plane through S and W (joint 1's axis lies in it) to the elbow
        axis (joint 4's).

        Raises SingularReferenceError when the wrist is on the joint-1 axis.
        """
        q = check_q(q)
        S, _, W, _, R03, _, _ = srs_fk.fk_base(self, q)
        return srs_fk.psi_from(W - S, R03[:, 1])

    def branch(self, q) -> tuple[int, int, int]:
        """Branch flags (GC2, GC4, GC6) of q: the signs of q2, of q4 from the stretched
        elbow, and of q6; sign(0) = +1."""
        q = check_q(q)
        return srs_fk.branch_flags(self, q)

    # ------------------------------------------------------------------ inverse kinematics

    def ik(self, X_WT, psi: float, q_hint=None) -> IkSolutions:
        """All IK solutions (up to 8) of tip pose X_WT at arm angle psi: a sequence of
        IkSolution (built as read); `.q` gives all their joint angles as one (n, 7) array.

        Solutions on merged branches (stretched or folded elbow; theta2 = 0 or theta6 = 0)
        are reported once, with the flag +1. q_hint resolves theta1 (theta5) at a shoulder
        (wrist) singularity; without it theta1 (theta5) = 0 there.
        Raises UnreachableError or SingularReferenceError.
        """
        if q_hint is None:
            out, n = self._solve(X_WT, psi, srs_ik.ALL_BRANCHES, _NO_HINT, _CHECK)
        else:
            hint = _hint_array(q_hint)
            out, n = self._solve(X_WT, psi, srs_ik.ALL_BRANCHES, hint, _CHECK_HINT)
        return IkSolutions(out, n)

    def ik_nearest(self, X_WT, psi: float, q_hint, branch=None) -> np.ndarray:
        """The solution on q_hint's branch (or `branch`) nearest to q_hint.

        Every angle is the representative within its joint limits when there is one
        (for a range beyond (-pi, pi], the one nearest to the hint). The result may be
        outside the joint limits: check with within_limits().
        """
        index = srs_ik.HINT_BRANCH if branch is None else BRANCHES.index(check_branch(branch))
        out, _ = self._solve(X_WT, psi, index, _hint_array(q_hint), _CHECK_NEAREST)
        return out[0, :7]  # a view of the call's own buffer

    def ik_on_branch(self, R_WT, p_WT, psi: float, branch, q_hint) -> list[float]:
        """ik_nearest for hot loops: R_WT (3x3 array), p_WT (3,), finite psi, a valid
        branch and hint, all trusted (no validation). Returns a list of 7 angles in
        (-pi, pi] (shifted into the limits where needed); raises IkError."""
        out = np.empty((8, 8))
        n = srs_ik.solve_pose(
            self.ik_kernel_constants,
            R_WT,
            p_WT,
            psi,
            _BRANCH_INDEX[tuple(branch)],
            np.asarray(q_hint, float),
            srs_ik.HAS_HINT,
            out,
        )
        if n < 0:
            self._raise_ik_error(n, (R_WT, p_WT), psi, q_hint)
        return out[0, :7].tolist()

    def _solve(self, X_WT, psi, branch: int, hint: np.ndarray, flags: int):
        """srs_ik's kernel on a pose as the public methods take it: (its output array, the
        number of solutions in it); raises on the kernel's error codes."""
        out = np.empty((8, 8))
        if hasattr(X_WT, "GetAsMatrix4"):  # a RigidTransform
            M = X_WT.GetAsMatrix4()
            n = srs_ik.solve_matrix(
                self.ik_kernel_constants, M, float(psi), branch, hint, flags, out
            )
        else:
            R, p = _pose_arrays(X_WT)
            n = srs_ik.solve_pose(
                self.ik_kernel_constants, R, p, float(psi), branch, hint, flags, out
            )
        if n < 0:
            self._raise_ik_error(n, X_WT, psi, hint if flags & srs_ik.HAS_HINT else None)
        return out, n

    def _raise_ik_error(self, code: int, X_WT, psi, q_hint) -> None:
        """The exception of one of srs_ik's error codes, with its message."""
        if code == srs_ik.HINT_NOT_FINITE:
            check_q(q_hint, "q_hint")
        R, p = as_rotation_and_position(X_WT)  # refuses NaN and inf in the pose
        check_psi(psi)
        if code == srs_ik.NOT_A_ROTATION:
            raise ValueError(
                f"X_WT: the rotation is not orthonormal (error "
                f"{srs_ik.rotation_check_error(R):.2e}); re-orthonormalize it first"
            )
        if code == srs_ik.UNREACHABLE:
            w = self.R_WB.T @ (p - self.p_WB) - self.R_WB.T @ R @ np.array(self.w_T)
            L = float(np.linalg.norm(w - (0.0, 0.0, self.d_bs)))
            raise UnreachableError(
                f"the wrist point is {L:.9f} m from the shoulder; the arm "
                f"reaches {abs(self.L_se - self.L_ew):.9f} to {self.L_se + self.L_ew:.9f} m"
            )
        if code == srs_ik.SINGULAR_REFERENCE:
            raise SingularReferenceError(
                "the wrist is on the joint-1 axis: the arm angle is undefined there"
            )
        raise ValueError(f"X_WT refused by the IK (code {code})")

    def ik_batch(self, p_WT, R_WT, psi, branch=None) -> IkBatch:
        """Vectorised IK of N poses; see srs_ik_batch.ik_batch."""
        return srs_ik_batch.ik_batch(self, p_WT, R_WT, psi, branch)

    def psi_coefficients(self, X_WT, branch):
        """Closed form of the joint angles in psi on one branch; see
        arm_angles.psi_coefficients."""
        return arm_angles.psi_coefficients(self, X_WT, branch)

    def feasible_arm_angles(
        self, X_WT, branch, q_lower=None, q_upper=None
    ) -> list[tuple[float, float]]:
        """Intervals of psi where the IK on `branch` is within the joint limits (or
        q_lower / q_upper); see arm_angles.feasible_arm_angles."""
        return arm_angles.feasible_arm_angles(self, X_WT, branch, q_lower, q_upper)

    def joint_angles_along_psi(self, X_WT, branch, psi) -> np.ndarray:
        """Joint angles (user units, shifted into limits where a 2 pi shift helps) on one
        branch at many arm angles psi (M,), shape (M, 7); vectorised, no singular fix-up."""
        coeffs = arm_angles.psi_coefficients(self, X_WT, branch)
        return arm_angles.angles_from_coefficients(self, coeffs, check_branch(branch), psi)


_NO_HINT = np.zeros(7)
_BRANCH_INDEX = {b: i for i, b in enumerate(BRANCHES)}
# A solution's code 2 k + w (srs_ik) to its branch flags and its within-limits flag.
_CHECK = srs_ik.CHECK
_CHECK_HINT = srs_ik.CHECK | srs_ik.HAS_HINT
_CHECK_NEAREST = srs_ik.CHECK | srs_ik.HAS_HINT | srs_ik.NEAREST


def _pose_arrays(X) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) float arrays of an (R, p) pair or a 4x4 matrix, with the shapes the IK
    kernel reads (it checks the values itself)."""
    if isinstance(X, tuple) and len(X) == 2:
        R, p = X
        if not (isinstance(R, np.ndarray) and R.dtype == np.float64 and R.shape == (3, 3)):
            R = np.asarray(R, float)
        if not (isinstance(p, np.ndarray) and p.dtype == np.float64 and p.shape == (3,)):
            p = np.asarray(p, float)
        if R.shape == (3, 3) and p.shape == (3,):
            return R, p
    return as_rotation_and_position(X)  # the shape checks and their messages


def _hint_array(q) -> np.ndarray:
    if isinstance(q, np.ndarray) and q.dtype == np.float64 and q.shape == (7,):
        return q
    return np.array(check_q(q, "q_hint"))
