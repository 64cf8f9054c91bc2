"""Exact kinematics of a 7-DoF S-R-S arm: FK, the arm angle psi and the analytic IK.

The math is ../shared/design/kinematics.md: a canonical chain whose zero pose points
straight up, joint axes z, y, z, y, z, y, z (user angle q_i = sigma_i theta_i), an optional
in-plane elbow offset, and the arm angle psi defined through the elbow axis so that it stays
defined for a stretched elbow.

Everything here is plain floats or numpy; pydrake is imported only by the two constructors
that read a MultibodyPlant. The single-pose IK is written on plain Python floats because
numpy on 3x3 arrays is mostly call overhead (kinematics.md section 10); the batch form is
vectorised numpy.

Speed-critical algebra: with M = Rz(theta1v) Ry(beta) the reference shoulder frame
(M e_z = u_SW), Rot(u_SW, psi) M = M Rz(psi), hence

    R03 = M Rz(psi) Ry(-gamma),   R04 = M Rz(psi) Ry(theta4 - gamma),

with gamma = atan2(v_x, v_z) of v = l_se + Ry(theta4) l_ew, and only the ten entries of R03
and R47 = R04^T R07 that the ZYZ extraction reads are formed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from pydrake.math import RigidTransform

__all__ = [
    "BRANCHES",
    "IkBatch",
    "IkError",
    "IkSolution",
    "SingularReferenceError",
    "SrsArm",
    "UnreachableError",
    "rotation_angle_between",
]

TWO_PI = 2.0 * math.pi

# The eight branch flags (GC2, GC4, GC6) in the order ik() and ik_batch() report them.
BRANCHES: tuple[tuple[int, int, int], ...] = tuple(
    (g2, g4, g6) for g4 in (1, -1) for g2 in (1, -1) for g6 in (1, -1)
)

# A target whose wrist is closer to the joint-1 axis than this fraction of |SW| has no
# defined arm angle (kinematics.md section 4.3, option a).
SINGULAR_REFERENCE_TOLERANCE = 1e-9
# |cos(theta4)| clip band: within it a target on the reach boundary is accepted.
REACH_TOLERANCE = 1e-12
# sin(theta2) or sin(theta6) below this is the shoulder or wrist singularity.
SINGULAR_JOINT_TOLERANCE = 1e-10
# 1 - |c4| below this merges the two elbow branches (stretched or folded elbow).
ELBOW_MERGE_TOLERANCE = 1e-12


class IkError(ValueError):
    """The analytic IK has no answer for this target."""


class UnreachableError(IkError):
    """The wrist point is farther from (or closer to) the shoulder than the arm reaches."""


class SingularReferenceError(IkError):
    """The wrist lies on the joint-1 axis, where the arm angle is undefined."""


class IkSolution(NamedTuple):
    """One IK solution: joint angles, its branch flags (GC2, GC4, GC6), a limit flag."""

    q: np.ndarray
    branch: tuple[int, int, int]
    within_limits: bool


@dataclass(frozen=True, slots=True)
class IkBatch:
    """IK of many poses at once (see SrsArm.ik_batch).

    q has shape (N, 8, 7) for all branches (ordered as BRANCHES) or (N, 7) for one;
    reachable (N,) is False where the target is out of reach or has a singular reference
    (q is NaN there); within_limits has the shape of q without its last axis.
    """

    q: np.ndarray
    reachable: np.ndarray
    within_limits: np.ndarray
    branches: tuple[tuple[int, int, int], ...]


def _wrap(a: float) -> float:
    """Angle wrapped into (-pi, pi]."""
    a = math.fmod(a + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def rotation_angle_between(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle of R_a R_b^T by the Frobenius form 2 asin(|R_a - R_b|_F / (2 sqrt 2)).

    Unlike acos((tr - 1)/2) it has no 3e-8 rad floor (kinematics.md section 6).
    """
    d = np.linalg.norm(np.asarray(R_a, float) - np.asarray(R_b, float))
    return 2.0 * math.asin(min(1.0, d / (2.0 * math.sqrt(2.0))))


