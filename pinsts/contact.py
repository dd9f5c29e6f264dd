"""The closed chain: the human's hand held by the robot's gripper, a bilateral constraint in
Pinocchio's constrained dynamics (issue 33, part 1; the Python reference).

Model (``closed_chain``): the coupled model of both agents (``models.coupled_plant``, q = [q_H, q_R])
and one more joint, the **grip**: a passive revolute joint about the robot's own y axis (normal to the
sagittal x-z plane) at the robot's end-effector, carrying a small gripper body. A ``CONTACT_6D``
constraint welds the grip's frame to the human's hand frame. Weld plus pin joint is the planar point
contact: hand and gripper stay at one point, the hand may turn in the gripper. (A ``CONTACT_3D`` point
loop is the same contact, but Pinocchio 4.1's ``computeConstraintDynamicsDerivatives`` gets its
``ddq_dq`` wrong between two fixed-base chains: docs/design.md, "The closed chain".)

State and controls::

    x = [q, v]   q = [q_H (nh), q_R (nr), q_g]   (nx = 2 nv, nv = nh + nr + 1)   [rad, rad/s]
    u = [tau_H, tau_R]                            (nu = nv - 1)                  [N m]

The grip is unactuated and undamped: it has no torque and the hand turns freely in it.

Continuous dynamics (Pinocchio's ``constraintDynamics``, proximal solver, Baumgarte stabilisation)::

    M a + nle = S^T u - b v + J_c^T lam         S = [I, 0] (nu, nv): the actuated joints
    J_c a + gamma = -Kp e - Kd J_c v             e: the weld's placement error, log6

with ``lam`` (6,) the weld's wrench in the LOCAL frame of the grip's contact frame. The integrator is
the plant's (``dynamics``): ``v+ = v + dt a``, ``q+ = q + dt v+``. The interaction force on the
human's hand, world (x, z) [N], is ``F = -R_c1 lam[:3]`` (rows x, z): the weld pulls the hand with
``-lam`` (its sign and frame checked against ``M a + nle = tau + J_c^T lam`` in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from .dynamics import Layout, Plant, force_torque_derivative, point_velocity_derivative
from .errors import PinstsError
from .kinematics import PLANAR, WORLD

GRIP_INERTIA = 1e-6  # kg m^2, the gripper body's inertia about the grip axis (mass 0): a numerical device
# that keeps the mass matrix positive definite; the hand feels its reaction, a moment -I_g alpha_hand
KP_DT2 = 0.4  # Baumgarte position gain Kp = KP_DT2 / dt^2 [1/s^2] (1000 at dt = 0.02 s; docs/design.md)
KD_DT = 1.0  # and velocity gain Kd = KD_DT / dt [1/s] (50 at dt = 0.02 s)
MU = 1e-8  # the proximal parameter (> 0: the planar weld is rank deficient; mu = 0 gives garbage)
MAX_ITER = 3  # proximal iterations, a fixed count (ACCURACY 0): the first leaves an error ~8 mu, the second
ACCURACY = 0.0  # roundoff; the solver's residual has a floor ~1e-14 / mu and never meets a tight tolerance
PLANAR_ROWS = [0, 2, 4]  # the weld's rows that planar motion reaches: x, z, and the rotation about y


@dataclass(frozen=True, eq=False)
class ClosedChain:
    """Both agents held together at the hand: the coupled model, the grip joint and the weld.

    Attributes
    ----------
    model : pin.Model, q = [q_H (nh), q_R (nr), q_g], revolute joints only (nq = nv)
    constraint : pin.RigidConstraintModel, CONTACT_6D, LOCAL: joint 1 the grip (its contact frame at
        the end-effector, turned to the hand's orientation at the initial posture), joint 2 the human's
        elbow (its contact frame the hand)
    dt : integration step [s]
    human_nv : nh, the human's joints, first in q
    hand : frame id of the human's hand
    gripper : frame id of the grip's contact frame (the gripper's point on the hand)
    grip_inertia : the gripper body's inertia about the grip axis [kg m^2]
    coupled : the coupled plant the chain was built from (the penalty coupling's, same q_H, q_R)
    mu, accuracy, max_iter : the proximal solver's settings (``pin.ProximalSettings``)
    substeps : semi-implicit Euler sub-steps per step of dt (the controls held), n >= 1
    metric : (nv,) the diagonal metric W [kg m^2] of the loop's projection after each step
        (``project``), or None: no projection
    """

    model: pin.Model
    constraint: pin.RigidConstraintModel
    dt: float
    human_nv: int
    hand: int
    gripper: int
    grip_inertia: float
    coupled: Plant
    mu: float = MU
    accuracy: float = ACCURACY
    max_iter: int = MAX_ITER
    substeps: int = 1
    metric: np.ndarray | None = None

    @property
    def h(self) -> float:
        """The sub-step [s]: dt / substeps."""
        return self.dt / self.substeps

    @property
    def projection(self) -> bool:
        """Whether each step ends with the loop's projection (``project``)."""
        return self.metric is not None

    @cached_property
    def damping(self) -> np.ndarray:
        """(nv,) passive viscous joint damping [N m s/rad], the grip's 0."""
        return np.array(self.model.damping, dtype=float)

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def nx(self) -> int:
        return 2 * self.model.nv

    @property
    def nu(self) -> int:
        """The actuated joints: the human's and the robot's (not the grip)."""
        return self.model.nv - 1

    @property
    def grip(self) -> int:
        """The grip's index in q and v (the last)."""
        return self.model.nv - 1

    def create_data(self) -> ChainData:
        return ChainData(self)


class ChainData:
    """Pinocchio's working memory for one ``ClosedChain``: the model's data, the constraint's data and
    the proximal settings (which record the solver's last iterations and residual)."""

    def __init__(self, chain: ClosedChain):
        self.data = chain.model.createData()
        self.models = pin.StdVec_RigidConstraintModel()
        self.models.append(chain.constraint)
        self.datas = pin.StdVec_RigidConstraintData()
        self.datas.append(chain.constraint.createData())
        self.prox = pin.ProximalSettings(chain.accuracy, chain.accuracy, chain.mu, chain.max_iter)
        pin.initConstraintDynamics(chain.model, self.data, self.models, self.datas)

    @property
    def contact(self) -> pin.RigidConstraintData:
        return self.datas[0]


def closed_chain(
    coupled: Plant,
    q0: np.ndarray,
    grip_inertia: float = GRIP_INERTIA,
    kp: float | None = None,
    kd: float | None = None,
    mu: float = MU,
    substeps: int = 1,
    projection: bool = False,
    human_weight: float = 1.0,
) -> ClosedChain:
    """The closed chain of a coupled plant (``models.coupled_plant``) whose hand and end-effector meet
    at the posture ``q0`` (nh + nr,) [rad].

    The grip joint is added at the robot's end-effector, as the last joint: the robot's elbow is the
    model's last joint, so Pinocchio's depth-first joint order stays intact and q keeps the coupled
    plant's layout, [q_H, q_R], the grip after it. The weld's grip-side frame is on the grip axis,
    turned to the hand's orientation at ``q0`` with q_g = 0: at ``q0`` the weld holds to the posture's own
    miss of the hand (``initial_robot_posture``: below 1e-6 m; ``close_loop`` removes it).
    ``kp`` [1/s^2], ``kd`` [1/s]: the Baumgarte gains (default ``KP_DT2 / h^2``, ``KD_DT / h``, h the
    sub-step); ``mu``: the proximal parameter; ``substeps``: Euler sub-steps per step of the plant's dt;
    ``projection``: end each step with the loop's projection (``project``), in the metric of the
    mass matrix's diagonal at ``q0``, its human entries times ``human_weight`` (>= 1: a large one makes
    the robot and the grip close the loop, the person's state left as its dynamics made it).
    """
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise PinstsError(f"the closed chain's substeps must be a positive integer, got {substeps!r}")
    h = coupled.dt / substeps
    kp = KP_DT2 / h**2 if kp is None else kp
    kd = KD_DT / h if kd is None else kd
    q0 = np.asarray(q0, dtype=float)
    if coupled.human_nv is None or len(coupled.force_points) != 2:
        raise PinstsError("closed_chain needs the coupled plant of both agents (models.coupled_plant)")
    if q0.shape != (coupled.nv,):
        raise PinstsError(f"the initial posture q0 must have shape ({coupled.nv},), got {q0.shape}")
    if not human_weight >= 1.0:
        raise PinstsError(f"the projection's human weight must be at least 1, got {human_weight!r}")
    if not grip_inertia > 0:
        raise PinstsError(f"the gripper's inertia must be positive, got {grip_inertia!r} kg m^2")
    (hand, _), (ee, _) = coupled.force_points
    model = pin.Model(coupled.model)
    ee_frame, hand_frame = model.frames[ee], model.frames[hand]
    zero = np.zeros(1)
    grip = model.addJoint(
        ee_frame.parentJoint, pin.JointModelRY(), ee_frame.placement, "robot/grip",
        zero, zero, np.array([-np.inf]), np.array([np.inf]),  # no effort, no speed cap, no range
    )
    model.appendBodyToJoint(grip, pin.Inertia(0.0, np.zeros(3), grip_inertia * np.eye(3)), pin.SE3.Identity())
    model.damping[grip - 1] = 0.0  # the hand turns freely in the gripper
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.r_[q0, 0.0])
    # the weld's grip-side frame: on the grip axis, turned to the hand's orientation at q0
    c1 = pin.SE3((data.oMi[grip].rotation.T @ data.oMf[hand].rotation), np.zeros(3))
    gripper = model.addFrame(pin.Frame("robot/gripper", grip, model.getFrameId("robot/end_effector"), c1, pin.FrameType.OP_FRAME))
    weld = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_6D, model, grip, c1, hand_frame.parentJoint, hand_frame.placement, pin.ReferenceFrame.LOCAL
    )
    weld.name = "hand_in_gripper"
    weld.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(kp, kd))
    metric = np.diag(pin.crba(model, data, np.r_[q0, 0.0])).copy() if projection else None
    if metric is not None:
        metric[: coupled.human_nv] *= human_weight
    return ClosedChain(
        model, weld, coupled.dt, coupled.human_nv, hand, gripper, grip_inertia, coupled, mu=mu,
        substeps=int(substeps), metric=metric,
    )


