"""Discrete dynamics on Pinocchio, with a world-frame point force, and its exact Jacobians (eq. 1).

State and control (SPEC section 2)::

    x = [q, v]            (nx = 2 nv)     [rad, rad/s]
    u = [tau, F]          (nu = nv + 2)   [N m, N]      F = (Fx, Fz), world frame

The force ``F`` acts at every point of ``Plant.force_points`` with that point's sign: the human alone
has one point (its hand, +1); the coupled human-robot plant has two, the human's hand (+1) and the
robot's end-effector (-1), so the two agents feel equal and opposite forces.

Continuous dynamics, Pinocchio's ABA with the force as an external wrench and passive joint damping::

    a = ABA(q, v, tau - b v, fext(q, F)) = M^-1 (tau - b v + J^T F - nle)

Integrator, semi-implicit (symplectic) Euler with step ``dt``::

    v+ = v + dt a(q, v, u)
    q+ = q + dt v+

Jacobians (eq. 1), ``A = df/dx`` (nx, nx) and ``B = df/du`` (nx, nu), from Pinocchio's analytical ABA
derivatives. Pinocchio holds ``fext`` constant in the joint's LOCAL frame; a force constant in the WORLD
frame rotates in the local frame as q moves, which adds ``M^-1 J_i^T d(f_local)/dq`` to ``da/dq``
(SPEC section 7). That term is added exactly here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
PLANAR_ROWS = [0, 2]  # x and z of a 3-vector or of a Jacobian's linear rows


@dataclass(frozen=True, eq=False)
class Plant:
    """A Pinocchio model driven by joint torques and one planar world-frame force.

    Attributes
    ----------
    model : pin.Model, revolute joints only (nq = nv)
    force_points : tuple of (frame_id, sign); the force ``sign * F`` acts at each frame's origin
    damping : (nv,) passive viscous joint damping [N m s / rad]
    dt : float integration step [s]
    """

    model: pin.Model
    force_points: tuple[tuple[int, float], ...]
    damping: np.ndarray
    dt: float

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def nx(self) -> int:
        return 2 * self.model.nv

    @property
    def nu(self) -> int:
        return self.model.nv + 2

    def create_data(self) -> pin.Data:
        return self.model.createData()


def _world_force(F: np.ndarray) -> np.ndarray:
    return np.array([F[0], 0.0, F[1]])


def external_forces(plant: Plant, data: pin.Data, F: np.ndarray) -> pin.StdVec_Force:
    """Per-joint LOCAL wrenches of the world force ``F`` (2,) [N]; needs ``data.oMi`` at the current q."""
    model = plant.model
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    for frame_id, sign in plant.force_points:
        frame = model.frames[frame_id]
        R = data.oMi[frame.parentJoint].rotation
        f_local = R.T @ (sign * _world_force(F))
        r = frame.placement.translation
        fext[frame.parentJoint] += pin.Force(f_local, np.cross(r, f_local))
    return fext


def acceleration(plant: Plant, data: pin.Data, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Joint accelerations a (nv,) [rad/s^2] under torques ``u[:nv]`` and the force ``u[nv:]``."""
    nv = plant.nv
    pin.forwardKinematics(plant.model, data, q)
    fext = external_forces(plant, data, u[nv:])
    return pin.aba(plant.model, data, q, v, u[:nv] - plant.damping * v, fext)


