"""Control laws: the torques a problem's controller adds to the primitives' open-loop part.

The controls of an OCP are ``u_t = u0_t + E Phi_t w`` (the open-loop part decided by the weights w,
``ilqr.OCP.weights_to_controls``) plus the law's bias on the joint torques (eq. 10, with a bias)::

    tau_t += Kg g(q_t)                                   gravity feed-forward (``gravity``, a mask)
           - sign J_c(q_t)^T F_t                         force compensation (``compensate``)
           + m J_f^T (Kp (p_target - p_f) + Kd (pdot_target - pdot_f))   Cartesian spring-damper
                                                                          (``tracking``)

With no bias (``ControlLaw()``) this is the paper's ``u = Psi w``. The human's law holds its posture
against gravity (``tasks.human``); the robot's compensates its gravity and the interaction force it
feels at its end-effector and holds that end-effector on the human's hand (``tasks.robot``). A
Crocoddyl user would find this in an actuation model; the solver sees only ``rollout`` and
``jacobians``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .dynamics import Plant, force_torque_derivative, point_velocity_derivative
from .kinematics import PLANAR, WORLD, Kinematics


@dataclass(frozen=True, eq=False)
class Tracking:
    """A Cartesian spring-damper that keeps a follower frame on a target frame of the same plant.

    Attributes
    ----------
    follower, target : frame ids (the robot's end-effector, the human's hand)
    Kp : stiffness [N/m];  Kd : damping [N s/m]
    mask : (nv,) 1 on the joints that apply it (the robot's), 0 elsewhere
    """

    follower: int
    target: int
    Kp: float
    Kd: float
    mask: np.ndarray


@dataclass(frozen=True, eq=False)
class ControlLaw:
    """The bias of a problem's controls (module docstring).

    Attributes
    ----------
    gravity : (nv,) 1 where the law adds g(q) to the joint torque, or None
    compensate : index into ``plant.force_points`` whose force the joint torques cancel, or None
    tracking : a ``Tracking`` spring-damper, or None
    """

    gravity: np.ndarray | None = None
    compensate: int | None = None
    tracking: Tracking | None = None

    @property
    def biased(self) -> bool:
        return self.gravity is not None or self.compensate is not None or self.tracking is not None

    def frames(self, plant: Plant) -> tuple[int, ...]:
        """The frames whose kinematics ``jacobians`` reads."""
        frames = () if self.compensate is None else (plant.force_points[self.compensate][0],)
        if self.tracking is not None:
            frames += (self.tracking.follower, self.tracking.target)
        return frames

    # --- the law at one step (the rollout) -----------------------------------------------------------
    def apply(self, plant: Plant, data: pin.Data, x: np.ndarray, u: np.ndarray) -> None:
        """Add the law's torques at state x (nx,) to the controls u (nu,) in place (u's force part is
        the force that the compensation cancels)."""
        nv = plant.nv
        q = x[:nv]
        if self.gravity is not None:
            u[:nv] += self.gravity * pin.computeGeneralizedGravity(plant.model, data, q)
        if self.compensate is not None:
            u[:nv] -= self._compensation_jacobian(plant, data, q).T @ u[nv:]
        if self.tracking is not None:
            u[:nv] += self._tracking_torque(plant, data, x)

    def _tracking_torque(self, plant: Plant, data: pin.Data, x: np.ndarray) -> np.ndarray:
        """The spring-damper's torque (nv,) at state x."""
        model, tr = plant.model, self.tracking
        nv = model.nv
        v = x[nv:]
        pin.computeJointJacobians(model, data, x[:nv])
        pin.updateFramePlacements(model, data)
        Jf = pin.getFrameJacobian(model, data, tr.follower, WORLD)[PLANAR]
        Jt = pin.getFrameJacobian(model, data, tr.target, WORLD)[PLANAR]
        gap = data.oMf[tr.target].translation[PLANAR] - data.oMf[tr.follower].translation[PLANAR]
        return tr.mask * (Jf.T @ (tr.Kp * gap + tr.Kd * (Jt @ v - Jf @ v)))

    def _compensation_jacobian(self, plant: Plant, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """sign * (x, z) rows of the compensated force point's world-aligned Jacobian (2, nv)."""
        frame, sign = plant.force_points[self.compensate]
        J = pin.computeFrameJacobian(plant.model, data, q, frame, WORLD)
        return sign * J[PLANAR]

    # --- its Jacobians along a trajectory (the linearisation) ------------------------------------------
    def jacobians(self, plant: Plant, data: pin.Data, X: np.ndarray, U: np.ndarray, kin: Kinematics):
        """How the bias moves the torques, for all T steps at once: Kx (T, nv, nx) = dtau/dx and
        KF (T, nv, 2) = dtau/dF (through the force compensation); zeros without a bias. ``kin`` holds
        ``frames(plant)`` along X. The Python path's, the reference (``backend.compiled`` has its twin)."""
        model, nv, T = plant.model, plant.nv, U.shape[0]
        Kx = np.zeros((T, nv, plant.nx))
        KF = np.zeros((T, nv, 2))
        if self.gravity is not None:
            for t in range(T):
                Kx[t, :, :nv] = self.gravity[:, None] * pin.computeGeneralizedGravityDerivatives(
                    model, data, X[t, :nv]
                )
        F = U[:, nv:]
        if self.compensate is not None:  # -sign J_c(q)^T F
            frame, sign = plant.force_points[self.compensate]
            Jc = kin.J[frame][:T]
            Kx[:, :, :nv] -= force_torque_derivative(Jc[:, None], sign * F[:, None])
            KF -= sign * np.swapaxes(Jc[:, PLANAR], 1, 2)
        if self.tracking is not None:  # J_f^T (Kp gap + Kd gap_dot), masked
            self._tracking_jacobians(kin, X[:T, nv:], Kx, nv)
        return Kx, KF

    def _tracking_jacobians(self, kin: Kinematics, V: np.ndarray, Kx: np.ndarray, nv: int) -> None:
        """Add the spring-damper's dtau/dx to Kx (T, nv, nx) in place; V (T, nv) the joint speeds."""
        tr, T = self.tracking, V.shape[0]
        Jf6, Jt6 = kin.J[tr.follower][:T], kin.J[tr.target][:T]
        Pf, Pt = kin.P[tr.follower][:T, PLANAR], kin.P[tr.target][:T, PLANAR]
        Jf, Jt = Jf6[:, PLANAR], Jt6[:, PLANAR]
        force = tr.Kp * (Pt - Pf) + tr.Kd * np.einsum("tcj,tj->tc", Jt - Jf, V)
        dvf = point_velocity_derivative(Jf6, V)[:, PLANAR]
        dvt = point_velocity_derivative(Jt6, V)[:, PLANAR]
        JfT = np.swapaxes(Jf, 1, 2)
        dtau_dq = force_torque_derivative(Jf6[:, None], force[:, None]) + JfT @ (
            tr.Kp * (Jt - Jf) + tr.Kd * (dvt - dvf)
        )
        dtau_dv = JfT @ (tr.Kd * (Jt - Jf))
        Kx[:, :, :nv] += tr.mask[:, None] * dtau_dq
        Kx[:, :, nv:] += tr.mask[:, None] * dtau_dv


def rollout(plant: Plant, law: ControlLaw, data: pin.Data, x0: np.ndarray, U: np.ndarray):
    """States X (T+1, nx) and applied controls (T, nu) of the closed loop: the law's torques added to
    the open-loop controls U (T, nu) step by step (U is not changed). The Python loop, the reference
    (``backend.compiled`` has its twin)."""
    U = U.copy()
    X = np.empty((U.shape[0] + 1, plant.nx))
    X[0] = x0
    for t in range(U.shape[0]):
        if law.biased:
            law.apply(plant, data, X[t], U[t])
        X[t + 1] = plant.step(data, X[t], U[t])
    return X, U
