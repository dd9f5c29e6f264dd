"""The robot controller (paper Section III-B-2, eq. 8).

Both agents in one plant (``models.coupled_plant``): state ``x = [q_H, q_R, v_H, v_R]`` (20), controls
``u = [tau_H, tau_R, F']`` (12). The human keeps the control law the prediction found for it,
``tau_H = g_H(q_H) + (Psi_H w_H*)``, and feels ``F'`` at its hand; the robot feels ``-F'`` at its
end-effector and applies::

    tau_R = g_R(q_R) + J_ee^T F' + J_ee^T (Kp (p_hand - p_ee) + Kd (pdot_hand - pdot_ee))
            + tau_ff + (Psi_R w)

its controller compensates its gravity and the interaction force, holds its end-effector on the
human's hand with a Cartesian spring-damper (as an impedance controller holding a hand would), feeds
forward the computed torques ``tau_ff = M a + C v + b v`` of the motion that keeps the end-effector on
the planned hand path (inverse kinematics knot by knot, ``planned_robot_motion``; ours: without it the
robot, at rest at t = 0, lags the hand's first pull by 1-2 cm), and the primitives (8 RBFs per
channel) shape the rest. Decision: the robot's torques and ``F'``, the latter
as a correction of the planned force, ``F' = F* + Psi w_F`` (ours: projecting F* on the robot's basis
instead leaves a small error that the open-loop human, light arms first, amplifies into a fall or a
spinning arm). The cost ``c_R``::

    c_R = track      W sum_t dt ||p_ee - p_hand*||^2           end-effector on the planned hand path
        + together   W sum_t dt ||p_ee - p_hand||^2            ... and on the simulated human's hand
        + effort     sum_t dt ( r_R ||tau_R||^2 + wF ||F' - F*||^2 )   robot effort, the planned assistance
        + limits     W sum_t dt softplus-hinge^2(q_R)          robot joint ranges (smooth: costs.BoxPenalty)
        + upright    W ||human segment angles(T)||^2
        + still      W ||v(T)||^2                              both agents
        + human_com  W hinge^2(human CoM(T)) + robot_com W hinge^2(robot CoM(T))

each term by its name in the cost, each W its weight in ``RobotWeights`` (``effort``'s the pair
(r_R, wF)).

``together``'s weight is 1e5: the Cartesian spring-damper already holds the end-effector on the hand
(within about a millimetre, RMS), and a heavier term makes the problem stiff where the robot works at
its joint limits. The joint-limit penalty's softplus is 0.05 rad wide (``RobotTask.limit_smoothing``):
a narrower one bends the Gauss-Newton model where a joint slides along its limit. docs/design.md, "The
robot problem's weights", gives the measurements behind both.

The robot starts at rest, legs upright, its trunk and arm placed by inverse kinematics so that its
end-effector is on the human's hand with the trunk as upright as possible (``initial_robot_posture``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..backend import choose
from ..control import ControlLaw, Tracking
from ..cost import Cost
from ..errors import PinstsError
from ..ilqr import OCP, ILQRResult
from ..kinematics import PLANAR, Workspace
from ..models import Agent, check_damping, coupled_plant
from ..primitives import basis
from ..scene import Scene
from ..methods import COUPLINGS
from .costs import (
    BoxPenalty, ChainForce, ComOverSupport, ControlRegularisation, EffortLimits, FrameTracking, StateTarget,
)

UPPER_BODY = slice(2, 5)  # hip, shoulder, elbow: the joints the IK moves (Table I's robot)
TABLE_I_GUESS_DEG = (0, 0, 0, 150.0, -40.0)  # its first guess
HELD_HUMAN_WEIGHT = 1e10  # the contact coupling's projection: the person's joints weigh 1e10 times their inertia,
# so the robot and the grip close the loop and the person moves as its torques and the force make it
FOLLOW_GAINS = (100.0, 20.0)  # [1/s^2, 1/s]: the reference robot motion's pull to the planned one (contact.follow)
HOLD_BANDWIDTH = 20.0  # [rad/s]: the contact coupling's stiffest robot joint impedance about its reference
HOLD_BANDWIDTHS = (5.0, 10.0, HOLD_BANDWIDTH)  # the impedances tried, the softest that executes the prediction kept
HOLD_TOL = 0.01  # ... i.e. whose cold start costs at most 1% more than the stiffest's
EFFORT_SMOOTHING = 0.02  # softplus width of the effort-limit penalty, a fraction of each limit


@dataclass(frozen=True)
class RobotWeights:
    """The weight of each term of c_R, by the name of the term it weighs (``robot_problem``)."""

    track: float = 1e4  # end-effector on the planned hand path [1/(m^2 s)]
    together: float = 1e5  # end-effector on the simulated hand [1/(m^2 s)] (ours, 1e6 before: module docstring)
    effort: tuple[float, float] = (1e-4, 1.0)  # robot torque [1/(N m)^2 s]; F' around F* [1/N^2 s]
    limits: float = 1e4  # robot joint ranges [1/(rad^2 s)]
    upright: float = 1e3  # the human's final segment angles [1/rad^2]
    still: float = 1e3  # both agents' final joint speeds [1/(rad/s)^2]
    human_com: float = 1e4  # the human's final CoM outside its support [1/m^2]
    robot_com: float = 1e4  # the robot's [1/m^2]
    torque_limits: float = 1.0  # robot torque beyond its effort limit, as a fraction of it [1/s]
    # (costs.EffortLimits); a term of the registry's real robots only: the paper's robot's limits are
    # ratings set from its plans (docs/design.md)


@dataclass(frozen=True)
class RobotTask:
    """Settings of the robot controller problem (its horizon, time step, damping and place are the
    ``Scene``'s)."""

    n_basis: int = 8
    basis: str = "rbf"
    limit_smoothing: float = 0.05  # softplus width of the joint-limit penalty [rad] (costs.BoxPenalty; docstring)
    kp: float = 4000.0  # the controller's Cartesian stiffness to the human's hand [N/m]
    kd: float = 40.0  # and damping [N s/m]
    motion_feedforward: bool = True  # computed torques along the planned hand path in the control law
    weights: RobotWeights = RobotWeights()
    coupling: str = "penalty"  # how the agents are held together: "penalty" (the paper's free force F',
    # a spring-damper and cost terms) or "contact" (the closed chain, ``contact_problem``)

    def __post_init__(self):
        if self.coupling not in COUPLINGS:
            raise PinstsError(f"the robot task's coupling must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}")


def _in_robot_frame(r: Agent, target_xz: np.ndarray) -> np.ndarray:
    """A world (x, z) point [m] in the robot's own (base) frame, (x, z)."""
    return r.base.inverse().act(np.array([target_xz[0], 0.0, target_xz[1]]))[[0, 2]]


def _reach(r: Agent):
    """The IK's joints (indices into q), the positions among them pulled to 0 and the first guess [deg]:
    the agent's ``reach`` (``robots.Reach``), else Table I's."""
    if r.reach is None:
        return list(range(r.model.nv)[UPPER_BODY]), (0,), TABLE_I_GUESS_DEG
    return [int(j) for j in r.reach.joints], r.reach.pull, r.reach.guess_deg


def _ik(r: Agent, target_xz: np.ndarray, q: np.ndarray, iterations: int = 500, data: pin.Data | None = None) -> np.ndarray:
    """Damped least-squares IK (``kinematics.damped_ik``) of the end-effector to the world point
    ``target_xz`` (2,) [m] from q (nr,) on the agent's reach joints (Table I's: hip, shoulder and elbow,
    the hip pulled upright), the others (the legs) kept; returns q [rad]. ``data``: the robot model's
    Pinocchio data, reused across calls (a new one by default)."""
    data = r.model.createData() if data is None else data
    joints, pull, _ = _reach(r)
    return choose().ik(r.model, data, r.tip, _in_robot_frame(r, target_xz), q, joints, pull, iterations)


def initial_robot_posture(r: Agent, target_xz: np.ndarray, guess_deg=None) -> np.ndarray:
    """Robot joint angles (nr,) [rad] with its legs upright (ankle = knee = 0) and the end-effector at
    the world point ``target_xz`` (2,) [m].

    Damped least-squares inverse kinematics with Pinocchio's frame Jacobian on the reach joints
    (Table I's robot: hip, shoulder and elbow; Talos: hip, torso, elbow and wrist); the redundancy
    keeps the trunk as upright as it can (null-space pull of the hip, and Talos's torso and wrist, to
    0). ``guess_deg`` (nr,): the first guess (default: the robot's, ``Agent.reach``). Raises
    PinstsError if the point is out of reach within the joint ranges.
    """
    model, data = r.model, r.model.createData()
    guess_deg = _reach(r)[2] if guess_deg is None else guess_deg
    q = _ik(r, target_xz, np.radians(np.array(guess_deg, dtype=float)), data=data)
    q = np.arctan2(np.sin(q), np.cos(q))  # wrap to (-pi, pi]
    pin.framesForwardKinematics(model, data, q)
    miss = np.linalg.norm(data.oMf[r.tip].translation[[0, 2]] - _in_robot_frame(r, target_xz))
    beyond = [
        f"its {model.names[j + 1]} at {np.degrees(q[j]):.0f} deg, outside its range "
        f"[{np.degrees(model.lowerPositionLimit[j]):.0f}, {np.degrees(model.upperPositionLimit[j]):.0f}] deg"
        for j in range(model.nv)
        if not model.lowerPositionLimit[j] <= q[j] <= model.upperPositionLimit[j]
    ]
    if miss > 1e-6 or beyond:
        why = (
            f"the end-effector misses it by {miss * 100:.1f} cm"
            if miss > 1e-6
            else "it would need " + beyond[0]
        )
        raise PinstsError(
            f"the robot cannot reach the human's hand from base distance {r.base.translation[0]:.2f} m "
            f"within its joint ranges: {why}"
        )
    return q


def planned_robot_motion(r: Agent, hand_path: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Robot joint angles Q (K, 5) [rad] that keep the end-effector on the planned hand path (K, 2)
    [m]: the IK of each knot started from the previous knot's answer (a continuous motion from q0).
    Where the path leaves the robot's reach the IK stops at its nearest point."""
    joints, pull, _ = _reach(r)
    return choose().ik_path(r.model, r.model.createData(), r.tip, r.base, hand_path[1:], q0, joints, pull, 50)


def hand_path(h: Agent, Q_H: np.ndarray) -> np.ndarray:
    """World (x, z) [m] of the human's hand (K, 2) along its joint angles Q_H (K, 5) [rad]."""
    P = Workspace(h.model, backend=choose()).kinematics(Q_H, [h.tip]).P[h.tip]
    return P[:, PLANAR].copy()


def robot_motion_along(r: Agent, h: Agent, Q_H: np.ndarray) -> np.ndarray:
    """The robot's planned motion (K, 5) [rad] for the human motion Q_H (K, 5): its initial posture on
    the hand, then the end-effector kept on the hand path (``planned_robot_motion``)."""
    path = hand_path(h, Q_H)
    return planned_robot_motion(r, path, initial_robot_posture(r, path[0]))


def imitation_target(
    r: Agent, Q_plan: np.ndarray, demo_h: Agent, demo_Q_H: np.ndarray, demo_Q_R: np.ndarray,
    demo_plan: np.ndarray | None = None,
) -> np.ndarray:
    """The robot joint angles (T+1, 5) [rad] to imitate (eq. 9): the demonstration's robot motion
    ``demo_Q_R``, moved onto this human's hand path as its deviation from its own planned motion,
    ``Q_plan + (demo_Q_R - Q_plan(demo_Q_H))``, with ``Q_plan`` this problem's planned robot motion
    (``robot_motion_along``) and ``demo_Q_H`` the demonstration's human motion. Ours: the paper
    imitates the angles themselves, but those followed another human's hand (Experiment 2: another
    body), and their pull raised the robot's emulation cost; the robot's motion is set by the hand it
    holds, the demonstration by how it deviated from that. ``demo_plan``: ``Q_plan(demo_Q_H)`` if
    already computed (``neighbour.Neighbour.robot_motion`` keeps it)."""
    if demo_plan is None:
        demo_plan = robot_motion_along(r, demo_h, demo_Q_H)
    return Q_plan + (demo_Q_R - demo_plan)


def feedforward_torques(r: Agent, Q: np.ndarray, dt: float) -> np.ndarray:
    """Torques (T, 5) beyond gravity that move the robot along Q (T+1, 5) [rad] in semi-implicit Euler:
    ``M(q) a + C(q, v) v + b v`` with v, a the finite differences of Q (computed-torque feed-forward)
    and b the model's joint damping."""
    tau, V = choose().motion_torques(r.model, Q, dt)
    return tau + r.model.damping * V[:-1]


def robot_shoulder(r: Agent, q: np.ndarray) -> np.ndarray:
    """World (x, z) [m] of the robot's shoulder (its ``Agent.shoulder`` joint, or frame) at posture q."""
    data = r.model.createData()
    pin.forwardKinematics(r.model, data, q)
    if r.model.existJointName(r.shoulder):
        return r.base.act(data.oMi[r.model.getJointId(r.shoulder)].translation)[[0, 2]]
    return r.base.act(pin.updateFramePlacement(r.model, data, r.model.getFrameId(r.shoulder)).translation)[[0, 2]]


def robot_problem(
    h: Agent,
    human_ocp: OCP,
    human_result: ILQRResult,
    task: RobotTask = RobotTask(),
    scene: Scene = Scene(),
    r: Agent | None = None,
    robot_motion: np.ndarray | None = None,
) -> OCP:
    """The OCP of eq. (8), given the human agent and its predicted solution (eq. 7); with
    ``task.coupling == "contact"`` the closed chain's (``contact_problem``).

    ``r``: the scene's robot, if the caller has it. ``robot_motion`` (T+1, 5) [rad]: the robot's
    planned motion along the predicted hand path (``robot_motion_along``), if the caller has it
    already; computed here otherwise.
    """
    r = r or scene.robot()
    if task.coupling == "contact":
        return contact_problem(h, human_ocp, human_result, task, scene, r, robot_motion)
    check_damping(r, scene.robot_damping)
    hp = human_ocp.plant
    dt, T = hp.dt, human_ocp.T
    check_damping(h, hp.damping)
    plant = coupled_plant(h, r, dt)
    nh, nr = h.model.nv, r.model.nv
    nv, nx, nu = plant.nv, plant.nx, plant.nu
    hand, ee = plant.force_points[0][0], plant.force_points[1][0]
    W = task.weights

    # the human's planned hand path and force
    X_H, U_H = human_result.X, human_result.U
    path = hand_path(h, X_H[:, :nh])
    F_star = U_H[:, nh:]
    Q_R = robot_motion_along(r, h, X_H[:, :nh]) if robot_motion is None else robot_motion

    q_R0 = Q_R[0]
    x0 = np.concatenate([X_H[0, :nh], q_R0, np.zeros(nv)])
    # fixed part of the controls: the human's primitive torques (its g(q) is in the control law) and
    # the planned force F*, which the robot's force primitives correct: F' = F* + Psi w_F
    u0 = np.zeros((T, nu))
    u0[:, :nh] = human_result.open_loop_controls(human_ocp)[:, :nh]
    u0[:, nv:] = F_star
    if task.motion_feedforward:  # the torques that carry the end-effector along the planned hand path
        u0[:, nh : nh + nr] = feedforward_torques(r, Q_R, dt)
    channels = tuple(range(nh, nh + nr)) + (nv, nv + 1)

    r_robot, w_force = W.effort
    effort = np.zeros(nu)  # per control channel: the human's torques are not the robot's decision
    effort[nh : nh + nr] = r_robot
    effort[nv:] = w_force
    F_ref = np.zeros((T, nu))
    F_ref[:, nv:] = F_star
    S_up = np.zeros((3, nx))
    S_up[:, :3] = np.tril(np.ones((3, 3)))
    S_still = np.hstack([np.zeros((nv, nv)), np.eye(nv)])
    S_qR = np.zeros((nr, nx))
    S_qR[:, nh : nh + nr] = np.eye(nr)
    lower = r.model.lowerPositionLimit.copy()
    upper = r.model.upperPositionLimit.copy()
    heel_h, toe_h = h.support
    heel_r, toe_r = r.foot_x  # in the robot's own frame
    items = (
        ("track", FrameTracking(ee, target=path), W.track),
        ("together", FrameTracking(ee, other_frame=hand), W.together),
        ("effort", ControlRegularisation(reference=F_ref), effort),
        ("limits", BoxPenalty(S_qR, lower, upper, task.limit_smoothing), W.limits),
        ("upright", StateTarget(S_up, np.zeros(3)), W.upright),
        ("still", StateTarget(S_still, np.zeros(nv)), W.still),
        ("human_com", ComOverSupport(h.model, slice(0, nh), heel_h, toe_h), W.human_com),
        ("robot_com", ComOverSupport(r.model, slice(nh, nh + nr), heel_r, toe_r), W.robot_com),
    )
    if r.source is not None:  # a real robot: its URDF's effort limits, a smooth penalty
        robot_channels = np.arange(nu)[plant.layout.robot_tau]
        limits = EffortLimits(robot_channels, r.model.effortLimit.copy(), EFFORT_SMOOTHING)
        items += (("torque_limits", limits, W.torque_limits),)
    law = ControlLaw(
        gravity=np.ones(nv),
        compensate=1,
        tracking=Tracking(ee, hand, task.kp, task.kd, np.r_[np.zeros(nh), np.ones(nr)]),
    )
    return OCP(
        plant=plant,
        x0=x0,
        Phi=basis(task.basis, T, task.n_basis),
        channels=channels,
        cost=Cost(items, dt),
        u0=u0,
        law=law,
    )


def contact_problem(
    h: Agent,
    human_ocp: OCP,
    human_result: ILQRResult,
    task: RobotTask = RobotTask(coupling="contact"),
    scene: Scene = Scene(),
    r: Agent | None = None,
    robot_motion: np.ndarray | None = None,
) -> OCP:
    """The OCP of eq. (8) with the agents held together at the hand by the closed chain
    (``contact.ChainPlant``: Pinocchio's constrained dynamics, each step ending on the loop), on either
    backend (the compiled core's ``backend.compiled.CompiledChainProblem``, or the Python reference).

    State ``x = [q_H, q_R, q_g, v_H, v_R, v_g]`` (22), controls ``u = [tau_H, tau_R]`` (10). The human keeps
    its predicted control law, ``tau_H = g_H(q_H) + (Psi_H w_H*)``; the robot applies::

        tau_R = g_R(q_R) + tau_ref - M_R (w^2 (q_R - q_ref) + 2 w (v_R - v_ref)) + (Psi_R w)

    its gravity compensation, the feed-forward ``tau_ref`` of the reference motion ``(q_ref, v_ref)``
    that realises the prediction (``contact.follow``: the person as predicted, the robot along
    ``robot_motion`` with its end-effector moving with the hand, the chain's force F*), its joint
    impedance about that reference (``joint_impedance``, w = ``HOLD_BANDWIDTH``), and the primitives (the
    decision: the robot's torque weights only). So the cold start executes the prediction: the person
    as predicted, the force F*. The loop is closed by the robot and the grip (the projection's metric
    weighs the person's joints ``HELD_HUMAN_WEIGHT`` times), so the person moves as its torques and the
    chain's force make it. The interaction force is the constraint's. The cost keeps what c_R asks of
    the robot: ``track`` (the hand on its predicted path: the person following its prediction),
    ``effort`` (the robot's torques), ``force`` (the chain's force near F*, weight ``effort[1]``),
    ``limits``, ``upright``, ``still`` (both agents' joints, not the grip's), the CoM terms and, for a
    real robot, ``torque_limits``; ``together`` and the spring-damper are dropped (the constraint holds
    the hand, docs/design.md). ``task.motion_feedforward`` is the penalty coupling's: here the reference
    motion always carries its feed-forward."""
    from ..contact import ChainLaw, ChainPlant, closed_chain, follow  # the closed chain: here only

    r = r or scene.robot()
    check_damping(r, scene.robot_damping)
    hp = human_ocp.plant
    dt, T = hp.dt, human_ocp.T
    check_damping(h, hp.damping)
    coupled = coupled_plant(h, r, dt)
    nh, nr = h.model.nv, r.model.nv
    X_H, U_H = human_result.X, human_result.U
    path = hand_path(h, X_H[:, :nh])
    F_star = U_H[:, nh:]
    Q_R = robot_motion_along(r, h, X_H[:, :nh]) if robot_motion is None else robot_motion
    chain = closed_chain(coupled, np.r_[X_H[0, :nh], Q_R[0]], projection=True, human_weight=HELD_HUMAN_WEIGHT)
    plant = ChainPlant(chain)
    nv, nx, nu = plant.nv, plant.nx, plant.nu
    # the chain's motion that realises the prediction, the robot along Q_R: its reference and feed-forward
    X_ref, U_ref = follow(chain, X_H, U_H[:, :nh], F_star, Q_R, *FOLLOW_GAINS)
    x0 = X_ref[0]
    data = chain.create_data().data
    U_open = U_ref - np.array([pin.computeGeneralizedGravity(chain.model, data, x[:nv])[:nu] for x in X_ref[:T]])

    W = task.weights
    r_robot, w_force = W.effort
    effort = np.zeros(nu)
    effort[nh:] = r_robot
    S_up = np.zeros((3, nx))
    S_up[:, :3] = np.tril(np.ones((3, 3)))
    S_still = np.zeros((nu, nx))
    S_still[:, nv : nv + nu] = np.eye(nu)
    S_qR = np.zeros((nr, nx))
    S_qR[:, nh : nh + nr] = np.eye(nr)
    heel_h, toe_h = h.support
    heel_r, toe_r = r.foot_x
    items = (
        ("track", FrameTracking(coupled.force_points[1][0], target=path), W.track),
        ("effort", ControlRegularisation(), effort),
        ("force", ChainForce(plant, F_star), w_force),
        ("limits", BoxPenalty(S_qR, r.model.lowerPositionLimit.copy(), r.model.upperPositionLimit.copy(), task.limit_smoothing), W.limits),
        ("upright", StateTarget(S_up, np.zeros(3)), W.upright),
        ("still", StateTarget(S_still, np.zeros(nu)), W.still),
        ("human_com", ComOverSupport(h.model, slice(0, nh), heel_h, toe_h), W.human_com),
        ("robot_com", ComOverSupport(r.model, slice(nh, nh + nr), heel_r, toe_r), W.robot_com),
    )
    if r.source is not None:
        limits = EffortLimits(np.arange(nh, nu), r.model.effortLimit.copy(), EFFORT_SMOOTHING)
        items += (("torque_limits", limits, W.torque_limits),)

    def held(bandwidth: float) -> OCP:  # the law adds g(q) - K x: at the reference, the applied torques are U_ref
        K = joint_impedance(chain, x0, bandwidth)
        return OCP(plant=plant, x0=x0, Phi=basis(task.basis, T, task.n_basis), channels=tuple(range(nh, nu)),
                   cost=Cost(items, dt), u0=U_open + X_ref[:T] @ K.T, law=ChainLaw(gravity=np.ones(nu), K=K))

    return softest_holding(held, HOLD_BANDWIDTHS)


def softest_holding(held, bandwidths) -> OCP:
    """Of the problems ``held(w)`` for the joint-impedance bandwidths ``bandwidths`` (ascending), the
    softest whose cold start costs at most ``HOLD_TOL`` more than the stiffest's: the robot as stiff as
    the prediction needs to be executed (a person hanging on the robot), no stiffer (a stiff impedance
    makes the robot problem crawl where a soft one converges: docs/design.md)."""
    problems = [held(w) for w in bandwidths]
    costs = [choose().problem(o).evaluate(cold_start(o)).cost for o in problems]
    best = costs[-1]
    return next(o for o, c in zip(problems, costs) if np.isfinite(c) and c <= best * (1.0 + HOLD_TOL))


def joint_impedance(chain, x0: np.ndarray, bandwidth: float) -> np.ndarray:
    """The robot's joint impedance about its reference, as the chain law's feedback K (nu, nx):
    ``tau_R = -M_R (w^2 q_R + 2 w v_R)`` + its reference's part in u0, with M_R the robot's block of the
    mass matrix at x0 (constant) and w = ``bandwidth`` [rad/s] (critically damped). Weighted by the mass
    matrix, not per joint: a diagonal gain of w^2 M_ii on the robot alone diverges at w = 1 rad/s here
    (its joints' articulated inertias are a fraction of M_ii); M_R-weighted it holds up to w dt ~ 0.5."""
    nh, nu, nv = chain.human_nv, chain.nu, chain.nv
    M = pin.crba(chain.model, chain.create_data().data, x0[:nv])
    M_R = (np.triu(M) + np.triu(M, 1).T)[nh:nu, nh:nu]
    K = np.zeros((nu, 2 * nv))
    K[nh:, nh:nu] = bandwidth**2 * M_R
    K[nh:, nv + nh : nv + nu] = 2.0 * bandwidth * M_R
    return K


def cold_start(ocp: OCP) -> np.ndarray:
    """The robot's cold start, the same for every method: zero weights. The robot compensates its
    gravity, holds the hand with its spring-damper and gives exactly the planned force ``F*``."""
    return np.zeros(ocp.nw)


def warm_start(ocp: OCP, demo_w: np.ndarray) -> np.ndarray:
    """A demonstration's robot torque weights, with no correction of this problem's own ``F*`` (the
    demonstration's correction belongs to another human's force)."""
    nb, nc = ocp.Phi.shape[1], len(ocp.channels)
    W = np.asarray(demo_w, dtype=float).reshape(nb, -1)[:, :nc].copy()  # a contact problem: the torques' only
    force = ocp.plant.layout.force
    if force.stop > force.start:  # the penalty coupling's last two channels: the force's correction
        W[:, -2:] = 0.0
    return W.reshape(-1)
