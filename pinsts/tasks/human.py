"""Human assistance prediction (paper Section III-B-1, eq. 7).

Decision: the human's joint torques ``tau`` (5) and the assistive force ``F`` (2, world frame, on the
hand), each a sum of ``n_basis`` control primitives (5 RBFs by default). The cost ``c_H``::

    c_H = effort      sum_t dt ( sum_j r0 R_j tau_j^2 + wF ||F||^2 )        R = disability
        + upright     W ||(phi_shank, phi_thigh, phi_trunk)(T)||^2          standing: segments vertical
        + still       W ||v(T)||^2                                          ... and still
        + com         W hinge^2(CoM_x(T) outside the foot support)
        + limits      W sum_t dt hinge^2(q_t outside the joint ranges)
        + reach       W sum_t dt hinge^2(|p_hand - p_shoulder_robot| outside [rho0, rho1] L_arm_robot)
        + between     W sum_t dt hinge^2(p_hand outside the space between the agents)
        + hand_speed  W sum_t dt ||pdot_hand||^2
        + arms        W sum_t dt ||(v_shoulder, v_elbow)||^2                arms held

each term by its name in the cost (``cost.Cost``), each W that term's weight in ``HumanWeights``
(``effort``'s is the pair (r0, wF)).

The last terms are ours: the robot holds the hands, so they must stay within its reach (a ring around
the robot's shoulder where it first takes the hands, at most 0.9 of its arm length, in front of the robot's base by
``chest_clearance`` and no higher than that shoulder), weighted as nearly a constraint (``reach``
3e5): without it the predicted arms swing freely (over the head and back) to help the trunk, a motion
no assisting robot could follow. A held hand moves smoothly (``hand_speed``): a large initial pull
would fling the arms up faster than any robot arm could follow. The held arms' speed is penalised
(``arms``, weight 1): the paper is silent on how they may move, and with them free the problem has many
near-equal optima (arm swings that trade shoulder torque for robot force) along which Gauss-Newton
crawls.

``R = (R_ankle, R_knee, R_hip)``; shoulder and elbow keep a fixed R = ``r_arm`` = 100. A high R_j makes that joint's torque
expensive, and the optimum shifts the effort to the robot's force.

``r_arm = 100`` is ours too (the paper is silent on the arms' effort). It reads as effort normalised by
strength: arm joints are several times weaker than healthy leg joints, so a person pulled up by the
hands lets the pull go through the arms rather than pulling with them; with it the arms' torque and
the robot's force no longer trade almost freely. The weights and the measurements that set them
(``r_arm``, ``upright`` 6e3, ``reach`` 3e5, ``arms``) are in docs/design.md, "The human problem's
weights".

Sitting posture (t = 0, at rest): shank vertical, thigh horizontal, trunk upright, upper arms 10 deg
below horizontal and forearms 10 deg above, reaching forward to where the robot holds the hands:
q0 = (0, -90, 90, 100, -20) deg. The chair is not in the dynamics: t = 0 is the instant of seat-off.

Control law: ``tau_t = g(q_t) + (Psi w)_t`` by default, i.e. the primitives shape the torque on top of
the posture-holding gravity torque (``gravity_feedforward=True``). The open-loop sit-to-stand rollout is
unstable (docs/design.md); holding the current posture against gravity removes the exponential
divergence from the shooting problem while the cost still penalises the whole applied torque.
``gravity_feedforward=False`` gives the paper's plain ``u = Psi w``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..backend import choose
from ..control import ControlLaw
from ..cost import Cost
from ..ilqr import OCP, ILQRResult, Settings, Solver, solve
from ..kinematics import PLANAR, Workspace
from ..models import Agent, check_damping, human_plant
from ..primitives import basis
from ..scene import Scene
from ..situation import PLANNING_HEIGHT, PLANNING_MASS, PLANNING_R, Situation  # noqa: F401  (re-exported)
from .costs import (
    BoxPenalty,
    ComOverSupport,
    ControlRegularisation,
    FrameInAnnulus,
    FrameInBox,
    FrameSpeed,
    StateTarget,
)
from .robot import initial_robot_posture, robot_shoulder

SITTING_DEG = (0.0, -90.0, 90.0, 100.0, -20.0)


@dataclass(frozen=True)
class HumanWeights:
    """The weight of each term of c_H, by the name of the term it weighs (``human_problem``)."""

    effort: tuple[float, float] = (1e-4, 2e-4)  # torque r0 [1/(N m)^2 s] (times R_j), force [1/N^2 s]
    upright: float = 6e3  # final segment angles [1/rad^2] (ours since r_arm = 100: module docstring)
    still: float = 1e3  # final joint speeds [1/(rad/s)^2]
    com: float = 1e4  # final CoM outside the support [1/m^2]
    limits: float = 1e4  # joint ranges [1/(rad^2 s)]
    reach: float = 3e5  # hand outside the robot's reach [1/(m^2 s)] (ours: module docstring)
    between: float = 1e3  # hand outside the space between the agents [1/(m^2 s)]
    hand_speed: float = 50.0  # hand speed [1/((m/s)^2 s)]: the robot holds it
    arms: float = 1.0  # shoulder and elbow speeds [1/((rad/s)^2 s)] (ours, see the module); 0: no term


@dataclass(frozen=True)
class HumanTask:
    """Settings of the human assistance prediction problem (defaults documented in the module); the
    horizon, time step, damping and the robot's place are the ``Scene``'s."""

    n_basis: int = 5
    basis: str = "rbf"
    gravity_feedforward: bool = True  # tau = g(q) + Psi w; False: the paper's plain tau = Psi w
    r_arm: float = 100.0  # the fixed R of shoulder and elbow (ours: module docstring)
    limit_margin_deg: float = 2.0  # the joint-range penalty starts this far inside each range [deg]
    reach: float = 0.9  # farthest hand from the robot's shoulder, fraction of its arm length
    reach_min: float = 0.0  # nearest
    chest_clearance: float = 0.2  # hands at least this far in front of the robot's trunk [m]
    sitting_deg: tuple[float, ...] = SITTING_DEG
    weights: HumanWeights = HumanWeights()


def robot_reach(h: Agent, task: HumanTask, scene: Scene) -> tuple[np.ndarray, float]:
    """World (x, z) of the robot's shoulder [m] where it first holds the human's sitting hand, and
    the robot's arm length [m]."""
    r = scene.robot()
    data = h.model.createData()
    pin.framesForwardKinematics(h.model, data, np.radians(task.sitting_deg))
    hand = data.oMf[h.tip].translation[[0, 2]]
    q = initial_robot_posture(r, hand)
    return robot_shoulder(r, q), r.arm