def _loop(chain: ClosedChain, cd: ChainData, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The weld's planar error e (3,) (the gripper's displacement from the hand, x, z [m], and its turn
    about y [rad], in the grip's contact frame) and its Jacobian J (3, nv) at q, Pinocchio's constraint
    Jacobian (the velocity of the gripper's frame relative to the hand's, J_1 - X J_2)."""
    model, data = chain.model, cd.data
    pin.computeJointJacobians(model, data, q)
    chain.constraint.calc(model, data, cd.contact)  # the contact frames' placements at q
    J = chain.constraint.jacobian(model, data, cd.contact)[PLANAR_ROWS]
    c = cd.contact
    return -pin.log6(c.oMc1.inverse() * c.oMc2).vector[PLANAR_ROWS], J  # -log6(c1Mc2): de/dq = J at e = 0


def close_loop(chain: ClosedChain, cd: ChainData, q: np.ndarray, v: np.ndarray | None = None, tol: float = 1e-13):
    """The state nearest to (q, v) on the closed chain, moving the robot and the grip only (the human's
    q_H, v_H are kept): Gauss-Newton on the weld's planar error (min-norm steps), then v_R, v_g from
    J_c v = 0; the grip first turns to the hand's orientation. q (nv,) [rad], v (nv,) [rad/s] (zeros by
    default) -> (q, v). Raises PinstsError if the
    robot cannot reach the hand (the error stays above ``tol`` after 50 steps)."""
    q = np.array(q, dtype=float)
    v = np.zeros(chain.nv) if v is None else np.array(v, dtype=float)
    nh, g = chain.human_nv, chain.grip
    e, J = _loop(chain, cd, q)
    q[g] -= e[2] / J[2, g]  # first the grip takes up the hand's turn (the weld's angle is linear in q_g)
    for _ in range(50):
        e, J = _loop(chain, cd, q)
        if np.abs(e).max() < tol:
            break
        q[nh:] -= np.linalg.lstsq(J[:, nh:], e, rcond=None)[0]
    else:
        raise PinstsError(f"the robot cannot hold the hand at this posture (weld error {np.abs(e).max():.1e})")
    v[nh:] = -np.linalg.lstsq(J[:, nh:], J[:, :nh] @ v[:nh], rcond=None)[0]
    return q, v


def _check(chain: ClosedChain, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x (nx,) and u (nu,) as float arrays, or a one-line PinstsError naming the wrong shape."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    if x.shape != (chain.nx,):
        raise PinstsError(f"the closed chain's state must have shape ({chain.nx},) = [q, v], got {x.shape}")
    if u.shape != (chain.nu,):
        raise PinstsError(
            f"the closed chain's controls must have shape ({chain.nu},) = [tau_H, tau_R] (the grip has no torque), got {u.shape}"
        )
    return x, u


def _torque(chain: ClosedChain, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The generalised torque (nv,) [N m] the constrained dynamics is given: S^T u - b v (the grip's 0)."""
    tau = -chain.damping * v
    tau[: chain.nu] += u
    return tau


