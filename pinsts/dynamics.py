"""Discrete dynamics on Pinocchio, with a world-frame point force, and its exact Jacobians (eq. 1).

State and control (docs/design.md, Conventions)::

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
(docs/design.md, Pitfalls). That term is added exactly here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np
import pinocchio as pin

from .kinematics import PLANAR, WORLD, Kinematics, Workspace


@dataclass(frozen=True)
class Layout:
    """Named slices of a plant's state ``x = [q_H, q_R, v_H, v_R]`` [rad, rad/s] and controls
    ``u = [tau_H, tau_R, F]`` [N m, N]; the robot's are empty for one agent, whose ``x = [q, v]`` and
    ``u = [tau, F]``."""

    human_q: slice
    robot_q: slice
    human_v: slice
    robot_v: slice
    human_tau: slice
    robot_tau: slice
    force: slice  # F = (Fx, Fz) [N], world frame, on the human's hand


def layout(nv: int, nh: int) -> Layout:
    """The layout of a plant of ``nv`` joints, the human's ``nh`` first."""
    return Layout(
        human_q=slice(0, nh),
        robot_q=slice(nh, nv),
        human_v=slice(nv, nv + nh),
        robot_v=slice(nv + nh, 2 * nv),
        human_tau=slice(0, nh),
        robot_tau=slice(nh, nv),
        force=slice(nv, nv + 2),
    )