def sitting_state(task: HumanTask = HumanTask()) -> np.ndarray:
    """x0 (10,): the sitting posture at rest."""
    return np.concatenate([np.radians(task.sitting_deg), np.zeros(5)])


def human_problem(
    situation: Situation, task: HumanTask = HumanTask(), scene: Scene = Scene(), agent: Agent | None = None
) -> OCP:
    """The OCP of eq. (7) for one situation (``agent``: the situation's body, if the caller has it)."""
    h = agent or scene.human(situation.mass, situation.height)
    check_damping(h, scene.human_joint_damping)
    plant = human_plant(h, scene.dt)
    nv, nx = plant.nv, plant.nx
    W = task.weights
    R = np.array([*situation.weights, task.r_arm, task.r_arm])
    r0, w_force = W.effort
    effort = np.concatenate([r0 * R, [w_force, w_force]])  # per control channel
    # absolute angles of shank, thigh, trunk = cumulative sums of the joint angles
    S_up = np.zeros((3, nx))
    S_up[:, :3] = np.tril(np.ones((3, 3)))
    S_still = np.hstack([np.zeros((nv, nv)), np.eye(nv)])
    S_q = np.hstack([np.eye(nv), np.zeros((nv, nv))])
    model = h.model
    # the penalty starts a margin inside each range, so that the optimum's small trade-off violations
    # stay inside the true range
    margin = np.radians(task.limit_margin_deg)
    lower, upper = model.lowerPositionLimit + margin, model.upperPositionLimit - margin
    heel, toe = h.support
    shoulder, arm = robot_reach(h, task, scene)
    front = np.array([scene.base_distance - task.chest_clearance, shoulder[1]])
    items = [
        ("effort", ControlRegularisation(), effort),
        ("upright", StateTarget(S_up, np.zeros(3)), W.upright),
        ("still", StateTarget(S_still, np.zeros(nv)), W.still),
        ("com", ComOverSupport(model, slice(0, nv), heel, toe), W.com),
        ("limits", BoxPenalty(S_q, lower, upper), W.limits),
        ("reach", FrameInAnnulus(h.tip, shoulder, task.reach_min * arm, task.reach * arm), W.reach),
        ("between", FrameInBox(h.tip, np.array([-np.inf, 0.0]), front), W.between),
        ("hand_speed", FrameSpeed(h.tip), W.hand_speed),
    ]
    if W.arms > 0:
        items.append(("arms", StateTarget(S_still[3:], np.zeros(2), knots=slice(1, None), running=True), W.arms))
    law = ControlLaw(gravity=np.ones(nv)) if task.gravity_feedforward else ControlLaw()
    return OCP(
        plant=plant,
        x0=sitting_state(task),
        Phi=basis(task.basis, scene.T, task.n_basis),
        channels=tuple(range(plant.nu)),
        cost=Cost(tuple(items), scene.dt),
        law=law,
    )


def cold_start(ocp: OCP) -> np.ndarray:
    """The situation-independent cold start, the same for every method: hold the sitting posture.

    With the gravity feed-forward these are zero weights; without it, the weights whose torques best
    match the gravity torques at the sitting posture (zero force).
    """
    nb, nc = ocp.Phi.shape[1], len(ocp.channels)
    if ocp.law.gravity is not None:
        return np.zeros(nb * nc)
    nv = ocp.plant.nv
    g = pin.computeGeneralizedGravity(ocp.plant.model, ocp.plant.create_data(), ocp.x0[:nv])
    target = np.zeros((ocp.T, nc))
    for c, ch in enumerate(ocp.channels):
        if ch < nv:
            target[:, c] = g[ch]
    W, *_ = np.linalg.lstsq(ocp.Phi, target, rcond=None)
    return W.reshape(-1)