def step(plant: Plant, data: pin.Data, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One semi-implicit Euler step ``x+ = f(x, u)``; x (nx,), u (nu,) -> (nx,)."""
    nv = plant.nv
    q, v = x[:nv], x[nv:]
    v_next = v + plant.dt * acceleration(plant, data, q, v, u)
    return np.concatenate([q + plant.dt * v_next, v_next])


def rollout(plant: Plant, data: pin.Data, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
    """States X (T+1, nx) from x0 (nx,) under controls U (T, nu)."""
    X = np.empty((U.shape[0] + 1, plant.nx))
    X[0] = x0
    for t, u in enumerate(U):
        X[t + 1] = step(plant, data, X[t], u)
    return X


def acceleration_derivatives(plant: Plant, data: pin.Data, q, v, u):
    """a (nv,), da/dq (nv, nv), da/dv (nv, nv), da/du (nv, nu) at (q, v, u), force term exact."""
    model, nv = plant.model, plant.nv
    F = u[nv:]
    pin.forwardKinematics(model, data, q)
    fext = external_forces(plant, data, F)
    pin.computeABADerivatives(model, data, q, v, u[:nv] - plant.damping * v, fext)
    a = data.ddq.copy()
    Minv = data.Minv.copy()
    da_dq = data.ddq_dq.copy()
    da_dv = data.ddq_dv - Minv * plant.damping[None, :]  # tau_eff = tau - b v
    da_du = np.empty((nv, plant.nu))
    da_du[:, :nv] = Minv
    JF = np.zeros((2, nv))
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    for frame_id, sign in plant.force_points:
        joint = model.frames[frame_id].parentJoint
        # the missing world-frame term: d f_local/dq_k = R^T (F x w_k) for every joint k supporting it
        R = data.oMi[joint].rotation
        r = model.frames[frame_id].placement.translation
        omega = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.WORLD)[3:]  # (3, nv)
        dlin = R.T @ np.cross(sign * _world_force(F), omega.T).T  # (3, nv)
        dwrench = np.vstack([dlin, np.cross(r, dlin.T).T])  # (6, nv)
        J_local = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL)
        da_dq += Minv @ (J_local.T @ dwrench)
        J = pin.getFrameJacobian(model, data, frame_id, WORLD_ALIGNED)
        JF += sign * J[PLANAR_ROWS]
    da_du[:, nv:] = Minv @ JF.T
    return a, da_dq, da_dv, da_du


def step_derivatives(plant: Plant, data: pin.Data, x: np.ndarray, u: np.ndarray):
    """``x+ = f(x, u)`` and its exact Jacobians A (nx, nx), B (nx, nu) (eq. 1)."""
    nv, dt = plant.nv, plant.dt
    q, v = x[:nv], x[nv:]
    a, a_q, a_v, a_u = acceleration_derivatives(plant, data, q, v, u)
    v_next = v + dt * a
    x_next = np.concatenate([q + dt * v_next, v_next])
    I = np.eye(nv)
    A = np.block([[I + dt * dt * a_q, dt * I + dt * dt * a_v], [dt * a_q, I + dt * a_v]])
    B = np.vstack([dt * dt * a_u, dt * a_u])
    return x_next, A, B


def trajectory_derivatives(plant: Plant, data: pin.Data, X: np.ndarray, U: np.ndarray):
    """Jacobians along a trajectory: A (T, nx, nx), B (T, nx, nu) at (X[t], U[t])."""
    T, nv, dt = U.shape[0], plant.nv, plant.dt
    a_q = np.empty((T, nv, nv))
    a_v = np.empty((T, nv, nv))
    a_u = np.empty((T, nv, plant.nu))
    for t in range(T):
        _, a_q[t], a_v[t], a_u[t] = acceleration_derivatives(plant, data, X[t, :nv], X[t, nv:], U[t])
    I = np.eye(nv)
    A = np.empty((T, 2 * nv, 2 * nv))
    A[:, :nv, :nv] = I + dt * dt * a_q
    A[:, :nv, nv:] = dt * I + dt * dt * a_v
    A[:, nv:, :nv] = dt * a_q
    A[:, nv:, nv:] = I + dt * a_v
    B = np.concatenate([dt * dt * a_u, dt * a_u], axis=1)
    return A, B


# --- kinematics: Pinocchio's own functions -------------------------------------------------------


def frame_position(plant: Plant, data: pin.Data, q: np.ndarray, frame_id: int) -> np.ndarray:
    """World (x, z) position (2,) [m] of a frame."""
    pin.framesForwardKinematics(plant.model, data, q)
    return data.oMf[frame_id].translation[PLANAR_ROWS].copy()


def frame_jacobian(plant: Plant, data: pin.Data, q: np.ndarray, frame_id: int) -> np.ndarray:
    """World-aligned (x, z) Jacobian (2, nv) [m/rad] of a frame's origin."""
    J = pin.computeFrameJacobian(plant.model, data, q, frame_id, WORLD_ALIGNED)
    return J[PLANAR_ROWS].copy()


def center_of_mass(model: pin.Model, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whole-body CoM (x, z) (2,) [m] and its Jacobian (2, nv), the fixed root link included.

    ``pin.centerOfMass`` / ``pin.jacobianCenterOfMass`` cover the moving bodies; the root link's
    inertia (attached to the universe, ``model.inertias[0]``) is fixed and joins as a constant mass.
    """
    c = pin.centerOfMass(model, data, q)
    Jc = pin.jacobianCenterOfMass(model, data, q)
    m_moving = data.mass[0]
    root = model.inertias[0]
    total = m_moving + root.mass
    com = (m_moving * c + root.mass * root.lever) / total
    return com[PLANAR_ROWS].copy(), (m_moving / total) * Jc[PLANAR_ROWS]