def dynamics(chain: ClosedChain, cd: ChainData, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint accelerations a (nv,) [rad/s^2] and the weld's wrench lam (6,) [N, N m] (LOCAL, the grip's
    contact frame) under the actuated torques u (nu,) [N m]: Pinocchio's ``constraintDynamics`` with the
    chain's proximal settings and Baumgarte gains. Leaves its factorisation in ``cd`` (for
    ``computeConstraintDynamicsDerivatives`` and ``hand_force``)."""
    a = pin.constraintDynamics(chain.model, cd.data, q, v, _torque(chain, v, u), cd.models, cd.datas, cd.prox)
    return a.copy(), cd.data.lambda_c.copy()


def hand_force(cd: ChainData, lam: np.ndarray) -> np.ndarray:
    """The force on the human's hand, world (x, z) (2,) [N], from the weld's wrench ``lam`` (6,): the
    weld acts with +lam on the gripper and -lam on the hand, in the grip's contact frame, whose
    placement ``cd`` holds from the last ``dynamics`` call (``M a + nle = tau + J_c^T lam`` with
    J_c = J_gripper - X J_hand: the tests check it)."""
    return -(cd.contact.oMc1.rotation @ lam[:3])[PLANAR]


def hand_moment(cd: ChainData, lam: np.ndarray) -> float:
    """The moment about world y [N m] the weld puts on the human's hand: the gripper's inertia's
    reaction, -I_g alpha_hand (the grip joint itself transmits none). Small: |I_g alpha| with I_g =
    ``GRIP_INERTIA``; the tests check it against the hand's angular acceleration."""
    return float(-(cd.contact.oMc1.rotation @ lam[3:])[1])