def inertial_torques(agent: Agent, Q: np.ndarray, dt: float, F: np.ndarray) -> np.ndarray:
    """Torques (T, 5) beyond gravity and damping that move ``agent`` along the joint angles Q (T+1, 5)
    under the hand force F (T, 2): ``M(q) a + C(q, v) v - J(q)^T F``, with v and a the finite
    differences of Q that the semi-implicit Euler step integrates exactly."""
    data = agent.model.createData()  # one workspace for the torques and the hand's Jacobian
    tau, _ = choose().motion_torques(agent.model, Q, dt, data)
    T = len(tau)
    J = Workspace(agent.model, data, choose()).kinematics(Q[:T], [agent.tip]).J[agent.tip]
    return tau - np.einsum("tcj,tc->tj", J[:, PLANAR], F)


def replay(demo, task: HumanTask = HumanTask(), scene: Scene = Scene()) -> tuple[Agent, np.ndarray, np.ndarray]:
    """A demonstration's human motion re-simulated from its weights: its body, X (T+1, 10), U (T, 7)."""
    body = scene.human(demo.situation.mass, demo.situation.height)
    X, U = Solver(human_problem(demo.situation, task, scene, agent=body)).rollout(demo.human_w)
    return body, X, U


def warm_start(ocp: OCP, demo, agent: Agent, task: HumanTask = HumanTask(), scene: Scene = Scene()) -> np.ndarray:
    """A demonstration's weights as a warm start for this body (our choice; the paper copies them).

    For the demonstration's own body these are its weights. For another body (Experiment 2) the
    same torques would not make the same motion: a light forearm spins where a heavy one was held
    (measured: joints turning several times over, initial costs 1e6). So we keep the demonstration's
    force and motion and correct its torques by the difference of the two bodies' inertial torques
    along its motion: ``w += Psi^+ (tau_this - tau_demo)``, with ``tau = M a + C v - J^T F``
    (``inertial_torques``; gravity is the control law's own). The motion is the demonstration's own,
    re-simulated from its weights: the projected joint angles of eq. (12) are smooth enough to imitate
    but their finite-difference accelerations are not its accelerations (measured on Experiment 2 with
    ``combined``: median initial cost 427 -> 298, mean iterations 77 -> 67).

    A plan takes it from its ``pinsts.neighbour.Neighbour``, which replays the demonstration once.
    """
    w = np.array(demo.human_w, dtype=float)
    if same_body(demo.situation, agent):
        return w
    demo_body, X, U = replay(demo, task, scene)
    return retarget(ocp, w, demo_body, X[:, ocp.plant.layout.human_q], U[:, ocp.plant.layout.force], agent)


def same_body(situation: Situation, agent: Agent) -> bool:
    """Whether ``agent`` is the body of ``situation`` (same mass and height): a warm start from it
    needs no retargeting."""
    return (situation.mass, situation.height) == (agent.anthro.mass, agent.anthro.height)


def retarget(
    ocp: OCP, w: np.ndarray, demo_body: Agent, Q: np.ndarray, F: np.ndarray, agent: Agent,
    demo_torques: np.ndarray | None = None,
) -> np.ndarray:
    """The weights w (nw,) of a demonstration of ``demo_body``, corrected for ``agent`` along the
    demonstration's motion, joint angles Q (T+1, 5) [rad] under the hand force F (T, 2) [N]:
    ``w + Psi^+ (tau_agent - tau_demo)`` on the torque channels (``warm_start``). ``demo_torques``:
    ``inertial_torques(demo_body, Q, dt, F)`` if already computed (``neighbour.Neighbour`` keeps it)."""
    nb, nc = ocp.Phi.shape[1], len(ocp.channels)
    W = np.array(w, dtype=float).reshape(nb, nc)
    torques = ocp.plant.layout.human_tau  # the problem decides every control, in order (channels = range(nu))
    if demo_torques is None:
        demo_torques = inertial_torques(demo_body, Q, ocp.plant.dt, F)
    dtau = inertial_torques(agent, Q, ocp.plant.dt, F) - demo_torques
    W[:, torques] += np.linalg.lstsq(ocp.Phi, dtau, rcond=None)[0]
    return W.reshape(-1)


def solve_human(
    situation: Situation,
    task: HumanTask = HumanTask(),
    scene: Scene = Scene(),
    w0: np.ndarray | None = None,
    extra: Cost | None = None,
    settings: Settings = Settings(),
    callback=None,
) -> tuple[OCP, ILQRResult]:
    """Build and solve eq. (7); ``w0=None`` means the cold start, ``extra`` an added cost (imitation)."""
    ocp = human_problem(situation, task, scene)
    result = solve(ocp, cold_start(ocp) if w0 is None else w0, extra, settings, callback)
    return ocp, result