@dataclass(frozen=True, eq=False)
class Plant:
    """A Pinocchio model driven by joint torques and one planar world-frame force.

    Attributes
    ----------
    model : pin.Model, revolute joints only (nq = nv)
    force_points : tuple of (frame_id, sign); the force ``sign * F`` acts at each frame's origin
    dt : float integration step [s]
    human_nv : joints of the human, first in q, when the model holds both agents (the coupled plant,
        ``models.coupled_plant``); None: one agent, all ``nv`` joints (the human alone)
    damping : (nv,) passive viscous joint damping [N m s / rad], read from ``model.damping`` (the
        URDF's ``<dynamics damping>``): the model is the one place it is set
    layout : the named slices of x and u (``Layout``)
    """

    model: pin.Model
    force_points: tuple[tuple[int, float], ...]
    dt: float
    human_nv: int | None = None

    @cached_property
    def damping(self) -> np.ndarray:
        return np.array(self.model.damping, dtype=float)

    @cached_property
    def layout(self) -> Layout:
        return layout(self.nv, self.nv if self.human_nv is None else self.human_nv)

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

    def step(self, data: pin.Data, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``x+ = f(x, u)`` (``step``): x (nx,), u (nu,) -> (nx,)."""
        return step(self, data, x, u)

    def derivatives(self, data: pin.Data, X: np.ndarray, U: np.ndarray, kin: Kinematics | None = None):
        """A (T, nx, nx), B (T, nx, nu) along a trajectory (``trajectory_derivatives``, eq. 1)."""
        return trajectory_derivatives(self, data, X, U, kin)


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


def _frame_jacobians_into(plant: Plant, data: pin.Data, q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Fill ``out`` (n_points, 6, nv) with the world-aligned Jacobians of the force points at ``q``."""
    model = plant.model
    pin.computeJointJacobians(model, data, q)
    for i, (frame_id, _) in enumerate(plant.force_points):
        out[i] = pin.getFrameJacobian(model, data, frame_id, WORLD)
    return out


def force_jacobians(plant: Plant, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """World-aligned 6D Jacobians of the force points (n_points, 6, nv), without their signs.

    Row blocks: linear (x, y, z) then angular. Runs Pinocchio's kinematics at ``q``.
    """
    J = np.empty((len(plant.force_points), 6, plant.nv))
    return _frame_jacobians_into(plant, data, q, J)


def effective_torque(plant: Plant, q, v, u, J: np.ndarray) -> np.ndarray:
    """tau - b v + sum_i sign_i J_i^T F (nv,) [N m]: torques, damping and the force's generalised torque."""
    nv = plant.nv
    F = u[nv:]
    tau = u[:nv] - plant.damping * v
    for i, (_, sign) in enumerate(plant.force_points):
        tau += (sign * F) @ J[i, PLANAR]  # J_i^T F, the (x, z) rows of the linear Jacobian
    return tau


def acceleration(plant: Plant, data: pin.Data, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Joint accelerations a (nv,) [rad/s^2] under torques ``u[:nv]`` and the world force ``u[nv:]``.

    The force enters as its generalised torque J^T F, which is what ``pin.aba`` does with the same
    force given as an external wrench in the joint's local frame (``external_forces``; see the tests).
    """
    J = force_jacobians(plant, data, q)
    return pin.aba(plant.model, data, q, v, effective_torque(plant, q, v, u, J))


def _step_into(plant: Plant, data: pin.Data, x: np.ndarray, u: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Semi-implicit Euler step written into ``out`` (nx,): v+ = v + dt a, then q+ = q + dt v+."""
    nv, dt = plant.nv, plant.dt
    q, v = x[:nv], x[nv:]
    out[nv:] = v + dt * acceleration(plant, data, q, v, u)
    out[:nv] = q + dt * out[nv:]
    return out


def step(plant: Plant, data: pin.Data, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One semi-implicit Euler step ``x+ = f(x, u)``; x (nx,), u (nu,) -> (nx,)."""
    return _step_into(plant, data, x, u, np.empty(plant.nx))


def rollout(plant: Plant, data: pin.Data, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
    """States X (T+1, nx) from x0 (nx,) under controls U (T, nu)."""
    X = np.empty((U.shape[0] + 1, plant.nx))
    X[0] = x0
    for t, u in enumerate(U):
        _step_into(plant, data, X[t], u, X[t + 1])
    return X


@cache
def _upper_index(nv: int) -> tuple[np.ndarray, np.ndarray]:
    """Index grids (min(j, k), max(j, k)) (nv, nv): ``C[..., lo, hi]`` mirrors C's upper triangle."""
    j, k = np.indices((nv, nv))
    return np.minimum(j, k), np.maximum(j, k)


def force_torque_derivative(J: np.ndarray, F: np.ndarray) -> np.ndarray:
    """d(sum_p J_p^T F_p)/dq (..., nv, nv) for world-constant forces F (..., P, 2) at points of world-aligned
    Jacobians J (..., P, 6, nv).

    For revolute joints j <= k on the point's support chain (j an ancestor of k, as Pinocchio orders
    them), dJ_k/dq_j = w_j x J_k and dJ_j/dq_k = w_j x J_k: the kinematic Hessian, with J_k the linear
    and w_k the angular column k of the world-aligned frame Jacobian. So with C[j, k] = (F x w_j) . J_k,
    d tau_k / dq_j = C[min(j,k), max(j,k)]. This is the term Pinocchio's ``ddq_dq`` cannot know of.
    """
    skew = np.zeros(F.shape[:-1] + (3, 3))  # [f]x, so that [f]x w = f x w, with f = (Fx, 0, Fz)
    skew[..., 1, 0] = F[..., 1]
    skew[..., 0, 1] = -F[..., 1]
    skew[..., 2, 1] = F[..., 0]
    skew[..., 1, 2] = -F[..., 0]
    lin, omega = J[..., :3, :], J[..., 3:, :]
    fxw = skew @ omega  # (..., P, 3, nv), column j: F x w_j
    C = (np.swapaxes(fxw, -1, -2) @ lin).sum(axis=-3)  # C[j, k] = (F x w_j) . J_k, summed over the points
    lo, hi = _upper_index(J.shape[-1])
    return C[..., lo, hi]


def point_velocity_derivative(J: np.ndarray, v: np.ndarray) -> np.ndarray:
    """d(J v)/dq (..., 3, nv): how a frame origin's world velocity ``J v`` changes with q, at fixed v.

    J (..., 6, nv) is the world-aligned frame Jacobian, v (..., nv) (linear rows, then angular). For revolute joints on
    the frame's support chain the kinematic Hessian gives, column j::

        d(J v)/dq_j = w_j x (sum_{k >= j} J_k v_k) + (sum_{k < j} w_k v_k) x J_j

    (the same identity as ``force_torque_derivative``; Pinocchio's getFrameVelocityDerivatives in
    LOCAL_WORLD_ALIGNED disagrees with finite differences in pin 4.1.0, so we do not use it).
    """
    lin = J[..., :3, :] * v[..., None, :]  # columns scaled by v_k
    omega = J[..., 3:, :] * v[..., None, :]
    after = np.flip(np.cumsum(np.flip(lin, -1), axis=-1), -1)  # sum over k >= j
    before = np.cumsum(omega, axis=-1) - omega  # sum over k < j
    cross = dict(axisa=-2, axisb=-2, axisc=-2)
    return np.cross(J[..., 3:, :], after, **cross) + np.cross(before, J[..., :3, :], **cross)


def trajectory_derivatives(plant: Plant, data: pin.Data, X: np.ndarray, U: np.ndarray, kin: Kinematics | None = None):
    """Exact Jacobians of ``f`` along a trajectory: A (T, nx, nx), B (T, nx, nu) at (X[t], U[t]) (eq. 1).

    ``kin``: the trajectory's kinematics with the force points' frames, if a pass has computed them
    (``kinematics.Workspace``); else this function runs its own. The Python path's, the reference (the
    compiled core has its twin: ``backend.compiled``).

    Per step, Pinocchio's kinematics (the force points' Jacobians), then its analytical ABA derivatives
    at the effective torque; for all steps at once, the force's generalised torque, the world-force
    term, the damping and the integrator's chain rule::

        dv+/dx = dt [a_q, a_v] + [0, I]        dv+/du = dt [M^-1, M^-1 J^T]
        dq+/dx = dt dv+/dx + [I, 0]            dq+/du = dt dv+/du
    """
    T, nv, dt, model = U.shape[0], plant.nv, plant.dt, plant.model
    frames = [frame_id for frame_id, _ in plant.force_points]
    Q, V, tau, F = X[:T, :nv], X[:T, nv:], U[:, :nv], U[:, nv:]
    J = np.empty((T, len(frames), 6, nv))
    if kin is None:  # no pass made yet: this function's own, on the caller's data
        kin = Workspace(model, data).kinematics(X[:T], frames)
    for i, frame_id in enumerate(frames):
        J[:, i] = kin.J[frame_id][:T]
    signs = plant.signs
    JF = signs[0] * J[:, 0, PLANAR]  # (T, 2, nv): sum_p sign_p J_p, the (x, z) rows
    for i in range(1, len(frames)):
        JF += signs[i] * J[:, i, PLANAR]
    tau_eff = tau - plant.damping * V + (F[:, None, :] @ JF)[:, 0]  # tau - b v + J^T F

    A = np.empty((T, 2 * nv, 2 * nv))
    B = np.empty((T, 2 * nv, nv + 2))
    a_q, a_v = A[:, nv:, :nv], A[:, nv:, nv:]  # views: the blocks are filled in place, then scaled
    Minv, a_F = B[:, nv:, :nv], B[:, nv:, nv:]
    # Pinocchio's results, read through views of data's own storage (attribute access copies nothing
    # but costs; these arrays alias data.ddq_dq, data.ddq_dv, data.Minv, refreshed by every call)
    ddq_dq, ddq_dv, data_Minv = data.ddq_dq, data.ddq_dv, data.Minv
    for t in range(T):
        pin.computeABADerivatives(model, data, Q[t], V[t], tau_eff[t])
        a_q[t] = ddq_dq
        a_v[t] = ddq_dv
        Minv[t] = data_Minv
    a_q += Minv @ force_torque_derivative(J, signs[:, None] * F[:, None, :])  # world-force term
    a_v -= Minv * plant.damping  # tau_eff = tau - b v
    np.matmul(Minv, np.swapaxes(JF, 1, 2), out=a_F)  # da/dF = M^-1 J^T

    I = np.eye(nv)
    A[:, nv:] *= dt
    a_v += I
    A[:, :nv] = dt * A[:, nv:]
    A[:, :nv, :nv] += I
    B[:, nv:] *= dt
    B[:, :nv] = dt * B[:, nv:]
    return A, B


def step_derivatives(plant: Plant, data: pin.Data, x: np.ndarray, u: np.ndarray):
    """``x+ = f(x, u)`` and its exact Jacobians A (nx, nx), B (nx, nu) (eq. 1)."""
    A, B = trajectory_derivatives(plant, data, x[None], u[None])
    nv, dt = plant.nv, plant.dt
    x_next = np.empty(plant.nx)
    x_next[nv:] = x[nv:] + dt * data.ddq  # the acceleration computeABADerivatives has just computed
    x_next[:nv] = x[:nv] + dt * x_next[nv:]
    return x_next, A[0], B[0]


# --- kinematics: Pinocchio's own functions -------------------------------------------------------


def finite_difference_motion(Q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The joint speeds V (T+1, nv) and accelerations A (T, nv) along joint angles Q (T+1, nv) that the
    semi-implicit Euler step integrates exactly (v_0 = 0: at rest)."""
    V = np.vstack([np.zeros((1, Q.shape[1])), np.diff(Q, axis=0) / dt])
    return V, np.diff(V, axis=0) / dt  # a_t = (v_{t+1} - v_t) / dt, t < T


def motion_torques(
    model: pin.Model, Q: np.ndarray, dt: float, data: pin.Data | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``M(q) a + C(q, v) v`` (T, nv) along joint angles Q (T+1, nv), gravity excluded, with v_t (T+1, nv)
    and a_t their finite differences (``finite_difference_motion``). Returns the torques and V.
    ``data``: the model's Pinocchio data to work in (a new one by default). The Python path's RNEA loop
    (a backend's ``motion_torques`` runs it where that backend runs)."""
    data = model.createData() if data is None else data
    V, A = finite_difference_motion(Q, dt)
    tau = np.array(
        [pin.rnea(model, data, Q[t], V[t], A[t]) - pin.computeGeneralizedGravity(model, data, Q[t]) for t in range(len(A))]
    )
    return tau, V


def frame_position(plant: Plant, data: pin.Data, q: np.ndarray, frame_id: int) -> np.ndarray:
    """World (x, z) position (2,) [m] of a frame."""
    pin.forwardKinematics(plant.model, data, q)
    return pin.updateFramePlacement(plant.model, data, frame_id).translation[PLANAR].copy()


def frame_jacobian(plant: Plant, data: pin.Data, q: np.ndarray, frame_id: int) -> np.ndarray:
    """World-aligned (x, z) Jacobian (2, nv) [m/rad] of a frame's origin."""
    J = pin.computeFrameJacobian(plant.model, data, q, frame_id, WORLD)
    return J[PLANAR].copy()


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
    return com[PLANAR].copy(), (m_moving / total) * Jc[PLANAR]