def _as_rotation_and_position(X, name: str = "X_WT") -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of a RigidTransform, a 4x4 matrix or an (R, p) pair; refuses NaN and junk."""
    if hasattr(X, "rotation") and hasattr(X, "translation"):
        R = np.asarray(X.rotation().matrix(), float)
        p = np.asarray(X.translation(), float)
    elif isinstance(X, tuple) and len(X) == 2:
        R = np.asarray(X[0], float)
        p = np.asarray(X[1], float)
    else:
        M = np.asarray(X, float)
        if M.shape != (4, 4):
            raise ValueError(
                f"{name} must be a RigidTransform, a 4x4 matrix or an (R, p) pair; "
                f"got an array of shape {M.shape}"
            )
        R, p = M[:3, :3], M[:3, 3]
    if R.shape != (3, 3) or p.shape != (3,):
        raise ValueError(f"{name}: rotation must be 3x3 and position 3; got {R.shape}, {p.shape}")
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(p))):
        raise ValueError(f"{name} contains NaN or inf")
    return R, p


def _check_rotation(R: np.ndarray, name: str, tol: float = 1e-6) -> None:
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > tol or np.linalg.det(R) < 0.0:
        raise ValueError(
            f"{name} is not a rotation matrix (|R R^T - I| = {err:.2e}, det = "
            f"{np.linalg.det(R):.6f}); re-orthonormalize it first"
        )


class SrsArm:
    """A 7-DoF spherical-revolute-spherical arm: FK, arm angle, analytic IK, feasible psi.

    Build it from a MultibodyPlant (`from_plant`), a model file (`from_model_file`), or from
    its parameters directly. Lengths in m, angles in rad; all poses are in the world frame
    W (the arm's base frame B is X_WB, found from the model).

    Args:
        d_bs, d_se, d_ew: base to shoulder, shoulder to elbow, elbow to wrist (m).
        d_wt: wrist point W to the tip along the last axis (m); ignored if X_7T is given.
        a_se, a_ew: in-plane elbow offset on the upper-arm and forearm sides (m).
        sigma: joint axis signs, q_i = sigma_i * theta_i.
        q_lower, q_upper: joint position limits (rad).
        velocity_limits, effort_limits: per joint (rad/s, N m); inf if unknown.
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
    ):
        for name, val in (("d_bs", d_bs), ("d_se", d_se), ("d_ew", d_ew), ("d_wt", d_wt)):
            if not math.isfinite(val):
                raise ValueError(f"{name} must be finite, got {val}")
        for name, val in (("a_se", a_se), ("a_ew", a_ew)):
            if not math.isfinite(val):
                raise ValueError(f"{name} must be finite, got {val}")
        if not (d_se > 0.0 and d_ew > 0.0):
            raise ValueError(f"d_se and d_ew must be positive, got {d_se}, {d_ew}")
        sigma = tuple(int(s) for s in sigma)
        if len(sigma) != 7 or any(s not in (1, -1) for s in sigma):
            raise ValueError(f"sigma must be seven signs +1/-1, got {sigma}")
        self.d_bs, self.d_se, self.d_ew = float(d_bs), float(d_se), float(d_ew)
        self.a_se, self.a_ew = float(a_se), float(a_ew)
        self.sigma = sigma
        self.q_lower = self._vec7(q_lower, -math.pi, "q_lower")
        self.q_upper = self._vec7(q_upper, math.pi, "q_upper")
        if np.any(self.q_lower > self.q_upper):
            raise ValueError("q_lower must not exceed q_upper")
        self.velocity_limits = self._vec7(velocity_limits, math.inf, "velocity_limits")
        self.effort_limits = self._vec7(effort_limits, math.inf, "effort_limits")
        if np.any(self.velocity_limits <= 0.0):
            raise ValueError("velocity_limits must be positive")
        self.joint_names = (
            tuple(joint_names) if joint_names else tuple(f"joint_{i + 1}" for i in range(7))
        )
        if X_WB is None:
            R_WB, p_WB = np.eye(3), np.zeros(3)
        else:
            R_WB, p_WB = _as_rotation_and_position(X_WB, "X_WB")
            _check_rotation(R_WB, "X_WB", 1e-9)
        if X_7T is None:
            R_7T, p_7T = np.eye(3), np.array([0.0, 0.0, float(d_wt)])
        else:
            R_7T, p_7T = _as_rotation_and_position(X_7T, "X_7T")
            _check_rotation(R_7T, "X_7T", 1e-9)
        self.R_WB, self.p_WB = R_WB.copy(), p_WB.copy()
        self.R_7T, self.p_7T = R_7T.copy(), p_7T.copy()
        self.d_wt = float(np.linalg.norm(p_7T))
        # Derived constants (kinematics.md section 1.3).
        self.L_se = math.hypot(self.a_se, self.d_se)
        self.L_ew = math.hypot(self.a_ew, self.d_ew)
        self.delta = math.atan2(
            self.a_se * self.d_ew + self.a_ew * self.d_se,
            self.d_se * self.d_ew - self.a_se * self.a_ew,
        )
        self._cos_delta, self._sin_delta = math.cos(self.delta), math.sin(self.delta)
        self._base_identity = bool(np.array_equal(R_WB, np.eye(3)) and not p_WB.any())
        self._tool_identity_rotation = bool(np.array_equal(R_7T, np.eye(3)))
        # W = p_tip - R_tip w_T with w_T = R_7T^T p_7T (the wrist in tip coordinates).
        w_T = R_7T.T @ p_7T
        self._w_T = tuple(float(x) for x in w_T)
        self._R_7T_rows = tuple(tuple(float(x) for x in row) for row in R_7T)
        self._R_WB_rows = tuple(tuple(float(x) for x in row) for row in R_WB)
        self._p_WB = tuple(float(x) for x in p_WB)
        self._lo = tuple(float(x) for x in self.q_lower)
        self._hi = tuple(float(x) for x in self.q_upper)
        # Joints whose range reaches beyond (-pi, pi] may need a 2 pi shift.
        self._needs_shift = tuple(
            lo < -math.pi or hi > math.pi for lo, hi in zip(self._lo, self._hi)
        )
        self._any_shift = any(self._needs_shift)
        self._ik_constants = (
            *self._w_T,
            self.d_bs,
            self.L_se,
            self.L_ew,
            self.L_se**2 + self.L_ew**2,
            2.0 * self.L_se * self.L_ew,
            self.a_se,
            self.a_ew,
            self.d_se,
            self.d_ew,
            self._cos_delta,
            self._sin_delta,
            self.sigma,
        )
        self.position_indices = tuple(range(7))

    @staticmethod
    def _vec7(values, default: float, name: str) -> np.ndarray:
        if values is None:
            return np.full(7, default)
        v = np.asarray(values, float).reshape(-1)
        if v.shape != (7,) or np.any(np.isnan(v)):
            raise ValueError(f"{name} must be 7 numbers without NaN, got {values}")
        return v.copy()

    def __repr__(self) -> str:
        return (
            f"SrsArm(d_bs={self.d_bs:g}, d_se={self.d_se:g}, d_ew={self.d_ew:g}, "
            f"d_wt={self.d_wt:g}, a_se={self.a_se:g}, a_ew={self.a_ew:g}, sigma={self.sigma})"
        )

    # ------------------------------------------------------------------ constructors

    @classmethod
    def from_plant(cls, plant, model_instance, tip_frame=None, tolerance: float = 1e-6):
        """Reads an S-R-S arm from a finalized MultibodyPlant.

        The arm is the chain of revolute joints from `model_instance`'s base up to the tip
        frame (the instance's frame named "tip" unless `tip_frame` is given). Lengths,
        offsets, axis signs, limits and the base pose are read at q = 0; S and W are the
        intersections of the shoulder and wrist axes (not link-frame origins). An arm that
        is not S-R-S raises ValueError naming the joint that breaks the pattern.
        """
        from srs_drake.plant.arm_reader import read_srs_arm

        return read_srs_arm(cls, plant, model_instance, tip_frame, tolerance)

    @classmethod
    def from_model_file(cls, path, tip_frame_name: str = "tip", tolerance: float = 1e-6):
        """Same as from_plant, from an SDF/URDF file (base welded at the world origin)."""
        from srs_drake.plant.arm_reader import plant_from_model_file

        plant, instance = plant_from_model_file(path)
        tip = plant.GetFrameByName(tip_frame_name, instance)
        return cls.from_plant(plant, instance, tip, tolerance)

    # ------------------------------------------------------------------ helpers

    @staticmethod
    def _check_q(q, name: str = "q") -> list[float]:
        """q as 7 plain floats; ValueError for a wrong length, junk or NaN/inf."""
        try:
            if isinstance(q, np.ndarray) and q.dtype == np.float64 and q.shape == (7,):
                qq = q.tolist()
            else:
                qq = [float(x) for x in np.asarray(q, float).reshape(-1)]
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a sequence of 7 joint angles, got {q!r}") from None
        if len(qq) != 7:
            raise ValueError(f"{name} must have 7 joint angles, got {len(qq)}")
        total = qq[0] + qq[1] + qq[2] + qq[3] + qq[4] + qq[5] + qq[6]
        if total - total != 0.0:
            bad = [i for i, x in enumerate(qq) if not math.isfinite(x)]
            if bad:
                raise ValueError(f"{name}[{bad[0]}] is {qq[bad[0]]}; joint angles must be finite")
        return qq

    def within_limits(self, q, tolerance: float = 0.0) -> bool:
        """True if every joint of q is within its position limits (plus tolerance)."""
        lo, hi = self._lo, self._hi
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

    def _target(self, X, name: str = "X_WT"):
        """A tip pose (RigidTransform, 4x4 matrix or (R, p) pair) as plain floats in the
        base frame: (9 floats row-major, 3 floats). Refuses NaN/inf, wrong shapes and a
        matrix that is not a rotation (to 1e-6)."""
        if hasattr(X, "GetAsMatrix4"):
            m = X.GetAsMatrix4().tolist()
            Rb = m[0][:3] + m[1][:3] + m[2][:3]
            pb = [m[0][3], m[1][3], m[2][3]]
        else:
            R, p = _as_rotation_and_position(X, name)
            Rb, pb = R.ravel().tolist(), p.tolist()
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = Rb
        # Columns 1 and 3 unit and orthogonal, and column 3 = column 1 x column 2.
        err = (
            abs(r00 * r00 + r10 * r10 + r20 * r20 - 1.0)
            + abs(r02 * r02 + r12 * r12 + r22 * r22 - 1.0)
            + abs(r00 * r02 + r10 * r12 + r20 * r22)
            + abs(r10 * r21 - r20 * r11 - r02)
            + abs(r20 * r01 - r00 * r21 - r12)
            + abs(r00 * r11 - r10 * r01 - r22)
        )
        ptotal = pb[0] + pb[1] + pb[2]
        if not (err <= 1e-6 and ptotal - ptotal == 0.0):  # also catches NaN and inf
            if not all(map(math.isfinite, Rb + pb)):
                raise ValueError(f"{name} contains NaN or inf")
            raise ValueError(
                f"{name}: the rotation is not orthonormal (error {err:.2e}); "
                "re-orthonormalize it first"
            )
        if self._base_identity:
            return Rb, pb
        R = self.R_WB.T @ np.array(Rb).reshape(3, 3)
        p = self.R_WB.T @ (np.array(pb) - self.p_WB)
        return R.ravel().tolist(), p.tolist()

    # ------------------------------------------------------------------ forward kinematics

    def _fk_base(self, q):
        """Canonical FK in the base frame: (S, E, W, T, R03, R07, R_tip) as numpy."""
        t = [s * x for s, x in zip(self.sigma, q)]
        c = [math.cos(x) for x in t]
        s = [math.sin(x) for x in t]
        R03 = _rz(c[0], s[0]) @ _ry(c[1], s[1]) @ _rz(c[2], s[2])
        R04 = R03 @ _ry(c[3], s[3])
        R07 = R04 @ _rz(c[4], s[4]) @ _ry(c[5], s[5]) @ _rz(c[6], s[6])
        S = np.array([0.0, 0.0, self.d_bs])
        E = S + R03 @ np.array([self.a_se, 0.0, self.d_se])
        W = E + R04 @ np.array([-self.a_ew, 0.0, self.d_ew])
        T = W + R07 @ self.p_7T
        R_tip = R07 if self._tool_identity_rotation else R07 @ self.R_7T
        return S, E, W, T, R03, R07, R_tip

    def tip_pose(self, q) -> RigidTransform:
        """X_WT, the tip pose in the world frame."""
        from pydrake.math import RigidTransform, RotationMatrix

        R, p = self.tip_pose_matrix(q)
        return RigidTransform(RotationMatrix(R), p)

    def tip_pose_matrix(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(R_WT, p_WT) as numpy arrays (no pydrake needed)."""
        q = self._check_q(q)
        _, _, _, T, _, _, R_tip = self._fk_base(q)
        return self.R_WB @ R_tip, self.R_WB @ T + self.p_WB

    def points(self, q) -> dict[str, np.ndarray]:
        """The paper's representative points S, P, E, A, W, T in the world frame."""
        q = self._check_q(q)
        S, E, W, T, _, _, _ = self._fk_base(q)
        pts = {"S": S, "P": 0.5 * (S + E), "E": E, "A": 0.5 * (E + W), "W": W, "T": T}
        return {k: self.R_WB @ v + self.p_WB for k, v in pts.items()}

    def fk_batch(self, Q) -> dict[str, np.ndarray]:
        """points, tip pose and arm angle of many configurations at once (Q: (N, 7)):
        "S", "P", "E", "A", "W", "T" (N, 3) and "R_WT" (N, 3, 3) in the world frame, and
        "psi" (N,), NaN where the arm angle is undefined (the wrist on the joint-1 axis).
        Equal to points / tip_pose_matrix / arm_angle per row (to round-off)."""
        Q = np.asarray(Q, float).reshape(-1, 7)
        t = Q * self.sigma
        c, s = np.cos(t), np.sin(t)
        N = Q.shape[0]

        def rz(i):
            R = np.zeros((N, 3, 3))
            R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1] = c[:, i], -s[:, i], s[:, i], c[:, i]
            R[:, 2, 2] = 1.0
            return R

        def ry(i):
            R = np.zeros((N, 3, 3))
            R[:, 0, 0], R[:, 0, 2], R[:, 2, 0], R[:, 2, 2] = c[:, i], s[:, i], -s[:, i], c[:, i]
            R[:, 1, 1] = 1.0
            return R

        R03 = rz(0) @ ry(1) @ rz(2)
        R04 = R03 @ ry(3)
        R07 = R04 @ rz(4) @ ry(5) @ rz(6)
        S = np.broadcast_to(np.array([0.0, 0.0, self.d_bs]), (N, 3))
        E = S + R03 @ np.array([self.a_se, 0.0, self.d_se])
        W = E + R04 @ np.array([-self.a_ew, 0.0, self.d_ew])
        T = W + R07 @ self.p_7T
        R_tip = R07 if self._tool_identity_rotation else R07 @ self.R_7T
        x_sw, n = W - S, R03[:, :, 1]
        r = np.hypot(x_sw[:, 0], x_sw[:, 1])
        L = np.linalg.norm(x_sw, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            n_ref = np.stack([-x_sw[:, 1] / r, x_sw[:, 0] / r, np.zeros(N)], axis=1)
            u = x_sw / L[:, None]
            psi = np.arctan2(
                np.einsum("ij,ij->i", u, np.cross(n_ref, n)), np.einsum("ij,ij->i", n_ref, n)
            )
        psi[(r <= SINGULAR_REFERENCE_TOLERANCE * L) | (L == 0.0)] = np.nan
        out = {"S": S, "P": 0.5 * (S + E), "E": E, "A": 0.5 * (E + W), "W": W, "T": T}
        out = {k: v @ self.R_WB.T + self.p_WB for k, v in out.items()}
        out["R_WT"] = self.R_WB @ R_tip
        out["psi"] = psi
        return out

    def arm_angle(self, q) -> float:
        """psi(q) in (-pi, pi] (kinematics.md section 2.2).

        Raises SingularReferenceError when the wrist is on the joint-1 axis.
        """
        q = self._check_q(q)
        S, _, W, _, R03, _, _ = self._fk_base(q)
        return self._psi_from(W - S, R03[:, 1])

    @staticmethod
    def _psi_from(x_sw: np.ndarray, n: np.ndarray) -> float:
        r = math.hypot(x_sw[0], x_sw[1])
        L = float(np.linalg.norm(x_sw))
        if r <= SINGULAR_REFERENCE_TOLERANCE * L or L == 0.0:
            raise SingularReferenceError(
                "the wrist is on the joint-1 axis: the arm angle is undefined there"
            )
        n_ref = np.array([-x_sw[1] / r, x_sw[0] / r, 0.0])
        u = x_sw / L
        return math.atan2(float(u @ np.cross(n_ref, n)), float(n_ref @ n))

    def branch(self, q) -> tuple[int, int, int]:
        """Branch flags (GC2, GC4, GC6) of q (kinematics.md section 2.3), sign(0) = +1."""
        q = self._check_q(q)
        return self._flags(q)

    def _flags(self, q) -> tuple[int, int, int]:
        return (
            1 if q[1] >= 0.0 else -1,
            1 if _wrap(q[3] - self.sigma[3] * self.delta) >= 0.0 else -1,
            1 if q[5] >= 0.0 else -1,
        )

    # ------------------------------------------------------------------ inverse kinematics

    def ik(self, X_WT, psi: float, q_hint=None) -> list[IkSolution]:
        """All IK solutions (up to 8) of tip pose X_WT at arm angle psi.

        Solutions on merged branches (stretched or folded elbow; theta2 = 0 or theta6 = 0)
        are reported once, with the flag +1. q_hint resolves theta1 (theta5) at a shoulder
        (wrist) singularity; without it theta1 (theta5) = 0 there.
        Raises UnreachableError or SingularReferenceError.
        """
        Rb, pb = self._target(X_WT)
        psi = self._check_psi(psi)
        hint = self._check_q(q_hint, "q_hint") if q_hint is not None else None
        sols = self._solve(Rb, pb, psi, None, hint)
        qs = np.array([q for q, _ in sols])
        within = self.within_limits
        return [IkSolution(qs[k], f, within(q)) for k, (q, f) in enumerate(sols)]

    def ik_nearest(self, X_WT, psi: float, q_hint, branch=None) -> np.ndarray:
        """The solution on q_hint's branch (or `branch`) nearest to q_hint.

        Every angle is the representative within its joint limits when there is one
        (for a range beyond (-pi, pi], the one nearest to the hint). The result may be
        outside the joint limits: check with within_limits().
        """
        Rb, pb = self._target(X_WT)
        psi = self._check_psi(psi)
        hint = self._check_q(q_hint, "q_hint")
        flags = self._flags(hint) if branch is None else self._check_branch(branch)
        q = self._solve(Rb, pb, psi, flags, hint)[0][0]
        if self._any_shift:  # a range beyond (-pi, pi]: take the representative near the hint
            pi, lo, hi = math.pi, self._lo, self._hi
            for i, (h, x) in enumerate(zip(hint, q)):
                if h - x > pi or x - h > pi:
                    c = x + TWO_PI * round((h - x) / TWO_PI)
                    if lo[i] <= c <= hi[i] or not lo[i] <= x <= hi[i]:
                        q[i] = c
        return np.array(q)

    def ik_on_branch(self, R_WT, p_WT, psi: float, branch, q_hint) -> list[float]:
        """ik_nearest for hot loops: R_WT (3x3 array), p_WT (3,), finite psi, a valid
        branch and hint, all trusted (no validation). Returns a list of 7 angles in
        (-pi, pi] (shifted into the limits where needed); raises IkError."""
        if self._base_identity:
            Rb, pb = R_WT.ravel().tolist(), p_WT.tolist()
        else:
            Rb = (self.R_WB.T @ R_WT).ravel().tolist()
            pb = (self.R_WB.T @ (p_WT - self.p_WB)).tolist()
        return self._solve(Rb, pb, psi, branch, q_hint)[0][0]

    @staticmethod
    def _check_psi(psi) -> float:
        psi = float(psi)
        if not math.isfinite(psi):
            raise ValueError(f"psi must be finite, got {psi}")
        return psi

    @staticmethod
    def _check_branch(branch) -> tuple[int, int, int]:
        b = tuple(int(x) for x in branch)
        if len(b) != 3 or any(x not in (1, -1) for x in b):
            raise ValueError(f"branch must be three flags +1/-1, got {branch}")
        return b

    def _solve(self, Rb, pb, psi, flags, hint):
        """Core IK in base coordinates. Rb: 9 floats (row-major), pb: 3 floats.

        flags: one (GC2, GC4, GC6) or None for all. Returns [(q list, flags)].
        Written on plain floats with every constant bound once: this is the hot path of
        the 1 kHz IK system.
        """
        sqrt, atan2 = math.sqrt, math.atan2
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = Rb
        (wx, wy, wz, d_bs, L_se, L_ew, c4_off, c4_den, a_se, a_ew, d_se, d_ew, cd, sd, sig) = (
            self._ik_constants
        )
        # Wrist point: W = p_tip - R_tip w_T (R_tip = Rb).
        xs = pb[0] - (r00 * wx + r01 * wy + r02 * wz)
        ys = pb[1] - (r10 * wx + r11 * wy + r12 * wz)
        zs = pb[2] - (r20 * wx + r21 * wy + r22 * wz) - d_bs
        if not self._tool_identity_rotation:  # R07 = R_tip R_7T^T
            (t00, t01, t02), (t10, t11, t12), (t20, t21, t22) = self._R_7T_rows
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
                r00 * t00 + r01 * t01 + r02 * t02,
                r00 * t10 + r01 * t11 + r02 * t12,
                r00 * t20 + r01 * t21 + r02 * t22,
                r10 * t00 + r11 * t01 + r12 * t02,
                r10 * t10 + r11 * t11 + r12 * t12,
                r10 * t20 + r11 * t21 + r12 * t22,
                r20 * t00 + r21 * t01 + r22 * t02,
                r20 * t10 + r21 * t11 + r22 * t12,
                r20 * t20 + r21 * t21 + r22 * t22,
            )
        r2 = xs * xs + ys * ys
        L2 = r2 + zs * zs
        c4 = (L2 - c4_off) / c4_den
        if c4 > 1.0 or c4 < -1.0:
            if not -1.0 - REACH_TOLERANCE <= c4 <= 1.0 + REACH_TOLERANCE:
                raise UnreachableError(
                    f"the wrist point is {sqrt(L2):.9f} m from the shoulder; the arm "
                    f"reaches {abs(L_se - L_ew):.9f} to {L_se + L_ew:.9f} m"
                )
            c4 = 1.0 if c4 > 0.0 else -1.0
        L = sqrt(L2)
        if r2 <= (SINGULAR_REFERENCE_TOLERANCE * L) ** 2 or L == 0.0:
            raise SingularReferenceError(
                "the wrist is on the joint-1 axis: the arm angle is undefined there"
            )
        r = sqrt(r2)
        c1v, s1v = xs / r, ys / r
        cb, sb = zs / L, r / L
        ux, uy, uz = xs / L, ys / L, zs / L
        cp, sp = math.cos(psi), math.sin(psi)
        # n1, n2: the first two columns of M Rz(psi) (n2 is the elbow axis).
        n1x, n1y, n1z = cp * cb * c1v - sp * s1v, cp * cb * s1v + sp * c1v, -cp * sb
        n2x, n2y, n2z = -sp * cb * c1v - cp * s1v, -sp * cb * s1v + cp * c1v, sp * sb
        # The seven dot products R47 needs (r_j = column j of R07).
        n1r1 = n1x * r00 + n1y * r10 + n1z * r20
        n1r2 = n1x * r01 + n1y * r11 + n1z * r21
        n1r3 = n1x * r02 + n1y * r12 + n1z * r22
        n2r3 = n2x * r02 + n2y * r12 + n2z * r22
        ur1 = ux * r00 + uy * r10 + uz * r20
        ur2 = ux * r01 + uy * r11 + uz * r21
        ur3 = ux * r02 + uy * r12 + uz * r22

        sa = sqrt((1.0 - c4) * (1.0 + c4))
        s2, s4, s6 = sig[1], sig[3], sig[5]
        if flags is None:
            if 1.0 - abs(c4) <= ELBOW_MERGE_TOLERANCE:
                g4_list = (s4,)
            else:
                g4_list = (s4, -s4)
            g2s = g6s = (1, -1)
        else:
            g4_list = (s4 * flags[1],)
            g2s, g6s = (s2 * flags[0],), (s6 * flags[2],)
        tol2 = SINGULAR_JOINT_TOLERANCE * SINGULAR_JOINT_TOLERANCE
        open_elbow = 0.0 < sa
        out = []
        for g4 in g4_list:
            # theta4 = delta + g4 acos(c4), through cos/sin sums (no acos on the fast path).
            c_4 = cd * c4 - g4 * sd * sa
            s_4 = sd * c4 + g4 * cd * sa
            q4 = s4 * atan2(s_4, c_4)
            vx = a_se - a_ew * c_4 + d_ew * s_4
            vz = d_se + a_ew * s_4 + d_ew * c_4
            cg, sg = vz / L, vx / L
            cf, sf = c_4 * cg + s_4 * sg, s_4 * cg - c_4 * sg
            # R03: third column (a02, a12, a22) and R03[2,0] = a20, R03[2,1] = n2z.
            a02 = cg * ux - sg * n1x
            a12 = cg * uy - sg * n1y
            a22 = cg * uz - sg * n1z
            # R47: R47[0,2] = b02, R47[1,2] = n2r3, R47[2,*] = (b20, b21, b22).
            b02 = cf * n1r3 - sf * ur3
            ss2 = a02 * a02 + a12 * a12
            if ss2 > tol2:
                a20 = cg * n1z + sg * uz
                # atan2(sin, cos) rather than acos: exact to round-off also near theta2 = 0.
                t2 = atan2(sqrt(ss2), a22)
                shoulder = []
                for g in g2s:
                    shoulder.append((g * t2, atan2(g * a12, g * a02), atan2(g * n2z, -g * a20)))
            else:
                shoulder = self._zyz_singular(
                    a22, 0, hint, self._R03_full(c1v, s1v, cb, sb, cp, sp, cg, sg)
                )
            b22 = sf * n1r3 + cf * ur3
            ss6 = b02 * b02 + n2r3 * n2r3
            if ss6 > tol2:
                b20 = sf * n1r1 + cf * ur1
                b21 = sf * n1r2 + cf * ur2
                t6 = atan2(sqrt(ss6), b22)
                wrist = []
                for g in g6s:
                    wrist.append((g * t6, atan2(g * n2r3, g * b02), atan2(g * b21, -g * b20)))
            else:
                wrist = self._zyz_singular(
                    b22,
                    4,
                    hint,
                    self._R47_full(c1v, s1v, cb, sb, cp, sp, c_4, s_4, cg, sg, Rb),
                )
            # GC4 = sign(wrap(q4 - sigma4 delta)) = sigma4 g4, or +1 when merged.
            G4 = s4 * g4 if open_elbow else 1
            for t2, t1, t3 in shoulder:
                q2 = s2 * t2
                for t6, t5, t7 in wrist:
                    q6 = s6 * t6
                    q = [sig[0] * t1, q2, sig[2] * t3, q4, sig[4] * t5, q6, sig[6] * t7]
                    if self._any_shift:
                        self._shift_into_limits(q)
                    out.append((q, (1 if q2 >= 0.0 else -1, G4, 1 if q6 >= 0.0 else -1)))
        return out

    def _shift_into_limits(self, q) -> None:
        for i in range(7):
            if self._needs_shift[i] and not self._lo[i] <= q[i] <= self._hi[i]:
                for k in (1.0, -1.0):
                    if self._lo[i] <= q[i] + k * TWO_PI <= self._hi[i]:
                        q[i] += k * TWO_PI
                        break

    def _zyz_singular(self, x22, first, hint, M):
        """ZYZ angles at the singularity (sin theta_b ~ 0), where only the sum
        (theta_b = 0) or the difference (theta_b = pi) is defined; theta_a comes from the
        hint (0 without one). One entry, flag +1, in canonical units."""
        ta = 0.0 if hint is None else self.sigma[first] * hint[first]
        if x22 > 0.0:
            tb = 0.0
            tc = math.atan2(M[1][0], M[0][0]) - ta
        else:
            tb = math.pi
            tc = ta - math.atan2(-M[1][0], -M[0][0])
        return [(tb, _wrap(ta), _wrap(tc))]

    def _R03_full(self, c1v, s1v, cb, sb, cp, sp, cg, sg):
        M = _rz(c1v, s1v) @ _ry(cb, sb) @ _rz(cp, sp) @ _ry(cg, -sg)
        return M.tolist()

    def _R47_full(self, c1v, s1v, cb, sb, cp, sp, c_4, s_4, cg, sg, Rb):
        R04 = (
            _rz(c1v, s1v)
            @ _ry(cb, sb)
            @ _rz(cp, sp)
            @ _ry(c_4 * cg + s_4 * sg, s_4 * cg - c_4 * sg)
        )
        R = np.array(Rb, float).reshape(3, 3)
        if not self._tool_identity_rotation:
            R = R @ self.R_7T.T
        return (R04.T @ R).tolist()

    # ------------------------------------------------------------------ batch IK

    def ik_batch(self, p_WT, R_WT, psi, branch=None) -> IkBatch:
        """Vectorised IK of N poses: p_WT (N, 3), R_WT (N, 3, 3), psi (N,).

        All eight branches (q of shape (N, 8, 7), ordered as BRANCHES), or one branch
        (N, 7). At a shoulder or wrist singularity theta1 (theta5) is set to 0; targets out
        of reach or with a singular reference give NaN and reachable = False.
        """
        p = np.asarray(p_WT, float)
        R = np.asarray(R_WT, float)
        psi = np.asarray(psi, float).reshape(-1)
        if (
            p.ndim != 2
            or p.shape[1] != 3
            or R.shape != (p.shape[0], 3, 3)
            or (psi.shape != (p.shape[0],))
        ):
            raise ValueError(
                f"ik_batch wants p_WT (N, 3), R_WT (N, 3, 3), psi (N,); got {p.shape}, "
                f"{R.shape}, {psi.shape}"
            )
        if not (np.isfinite(p).all() and np.isfinite(R).all() and np.isfinite(psi).all()):
            raise ValueError("ik_batch: p_WT, R_WT and psi must be finite")
        if not self._base_identity:
            p = (p - self.p_WB) @ self.R_WB
            R = np.einsum("ji,njk->nik", self.R_WB, R)
        R7 = R if self._tool_identity_rotation else R @ self.R_7T.T
        w = R @ np.asarray(self._w_T)
        x = p - w
        x[:, 2] -= self.d_bs
        L2 = np.einsum("ni,ni->n", x, x)
        L = np.sqrt(L2)
        c4 = (L2 - self.L_se**2 - self.L_ew**2) / (2.0 * self.L_se * self.L_ew)
        r = np.hypot(x[:, 0], x[:, 1])
        ok = (np.abs(c4) <= 1.0 + REACH_TOLERANCE) & (r > SINGULAR_REFERENCE_TOLERANCE * L)
        with np.errstate(invalid="ignore", divide="ignore"):
            c4 = np.clip(c4, -1.0, 1.0)
            rs = np.where(ok, r, 1.0)
            Ls = np.where(ok, L, 1.0)
            c1v, s1v = x[:, 0] / rs, x[:, 1] / rs
            cb, sb = x[:, 2] / Ls, r / Ls
            u = x / Ls[:, None]
            m1 = np.stack([cb * c1v, cb * s1v, -sb], axis=1)
            m2 = np.stack([-s1v, c1v, np.zeros_like(c1v)], axis=1)
            cp, sp = np.cos(psi)[:, None], np.sin(psi)[:, None]
            n1 = cp * m1 + sp * m2
            n2 = -sp * m1 + cp * m2
            # dots with the columns of R07: (N, 3) each: n1.r_j, u.r_j
            n1r = np.einsum("ni,nij->nj", n1, R7)
            ur = np.einsum("ni,nij->nj", u, R7)
            n2r3 = np.einsum("ni,ni->n", n2, R7[:, :, 2])
            sa = np.sqrt((1.0 - c4) * (1.0 + c4))
        sig = self.sigma
        if branch is None:
            wanted = BRANCHES
        else:
            wanted = (self._check_branch(branch),)
        q = np.empty((p.shape[0], len(wanted), 7))
        cache = {}
        for k, (G2, G4, G6) in enumerate(wanted):
            g2, g4, g6 = sig[1] * G2, sig[3] * G4, sig[5] * G6
            if g4 not in cache:
                c_4 = self._cos_delta * c4 - g4 * self._sin_delta * sa
                s_4 = self._sin_delta * c4 + g4 * self._cos_delta * sa
                vx = self.a_se - self.a_ew * c_4 + self.d_ew * s_4
                vz = self.d_se + self.a_ew * s_4 + self.d_ew * c_4
                cg, sg = vz / Ls, vx / Ls
                cf, sf = c_4 * cg + s_4 * sg, s_4 * cg - c_4 * sg
                a02 = -sg * n1[:, 0] + cg * u[:, 0]
                a12 = -sg * n1[:, 1] + cg * u[:, 1]
                a22 = -sg * n1[:, 2] + cg * u[:, 2]
                a20 = cg * n1[:, 2] + sg * u[:, 2]
                a21 = n2[:, 2]
                b02 = cf * n1r[:, 2] - sf * ur[:, 2]
                b12 = n2r3
                b22 = sf * n1r[:, 2] + cf * ur[:, 2]
                b20 = sf * n1r[:, 0] + cf * ur[:, 0]
                b21 = sf * n1r[:, 1] + cf * ur[:, 1]
                cache[g4] = (
                    np.arctan2(s_4, c_4),
                    _zyz_batch(a02, a12, a22, a20, a21),
                    _zyz_batch(b02, b12, b22, b20, b21),
                )  # each ZYZ entry: {+1: angles, -1: angles} for the middle-angle sign
            t4, shoulder, wrist = cache[g4]
            (t1, t2, t3), (t5, t6, t7) = shoulder[g2], wrist[g6]
            qk = q[:, k, :]
            qk[:, 0] = sig[0] * t1
            qk[:, 1] = sig[1] * t2
            qk[:, 2] = sig[2] * t3
            qk[:, 3] = sig[3] * t4
            qk[:, 4] = sig[4] * t5
            qk[:, 5] = sig[5] * t6
            qk[:, 6] = sig[6] * t7
        for i in range(7):
            if self._needs_shift[i]:
                qi = q[:, :, i]
                lo, hi = self._lo[i], self._hi[i]
                out = (qi < lo) | (qi > hi)
                up = out & (qi + TWO_PI >= lo) & (qi + TWO_PI <= hi)
                dn = out & ~up & (qi - TWO_PI >= lo) & (qi - TWO_PI <= hi)
                qi[up] += TWO_PI
                qi[dn] -= TWO_PI
        q[~ok] = np.nan
        redo = ok & np.isnan(q).any(axis=(1, 2))
        for n in np.flatnonzero(redo):  # shoulder or wrist singularity: exact scalar path
            Rb, pb = R[n].ravel().tolist(), p[n].tolist()  # R, p: base coordinates
            for k, flags in enumerate(wanted):
                q[n, k, :] = self._solve(Rb, pb, float(psi[n]), flags, None)[0][0]
        within = np.all((q >= self.q_lower) & (q <= self.q_upper), axis=2)
        if branch is not None:
            q, within = q[:, 0, :], within[:, 0]
        return IkBatch(q=q, reachable=ok, within_limits=within, branches=tuple(wanted))

    # ------------------------------------------------------------------ feasible psi

    def psi_coefficients(self, X_WT, branch):
        """Closed form of the joint angles in psi on one branch (kinematics.md section 3).

        Returns (theta4, As, Bs, Cs, Aw, Bw, Cw) with R03(psi) = As sin + Bs cos + Cs and
        R47(psi) = Aw sin + Bw cos + Cw (canonical units, base frame).
        """
        R, p = _as_rotation_and_position(X_WT)
        branch = self._check_branch(branch)
        if not self._base_identity:
            R = self.R_WB.T @ R
            p = self.R_WB.T @ (p - self.p_WB)
        R7 = R if self._tool_identity_rotation else R @ self.R_7T.T
        x = p - R @ np.asarray(self._w_T) - np.array([0.0, 0.0, self.d_bs])
        L = float(np.linalg.norm(x))
        c4 = (L * L - self.L_se**2 - self.L_ew**2) / (2.0 * self.L_se * self.L_ew)
        if abs(c4) > 1.0 + REACH_TOLERANCE:
            raise UnreachableError(f"the wrist point is {L:.9f} m from the shoulder")
        r = math.hypot(x[0], x[1])
        if r <= SINGULAR_REFERENCE_TOLERANCE * L:
            raise SingularReferenceError("the wrist is on the joint-1 axis")
        c4 = min(1.0, max(-1.0, c4))
        g4 = self.sigma[3] * branch[1]
        theta4 = self.delta + g4 * math.acos(c4)
        c_4, s_4 = math.cos(theta4), math.sin(theta4)
        vx = self.a_se - self.a_ew * c_4 + self.d_ew * s_4
        vz = self.d_se + self.a_ew * s_4 + self.d_ew * c_4
        gamma = math.atan2(vx, vz)
        Mref = _rz(x[0] / r, x[1] / r) @ _ry(x[2] / L, r / L)
        P = np.diag([1.0, 1.0, 0.0])
        K = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        Z = np.diag([0.0, 0.0, 1.0])
        Rg = _ry(math.cos(gamma), -math.sin(gamma))
        As, Bs, Cs = Mref @ K @ Rg, Mref @ P @ Rg, Mref @ Z @ Rg
        Rf = _ry(math.cos(theta4 - gamma), math.sin(theta4 - gamma))
        MtR = Mref.T @ R7
        Aw, Bw, Cw = -Rf.T @ K @ MtR, Rf.T @ P @ MtR, Rf.T @ Z @ MtR
        return theta4, As, Bs, Cs, Aw, Bw, Cw

    def joint_angles_along_psi(self, X_WT, branch, psi) -> np.ndarray:
        """Joint angles (user units, shifted into limits where a 2 pi shift helps) on one
        branch at many arm angles psi (M,), shape (M, 7); vectorised, no singular fix-up."""
        coeffs = self.psi_coefficients(X_WT, branch)
        return self._angles_from_coefficients(coeffs, self._check_branch(branch), psi)

    def _angles_from_coefficients(self, coeffs, branch, psi) -> np.ndarray:
        theta4, As, Bs, Cs, Aw, Bw, Cw = coeffs
        psi = np.asarray(psi, float).reshape(-1)
        s, c = np.sin(psi)[:, None, None], np.cos(psi)[:, None, None]
        R03 = As * s + Bs * c + Cs
        R47 = Aw * s + Bw * c + Cw
        sig = self.sigma
        g2, g6 = sig[1] * branch[0], sig[5] * branch[2]
        th = np.empty((psi.size, 7))
        th[:, 0] = np.arctan2(g2 * R03[:, 1, 2], g2 * R03[:, 0, 2])
        th[:, 1] = g2 * np.arccos(np.clip(R03[:, 2, 2], -1.0, 1.0))
        th[:, 2] = np.arctan2(g2 * R03[:, 2, 1], -g2 * R03[:, 2, 0])
        th[:, 3] = _wrap(theta4)
        th[:, 4] = np.arctan2(g6 * R47[:, 1, 2], g6 * R47[:, 0, 2])
        th[:, 5] = g6 * np.arccos(np.clip(R47[:, 2, 2], -1.0, 1.0))
        th[:, 6] = np.arctan2(g6 * R47[:, 2, 1], -g6 * R47[:, 2, 0])
        q = th * np.asarray(sig, float)
        for i in range(7):
            if self._needs_shift[i]:
                qi = q[:, i]
                lo, hi = self._lo[i], self._hi[i]
                up = (qi < lo) & (qi + TWO_PI <= hi)
                dn = (qi > hi) & (qi - TWO_PI >= lo)
                qi[up] += TWO_PI
                qi[dn] -= TWO_PI
        return q

    def feasible_arm_angles(
        self, X_WT, branch, q_lower=None, q_upper=None
    ) -> list[tuple[float, float]]:
        """Intervals of psi where the IK on `branch` is within the joint limits.

        Exact root finding plus midpoint classification (kinematics.md section 5). Intervals
        are split at singular arm angles (where a tangent-type joint jumps), so a
        continuous psi motion inside one interval keeps every joint continuous. An interval
        that crosses the +-pi seam is returned as (lo, hi) with hi > pi. Tighter limits
        (for singularity margins) may be passed as q_lower / q_upper.
        An unreachable target or a singular reference gives [].
        """
        branch = self._check_branch(branch)
        lo = self.q_lower if q_lower is None else self._vec7(q_lower, 0.0, "q_lower")
        hi = self.q_upper if q_upper is None else self._vec7(q_upper, 0.0, "q_upper")
        try:
            coeffs = self.psi_coefficients(X_WT, branch)
        except IkError:
            return []
        theta4, As, Bs, Cs, Aw, Bw, Cw = coeffs
        sig = self.sigma
        q4 = sig[3] * _wrap(theta4)
        if not self._in_range(q4, lo[3], hi[3]):
            return []
        g = {0: sig[1] * branch[0], 4: sig[5] * branch[2]}

        # Tangent-type joints: (joint index, N coefficient triple, D coefficient triple).
        def triple(A, B, C, i, j, scale):
            return np.array([A[i, j], B[i, j], C[i, j]]) * scale

        tangent = [
            (0, triple(As, Bs, Cs, 1, 2, g[0]), triple(As, Bs, Cs, 0, 2, g[0])),
            (2, triple(As, Bs, Cs, 2, 1, g[0]), triple(As, Bs, Cs, 2, 0, -g[0])),
            (4, triple(Aw, Bw, Cw, 1, 2, g[4]), triple(Aw, Bw, Cw, 0, 2, g[4])),
            (6, triple(Aw, Bw, Cw, 2, 1, g[4]), triple(Aw, Bw, Cw, 2, 0, -g[4])),
        ]
        cosine = [(1, triple(As, Bs, Cs, 2, 2, 1.0)), (5, triple(Aw, Bw, Cw, 2, 2, 1.0))]
        cand = [-math.pi, math.pi]
        for i, N, D in tangent:
            for lim in (lo[i], hi[i]):
                L = sig[i] * lim  # canonical limit
                cand += _trig_roots(*(N * math.cos(L) - D * math.sin(L)))
        for i, m in cosine:
            for lim in (lo[i], hi[i]):
                cand += _trig_roots(m[0], m[1], m[2] - math.cos(lim))
        breaks = []
        for _, m in cosine:
            breaks += _trig_roots(m[0], m[1], m[2] - 1.0)
            breaks += _trig_roots(m[0], m[1], m[2] + 1.0)
        pts = np.unique(np.clip(np.array(cand + breaks), -math.pi, math.pi))
        if pts.size < 2:
            return []
        mids = 0.5 * (pts[:-1] + pts[1:])
        q = self._angles_from_coefficients(coeffs, branch, mids)
        keep = np.all((q >= lo - 1e-12) & (q <= hi + 1e-12), axis=1)
        keep &= (pts[1:] - pts[:-1]) > 0.0
        break_set = np.array(sorted(breaks)) if breaks else np.zeros(0)

        def is_break(x):
            return break_set.size > 0 and np.min(np.abs(break_set - x)) < 1e-12

        intervals: list[list[float]] = []
        for k in range(mids.size):
            if not keep[k]:
                continue
            a, b = float(pts[k]), float(pts[k + 1])
            if intervals and intervals[-1][1] == a and not is_break(a):
                intervals[-1][1] = b
            else:
                intervals.append([a, b])
        if (
            len(intervals) >= 2
            and intervals[0][0] == -math.pi
            and intervals[-1][1] == math.pi
            and not is_break(math.pi)
            and not is_break(-math.pi)
        ):
            first = intervals.pop(0)
            intervals[-1][1] = first[1] + TWO_PI
        return [(a, b) for a, b in intervals]

    @staticmethod
    def _in_range(x, lo, hi) -> bool:
        return any(lo <= x + k * TWO_PI <= hi for k in (0.0, 1.0, -1.0))