def _euler(chain: ClosedChain, cd: ChainData, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One semi-implicit Euler sub-step of h: x (nx,), u (nu,) -> x+ (nx,), F (2,) [N]."""
    nv, h = chain.nv, chain.h
    a, lam = dynamics(chain, cd, x[:nv], x[nv:], u)
    x_next = np.empty(chain.nx)
    x_next[nv:] = x[nv:] + h * a
    x_next[:nv] = x[:nv] + h * x_next[nv:]
    return x_next, hand_force(cd, lam)


def step(chain: ClosedChain, cd: ChainData, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One step of dt of the closed chain: ``substeps`` semi-implicit Euler sub-steps under the held
    torques u, then the loop's projection if the chain has one. x (nx,), u (nu,) -> x+ (nx,) and the
    force F (2,) [N] on the human's hand during the step (world x, z; the sub-steps' mean, so that
    F dt is the step's impulse)."""
    x, F = _substeps(chain, cd, *_check(chain, x, u))
    return (project(chain, cd, x) if chain.projection else x), F


def _substeps(chain: ClosedChain, cd: ChainData, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sub-steps of a step (before any projection): x_n (nx,) and the mean force F (2,) [N]."""
    F = np.zeros(2)
    for _ in range(chain.substeps):
        x, F_k = _euler(chain, cd, x, u)
        F += F_k / chain.substeps
    return x, F


# --- the loop's projection -----------------------------------------------------------------------


def _loop_world(chain: ClosedChain, cd: ChainData, q: np.ndarray):
    """The loop's world error phi (3,) (gripper minus hand: x, z [m], the angle about y [rad]), its
    Jacobian J (3, nv) and the two frames' world-aligned Jacobians J6 (2, 6, nv) (gripper, hand)."""
    model, data = chain.model, cd.data
    pin.computeJointJacobians(model, data, q)
    g, hd = (pin.updateFramePlacement(model, data, f) for f in (chain.gripper, chain.hand))
    R = hd.rotation.T @ g.rotation  # the gripper's turn from the hand's, about y
    J6 = np.stack([pin.getFrameJacobian(model, data, f, WORLD) for f in (chain.gripper, chain.hand)])
    phi = np.r_[(g.translation - hd.translation)[PLANAR], np.arctan2(R[0, 2], R[0, 0])]
    J = J6[0, LOOP_ROWS] - J6[1, LOOP_ROWS]
    return phi, J, J6


LOOP_ROWS = [0, 2, 4]  # a world-aligned frame Jacobian's rows of the loop: x, z and the turn about y
PROJECTION_TOL = 1e-13  # rad: the projection's Newton iteration stops when its step is below this
PROJECTION_ITER = 20  # at most (3 to 4 from a millimetre's gap; the implicit-function Jacobian needs the
# conditions' solution, not only phi = 0: Gauss-Newton alone settles linearly, and too slowly where the
# loop's force is large)


def _project_q(chain: ClosedChain, cd: ChainData, q_t: np.ndarray):
    """The nearest posture q (nv,) to q_t in the metric W with the loop closed: the solution of
    ``W (q - q_t) + J(q)^T lam = 0, phi(q) = 0`` by Newton's method (its first step from lam = 0 is
    Gauss-Newton's). Returns q, lam (3,), J, J6 (``_loop_world``'s at q), or q of NaN where the
    iteration does not settle (a wild trial: the rollout is then rejected as diverged)."""
    W, nv = chain.metric, chain.nv
    q, lam = q_t.copy(), np.zeros(3)
    kkt = np.zeros((nv + 3, nv + 3))
    for _ in range(PROJECTION_ITER):
        phi, J, J6 = _loop_world(chain, cd, q)
        kkt[:nv, :nv] = _loop_hessian(J6, lam)
        kkt[:nv, :nv].flat[:: nv + 1] += W
        kkt[:nv, nv:], kkt[nv:, :nv] = J.T, J
        step = np.linalg.solve(kkt, -np.r_[W * (q - q_t) + J.T @ lam, phi])
        q, lam = q + step[:nv], lam + step[nv:]
        if np.abs(step[:nv]).max() < PROJECTION_TOL:
            return q, lam, J, J6  # J at the last iterate, 1e-13 rad from q: the same to roundoff
    q = np.full(nv, np.nan)
    return q, lam, J * np.nan, J6 * np.nan


def project(chain: ClosedChain, cd: ChainData, x: np.ndarray) -> np.ndarray:
    """The state (nx,) nearest to x on the loop, in the chain's metric W: the posture with hand and
    gripper together (``_project_q``), the speeds with their relative velocity zero,
    ``v = v_t - W^-1 J^T (J W^-1 J^T)^-1 J v_t``."""
    nv = chain.nv
    q, _, J, _ = _project_q(chain, cd, x[:nv])
    W_inv = 1.0 / chain.metric
    v = x[nv:] - W_inv * (J.T @ np.linalg.solve((J * W_inv) @ J.T, J @ x[nv:]))
    return np.r_[q, v]


def _loop_hessian(J6: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """d(J^T lam)/dq (nv, nv) at fixed lam (3,): the position rows' kinematic Hessian (gripper +lam,
    hand -lam; ``dynamics.force_torque_derivative``); the angle row's Jacobian is constant."""
    return force_torque_derivative(J6, np.stack([lam[:2], -lam[:2]]))


def project_derivatives(chain: ClosedChain, cd: ChainData, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The projected state (nx,) and its Jacobian P = d project / dx (nx, nx), by the implicit function
    theorem on the projection's conditions::

        W (q - q_t) + J(q)^T lam = 0, phi(q) = 0:   [W + H(lam), J^T; J, 0] [dq/dq_t; .] = [W; 0]
        v = v_t - W^-1 J^T nu, nu = S^-1 J v_t:     dv/dv_t = I - W^-1 J^T S^-1 J
                                                    dv/dq = -W^-1 (H(nu) + J^T S^-1 (D - J W^-1 H(nu)))

    with S = J W^-1 J^T, H(l) = d(J^T l)/dq and D = d(J v)/dq at the projected v."""
    nv = chain.nv
    q, lam, J, J6 = _project_q(chain, cd, x[:nv])
    W, W_inv = chain.metric, 1.0 / chain.metric
    S = (J * W_inv) @ J.T
    nu = np.linalg.solve(S, J @ x[nv:])
    v = x[nv:] - W_inv * (J.T @ nu)
    kkt = np.zeros((nv + 3, nv + 3))
    kkt[:nv, :nv] = _loop_hessian(J6, lam)
    kkt[:nv, :nv].flat[:: nv + 1] += W
    kkt[:nv, nv:], kkt[nv:, :nv] = J.T, J
    rhs = np.zeros((nv + 3, nv))
    rhs[:nv].flat[:: nv + 1] = W
    dq = np.linalg.solve(kkt, rhs)[:nv]
    H_nu = _loop_hessian(J6, nu)
    D = np.zeros((3, nv))
    dJv = point_velocity_derivative(J6, v)  # (2, 3, nv): gripper, hand
    D[:2] = dJv[0, PLANAR] - dJv[1, PLANAR]
    dv_dq = -W_inv[:, None] * (H_nu + J.T @ np.linalg.solve(S, D - (J * W_inv) @ H_nu))
    P = np.zeros((2 * nv, 2 * nv))
    P[:nv, :nv] = dq
    P[nv:, :nv] = dv_dq @ dq
    P[nv:, nv:] = np.eye(nv) - W_inv[:, None] * (J.T @ np.linalg.solve(S, J))
    return np.r_[q, v], P


def rollout(chain: ClosedChain, cd: ChainData, x0: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States X (T+1, nx) from x0 (nx,) under controls U (T, nu), and the hand forces F (T, 2) [N]."""
    U = np.asarray(U, dtype=float)
    if U.ndim != 2:
        raise PinstsError(f"the controls U must have shape (T, {chain.nu}), got {U.shape}")
    X, F = np.empty((U.shape[0] + 1, chain.nx)), np.empty((U.shape[0], 2))
    X[0] = _check(chain, x0, np.zeros(chain.nu))[0]
    for t, u in enumerate(U):
        X[t + 1], F[t] = step(chain, cd, X[t], u)
    return X, F


def _euler_derivatives(chain: ClosedChain, cd: ChainData, x: np.ndarray, u: np.ndarray):
    """One Euler sub-step of h and its exact Jacobians: x+ (nx,), F (2,), A (nx, nx), B (nx, nu),
    F_x (2, nx), F_u (2, nu).

    Pinocchio's ``computeConstraintDynamicsDerivatives`` gives da/d(q, v, tau) and dlam/d(q, v, tau);
    the damping (tau = S^T u - b v) and the integrator's chain rule do the rest::

        a_v = ddq_dv - ddq_dtau b        a_u = ddq_dtau S^T
        dv+/dx = h [a_q, a_v] + [0, I]   dq+/dx = h dv+/dx + [I, 0]

    and F = -R_c1 lam_lin (rows x, z), R_c1 turning with the grip's body about y at the angular rates
    w_y (nv,) of its world Jacobian: dF/dq = w_y (F_z, -F_x) - R_c1 dlam_lin/dq.
    """
    model, data, nv, nu, h = chain.model, cd.data, chain.nv, chain.nu, chain.h
    q, v = x[:nv], x[nv:]
    a, lam = dynamics(chain, cd, q, v, u)
    pin.computeConstraintDynamicsDerivatives(model, data, cd.models, cd.datas, cd.prox)
    b = chain.damping
    a_q, a_v, a_tau = data.ddq_dq, data.ddq_dv - data.ddq_dtau * b, data.ddq_dtau[:, :nu]
    A = np.empty((2 * nv, 2 * nv))
    A[nv:, :nv], A[nv:, nv:] = h * a_q, h * a_v
    A[nv:, nv:] += np.eye(nv)
    A[:nv] = h * A[nv:]
    A[:nv, :nv] += np.eye(nv)
    B = np.vstack([h * h * a_tau, h * a_tau])

    F = hand_force(cd, lam)
    R = cd.contact.oMc1.rotation[PLANAR]  # (2, 3): world x, z rows
    w_y = pin.getFrameJacobian(model, data, chain.gripper, WORLD)[4]  # the grip body's turn rate per joint
    lam_q, lam_v, lam_tau = data.dlambda_dq[:3], data.dlambda_dv[:3] - data.dlambda_dtau[:3] * b, data.dlambda_dtau[:3, :nu]
    F_x = np.hstack([np.outer([F[1], -F[0]], w_y) - R @ lam_q, -R @ lam_v])
    F_u = -R @ lam_tau
    x_next = np.empty(chain.nx)
    x_next[nv:] = v + h * a
    x_next[:nv] = q + h * x_next[nv:]
    return x_next, F, A, B, F_x, F_u


def step_derivatives(chain: ClosedChain, cd: ChainData, x: np.ndarray, u: np.ndarray):
    """x+ (nx,), F (2,) of ``step`` and their exact Jacobians: A = dx+/dx (nx, nx), B = dx+/du (nx, nu),
    F_x = dF/dx (2, nx), F_u = dF/du (2, nu): the chain rule through the sub-steps (``_euler_derivatives``;
    x_k = f_h(x_{k-1}, u), so A = A_n ... A_1, B = sum_k A_n ... A_{k+1} B_k, F the mean of the F_k) and
    the projection (``project_derivatives``)."""
    x, F, A, B, F_x, F_u = _substep_derivatives(chain, cd, *_check(chain, x, u))
    if chain.projection:
        x, P = project_derivatives(chain, cd, x)
        A, B = P @ A, P @ B
    return x, F, A, B, F_x, F_u


def _substep_derivatives(chain: ClosedChain, cd: ChainData, x: np.ndarray, u: np.ndarray):
    """The sub-steps of a step (before any projection) and their chain rule: x_n, F, A, B, F_x, F_u."""
    n = chain.substeps
    A, B = np.eye(chain.nx), np.zeros((chain.nx, chain.nu))  # dx_k/dx, dx_k/du
    F, F_x, F_u = np.zeros(2), np.zeros((2, chain.nx)), np.zeros((2, chain.nu))
    for _ in range(n):
        x, F_k, A_k, B_k, Fx_k, Fu_k = _euler_derivatives(chain, cd, x, u)
        F += F_k / n
        F_x += Fx_k @ A / n
        F_u += (Fx_k @ B + Fu_k) / n
        A, B = A_k @ A, A_k @ B + B_k
    return x, F, A, B, F_x, F_u


# --- the closed chain as a problem's plant -------------------------------------------------------


class PlantData(pin.Data):
    """A ``ChainPlant``'s working memory: Pinocchio data of the chain's model (what a problem's
    kinematics pass and control law use) carrying the chain's own ``ChainData`` (``chain``, for the
    constrained dynamics)."""

    def __init__(self, chain: ClosedChain):
        super().__init__(chain.model)
        self.chain = chain.create_data()


@dataclass(frozen=True, eq=False)
class ChainPlant:
    """The closed chain with ``dynamics.Plant``'s interface (``nv``, ``nx``, ``nu``, ``dt``, ``layout``,
    ``model``, ``force_points``, ``create_data``, ``step``, ``derivatives``), for a problem on the Python
    path (``backend.python.PythonProblem``): state x = [q_H, q_R, q_g, v_H, v_R, v_g] (nx = 2 nv),
    controls u = [tau_H, tau_R] (nu = nv - 1: no force, the grip has no torque). ``layout.force`` is
    empty: the interaction force is the chain's (``force``)."""

    chain: ClosedChain

    @property
    def model(self) -> pin.Model:
        return self.chain.model

    @property
    def dt(self) -> float:
        return self.chain.dt

    @property
    def nv(self) -> int:
        return self.chain.nv

    @property
    def nx(self) -> int:
        return self.chain.nx

    @property
    def nu(self) -> int:
        return self.chain.nu

    @property
    def human_nv(self) -> int:
        return self.chain.human_nv

    @property
    def force_points(self):
        """The coupled plant's (hand, end-effector): the frames where the chain's force acts."""
        return self.chain.coupled.force_points

    @cached_property
    def damping(self) -> np.ndarray:
        return self.chain.damping

    @cached_property
    def layout(self) -> Layout:
        nv, nh, nu = self.nv, self.human_nv, self.nu
        return Layout(
            human_q=slice(0, nh), robot_q=slice(nh, nu), human_v=slice(nv, nv + nh), robot_v=slice(nv + nh, nv + nu),
            human_tau=slice(0, nh), robot_tau=slice(nh, nu), force=slice(nu, nu),
        )

    def create_data(self) -> PlantData:
        return PlantData(self.chain)

    def step(self, data: PlantData, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x+ (nx,) of ``step`` from x (nx,) under u (nu,)."""
        return step(self.chain, data.chain, x, u)[0]

    def force(self, data: PlantData, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The force on the human's hand (T, 2) [N] at each step of a trajectory X (T+1, nx), U (T, nu)."""
        return np.array([_substeps(self.chain, data.chain, *_check(self.chain, x, u))[1] for x, u in zip(X, U)])

    def derivatives(self, data: PlantData, X: np.ndarray, U: np.ndarray, kin=None):
        """A (T, nx, nx), B (T, nx, nu) along a trajectory (``step_derivatives`` at each step)."""
        T = U.shape[0]
        A, B = np.empty((T, self.nx, self.nx)), np.empty((T, self.nx, self.nu))
        for t in range(T):
            A[t], B[t] = step_derivatives(self.chain, data.chain, X[t], U[t])[2:4]
        return A, B

    def force_derivatives(self, data: PlantData, X: np.ndarray, U: np.ndarray):
        """F (T, 2) [N], F_x (T, 2, nx), F_u (T, 2, nu) along a trajectory."""
        T = U.shape[0]
        F, F_x, F_u = np.empty((T, 2)), np.empty((T, 2, self.nx)), np.empty((T, 2, self.nu))
        for t in range(T):  # the force is the sub-steps': the projection does not change it
            F[t], _, _, F_x[t], F_u[t] = _substep_derivatives(self.chain, data.chain, *_check(self.chain, X[t], U[t]))[1:]
        return F, F_x, F_u


@dataclass(frozen=True, eq=False)
class ChainLaw:
    """The control law's bias on a ``ChainPlant``'s torques::

        u += gravity * g(q)[:nu] - K x

    each agent's gravity compensation (``control.ControlLaw``'s ``gravity``, a mask (nu,)) and a linear
    state feedback ``K`` (nu, nx) or None: the robot's joint impedance about its reference motion, whose
    ``K x_ref`` the open-loop part u0 carries (``tasks.robot.contact_problem``). No force compensation
    or Cartesian spring-damper: the loop is the constraint's."""

    gravity: np.ndarray
    K: np.ndarray | None = None

    @property
    def biased(self) -> bool:
        return True

    def frames(self, plant) -> tuple[int, ...]:
        return ()

    def apply(self, plant: ChainPlant, data: pin.Data, x: np.ndarray, u: np.ndarray) -> None:
        """Add the law's torques at x (nx,) to u (nu,) in place."""
        u += self.gravity * pin.computeGeneralizedGravity(plant.model, data, x[: plant.nv])[: plant.nu]
        if self.K is not None:
            u -= self.K @ x

    def jacobians(self, plant: ChainPlant, data: pin.Data, X: np.ndarray, U: np.ndarray, kin=None):
        """Kx (T, nu, nx) = du/dx of the bias and KF (T, nu, 0) (no force channel)."""
        T, nv, nu = U.shape[0], plant.nv, plant.nu
        Kx = np.zeros((T, nu, plant.nx))
        for t in range(T):
            dg = pin.computeGeneralizedGravityDerivatives(plant.model, data, X[t, :nv])
            Kx[t, :, :nv] = self.gravity[:, None] * dg[:nu]
        if self.K is not None:
            Kx -= self.K
        return Kx, np.zeros((T, nu, 0))


def follow(
    chain: ClosedChain, X_H: np.ndarray, U_H: np.ndarray, F: np.ndarray, Q_R: np.ndarray, kp: float, kd: float
) -> tuple[np.ndarray, np.ndarray]:
    """The chain's motion that realises a predicted human motion, and the torques that make it.

    The person moves as predicted: states X_H (T+1, 2 nh) under its applied torques U_H (T, nh) [N m]
    and the force F (T, 2) [N] on its hand. At each step the robot's accelerations are those of the
    reference Q_R (T+1, nr) [rad] (its semi-implicit Euler differences) plus ``kp`` [1/s^2] and ``kd``
    [1/s] times its error, corrected in the least-squares sense to move the end-effector with the hand
    (the acceleration-level loop: ``J_R a_R + gamma_R = J_H a_H + gamma_H``), and its torques are the
    inverse dynamics of those accelerations pushing F: ``tau_R = M_R a_R + nle_R + b_R v_R + J_R^T F``.
    Under both agents' torques the chain's constraint force is then F, and its step (``step``) closes
    the loop by moving the robot (a chain of large ``human_weight``).

    Returns the states X (T+1, nx), the human's set to X_H at each knot, and the applied torques U
    (T, nu) = [U_H, tau_R]: the chain's rollout of U from X[0] (``rollout``) is X where both are
    consistent (the tests measure how closely)."""
    coupled = chain.coupled
    model, data = coupled.model, coupled.model.createData()
    (hand, _), (ee, _) = coupled.force_points
    nh, nu, nv, dt = chain.human_nv, chain.nu, chain.nv, chain.dt
    T = U_H.shape[0]
    V_R = np.zeros_like(Q_R)
    V_R[1:] = np.diff(Q_R, axis=0) / dt
    A_R = np.zeros_like(Q_R)
    A_R[:-1] = np.diff(V_R, axis=0) / dt
    b = coupled.damping
    cd = chain.create_data()
    X, U = np.empty((T + 1, chain.nx)), np.empty((T, nu))
    x = np.r_[X_H[0, :nh], Q_R[0], 0.0, X_H[0, nh:], np.zeros(nv - nh)]
    x[:nv] = close_loop(chain, cd, x[:nv])[0]
    for t in range(T):
        x[:nh], x[nv : nv + nh] = X_H[t, :nh], X_H[t, nh:]
        X[t] = x
        q, v = x[:nu], x[nv : nv + nu]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        nle = pin.nonLinearEffects(model, data, q, v)
        pin.forwardKinematics(model, data, q, v, np.zeros(nu))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J_H = pin.getFrameJacobian(model, data, hand, WORLD)[PLANAR][:, :nh]
        J_R = pin.getFrameJacobian(model, data, ee, WORLD)[PLANAR][:, nh:]
        g_H = pin.getFrameClassicalAcceleration(model, data, hand, WORLD).linear[PLANAR]
        g_R = pin.getFrameClassicalAcceleration(model, data, ee, WORLD).linear[PLANAR]
        a_H = np.linalg.solve(M[:nh, :nh], U_H[t] - b[:nh] * v[:nh] - nle[:nh] + J_H.T @ F[t])
        a_ref = A_R[t] + kp * (Q_R[t] - q[nh:]) + kd * (V_R[t] - v[nh:])
        a_R = a_ref + np.linalg.pinv(J_R) @ (J_H @ a_H + g_H - g_R - J_R @ a_ref)
        U[t, :nh] = U_H[t]
        U[t, nh:] = M[nh:, nh:] @ a_R + nle[nh:] + b[nh:] * v[nh:] + J_R.T @ F[t]
        x = step(chain, cd, x, U[t])[0]
    x[:nh], x[nv : nv + nh] = X_H[T, :nh], X_H[T, nh:]
    X[T] = x
    return X, U
