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

from .dynamics import Plant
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
) -> ClosedChain:
    """The closed chain of a coupled plant (``models.coupled_plant``) whose hand and end-effector meet
    at the posture ``q0`` (nh + nr,) [rad].

    The grip joint is added at the robot's end-effector, as the last joint: the robot's elbow is the
    model's last joint, so Pinocchio's depth-first joint order stays intact and q keeps the coupled
    plant's layout, [q_H, q_R], the grip after it. The weld's grip-side frame is on the grip axis,
    turned to the hand's orientation at ``q0`` with q_g = 0: at ``q0`` the weld holds to the posture's own
    miss of the hand (``initial_robot_posture``: below 1e-6 m; ``close_loop`` removes it).
    ``kp`` [1/s^2], ``kd`` [1/s]: the Baumgarte gains (default ``KP_DT2 / dt^2``, ``KD_DT / dt``);
    ``mu``: the proximal parameter.
    """
    kp = KP_DT2 / coupled.dt**2 if kp is None else kp
    kd = KD_DT / coupled.dt if kd is None else kd
    q0 = np.asarray(q0, dtype=float)
    if coupled.human_nv is None or len(coupled.force_points) != 2:
        raise PinstsError("closed_chain needs the coupled plant of both agents (models.coupled_plant)")
    if q0.shape != (coupled.nv,):
        raise PinstsError(f"the initial posture q0 must have shape ({coupled.nv},), got {q0.shape}")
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
    return ClosedChain(model, weld, coupled.dt, coupled.human_nv, hand, gripper, grip_inertia, coupled, mu=mu)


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


def step(chain: ClosedChain, cd: ChainData, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One semi-implicit Euler step of the closed chain: x (nx,), u (nu,) -> x+ (nx,) and the force F
    (2,) [N] on the human's hand during the step (world x, z)."""
    x, u = _check(chain, x, u)
    nv, dt = chain.nv, chain.dt
    a, lam = dynamics(chain, cd, x[:nv], x[nv:], u)
    x_next = np.empty(chain.nx)
    x_next[nv:] = x[nv:] + dt * a
    x_next[:nv] = x[:nv] + dt * x_next[nv:]
    return x_next, hand_force(cd, lam)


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


def step_derivatives(chain: ClosedChain, cd: ChainData, x: np.ndarray, u: np.ndarray):
    """x+ (nx,), F (2,) and their exact Jacobians: A = dx+/dx (nx, nx), B = dx+/du (nx, nu),
    F_x = dF/dx (2, nx), F_u = dF/du (2, nu).

    Pinocchio's ``computeConstraintDynamicsDerivatives`` gives da/d(q, v, tau) and dlam/d(q, v, tau);
    the damping (tau = S^T u - b v) and the integrator's chain rule do the rest::

        a_v = ddq_dv - ddq_dtau b        a_u = ddq_dtau S^T
        dv+/dx = dt [a_q, a_v] + [0, I]  dq+/dx = dt dv+/dx + [I, 0]

    and F = -R_c1 lam_lin (rows x, z), R_c1 turning with the grip's body about y at the angular rates
    w_y (nv,) of its world Jacobian: dF/dq = w_y (F_z, -F_x) - R_c1 dlam_lin/dq.
    """
    x, u = _check(chain, x, u)
    model, data, nv, nu, dt = chain.model, cd.data, chain.nv, chain.nu, chain.dt
    q, v = x[:nv], x[nv:]
    a, lam = dynamics(chain, cd, q, v, u)
    pin.computeConstraintDynamicsDerivatives(model, data, cd.models, cd.datas, cd.prox)
    b = chain.damping
    a_q, a_v, a_tau = data.ddq_dq, data.ddq_dv - data.ddq_dtau * b, data.ddq_dtau[:, :nu]
    A = np.empty((2 * nv, 2 * nv))
    A[nv:, :nv], A[nv:, nv:] = dt * a_q, dt * a_v
    A[nv:, nv:] += np.eye(nv)
    A[:nv] = dt * A[nv:]
    A[:nv, :nv] += np.eye(nv)
    B = np.vstack([dt * dt * a_tau, dt * a_tau])

    F = hand_force(cd, lam)
    R = cd.contact.oMc1.rotation[PLANAR]  # (2, 3): world x, z rows
    w_y = pin.getFrameJacobian(model, data, chain.gripper, WORLD)[4]  # the grip body's turn rate per joint
    lam_q, lam_v, lam_tau = data.dlambda_dq[:3], data.dlambda_dv[:3] - data.dlambda_dtau[:3] * b, data.dlambda_dtau[:3, :nu]
    F_x = np.hstack([np.outer([F[1], -F[0]], w_y) - R @ lam_q, -R @ lam_v])
    F_u = -R @ lam_tau
    x_next = np.empty(chain.nx)
    x_next[nv:] = v + dt * a
    x_next[:nv] = q + dt * x_next[nv:]
    return x_next, F, A, B, F_x, F_u