def _trig_roots(a: float, b: float, c: float) -> list[float]:
    """Roots in (-pi, pi] of a sin(psi) + b cos(psi) + c = 0."""
    rho = math.hypot(a, b)
    if rho < 1e-15 or abs(c) > rho:
        return []
    base = math.atan2(a, b)
    d = math.acos(max(-1.0, min(1.0, -c / rho)))
    return [_wrap(base + d), _wrap(base - d)]


def _zyz_batch(x02, x12, x22, x20, x21):
    """Vectorised ZYZ extraction, both signs of the middle angle: {+1: (a, b, c), -1: ...}.

    Rows at the singularity (sin theta_b ~ 0) come out NaN; ik_batch redoes them with the
    scalar solver, which resolves them exactly.
    """
    s2 = x02 * x02 + x12 * x12
    tb = np.arctan2(np.sqrt(s2), x22)
    ta = np.arctan2(x12, x02)
    tc = np.arctan2(x21, -x20)
    sing = s2 <= SINGULAR_JOINT_TOLERANCE**2
    if np.any(sing):
        ta = np.where(sing, np.nan, ta)
    # The other sign: (theta_a + pi, -theta_b, theta_c + pi), wrapped into (-pi, pi].
    ta2 = np.where(ta > 0.0, ta - np.pi, ta + np.pi)
    tc2 = np.where(tc > 0.0, tc - np.pi, tc + np.pi)
    return {1: (ta, tb, tc), -1: (ta2, -tb, tc2)}


def _rz(c: float, s: float) -> np.ndarray:
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(c: float, s: float) -> np.ndarray:
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
