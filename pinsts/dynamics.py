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
    def signs(self) -> np.ndarray:
        """(n_points,) sign of the force at each point."""
        return np.array([sign for _, sign in self.force_points])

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


def force_jacobians(plant: Plant, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """World-aligned 6D Jacobians of the force points (n_points, 6, nv), without their signs.

    Row blocks: linear (x, y, z) then angular. Runs Pinocchio's kinematics at ``q``.
    """
    model = plant.model
    pin.computeJointJacobians(model, data, q)
    return np.array([pin.getFrameJacobian(model, data, f, WORLD_ALIGNED) for f, _ in plant.force_points])


def effective_torque(plant: Plant, q, v, u, J: np.ndarray) -> np.ndarray:
    """tau - b v + sum_i sign_i J_i^T F (nv,) [N m]: torques, damping and the force's generalised torque."""
    nv = plant.nv
    return u[:nv] - plant.damping * v + np.einsum("p,pcj,c->j", plant.signs, J[:, PLANAR_ROWS], u[nv:])


def acceleration(plant: Plant, data: pin.Data, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Joint accelerations a (nv,) [rad/s^2] under torques ``u[:nv]`` and the world force ``u[nv:]``.

    The force enters as its generalised torque J^T F, which is what ``pin.aba`` does with the same
    force given as an external wrench in the joint's local frame (``external_forces``; see the tests).
    """
    J = force_jacobians(plant, data, q)
    return pin.aba(plant.model, data, q, v, effective_torque(plant, q, v, u, J))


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


def force_torque_derivative(J: np.ndarray, F: np.ndarray) -> np.ndarray:
    """d(sum_p J_p^T F_p)/dq (..., nv, nv) for world-constant forces F (..., P, 2) at points of world-aligned
    Jacobians J (..., P, 6, nv).

    For revolute joints j <= k on the point's support chain (j an ancestor of k, as Pinocchio orders
    them), dJ_k/dq_j = w_j x J_k and dJ_j/dq_k = w_j x J_k: the kinematic Hessian, with J_k the linear
    and w_k the angular column k of the world-aligned frame Jacobian. So with C[j, k] = (F x w_j) . J_k,
    d tau_k / dq_j = C[min(j,k), max(j,k)]. This is the term Pinocchio's ``ddq_dq`` cannot know of.
    """
    f = np.zeros(F.shape[:-1] + (3,))
    f[..., 0], f[..., 2] = F[..., 0], F[..., 1]
    lin, omega = J[..., :3, :], J[..., 3:, :]
    fxw = np.cross(f[..., None, :], np.swapaxes(omega, -1, -2))  # (..., P, nv, 3)
    C = np.einsum("...pjc,...pck->...jk", fxw, lin)
    return np.swapaxes(np.triu(C), -1, -2) + np.triu(C, 1)


def trajectory_derivatives(plant: Plant, data: pin.Data, X: np.ndarray, U: np.ndarray):
    """Exact Jacobians of ``f`` along a trajectory: A (T, nx, nx), B (T, nx, nu) at (X[t], U[t]) (eq. 1).

    Per step, Pinocchio's kinematics and analytical ABA derivatives at the effective torque; then, for
    all steps at once, the world-force term, the damping and the integrator's chain rule.
    """
    T, nv, dt, model = U.shape[0], plant.nv, plant.dt, plant.model
    P = len(plant.force_points)
    a_q = np.empty((T, nv, nv))
    a_v = np.empty((T, nv, nv))
    Minv = np.empty((T, nv, nv))
    J = np.empty((T, P, 6, nv))
    for t in range(T):
        q, v = X[t, :nv], X[t, nv:]
        J[t] = force_jacobians(plant, data, q)
        pin.computeABADerivatives(model, data, q, v, effective_torque(plant, q, v, U[t], J[t]))
        a_q[t] = data.ddq_dq
        a_v[t] = data.ddq_dv
        Minv[t] = data.Minv
    signs = plant.signs
    a_q += Minv @ force_torque_derivative(J, signs[:, None] * U[:, None, nv:])
    a_v -= Minv * plant.damping  # tau_eff = tau - b v
    a_u = np.concatenate([Minv, Minv @ np.einsum("p,tpcj->tjc", signs, J[:, :, PLANAR_ROWS])], axis=2)
    I = np.eye(nv)
    A = np.empty((T, 2 * nv, 2 * nv))
    A[:, :nv, :nv] = I + dt * dt * a_q
    A[:, :nv, nv:] = dt * I + dt * dt * a_v
    A[:, nv:, :nv] = dt * a_q
    A[:, nv:, nv:] = I + dt * a_v
    B = np.concatenate([dt * dt * a_u, dt * a_u], axis=1)
    return A, B


def step_derivatives(plant: Plant, data: pin.Data, x: np.ndarray, u: np.ndarray):
    """``x+ = f(x, u)`` and its exact Jacobians A (nx, nx), B (nx, nu) (eq. 1)."""
    A, B = trajectory_derivatives(plant, data, x[None], u[None])
    return step(plant, data, x, u), A[0], B[0]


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
