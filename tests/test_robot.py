"""The robot controller (eq. 8, issue 4) after the human assistance prediction (eq. 7), both from the
cold start with method ``std``: the two agents stay together, the robot gives the planned force, the
executed human stands and both agents end still; and the saved solution file passes an independent
re-simulation with Pinocchio (``pin.aba`` step by step, not ``pinsts.dynamics``)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from sts_criteria import STILL, assert_stands, limit_violation_deg, rms, whole_body_com_x, worst_limit

from pinsts.models import human, robot
from pinsts.plan import plan
from pinsts.solution import load, save
from pinsts.tasks.human import Situation

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
GAP_MAX = 0.01  # m, robot end-effector to simulated human hand, every knot
FORCE_RTOL = 0.10  # RMS of F' - F* relative to the RMS of F*


def _planned(situation: Situation, folder) -> tuple:
    p = plan(situation, "std")
    path = save(folder / "solution.npz", p.to_solution())
    return p, load(path)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    return _planned(Situation(75.0, 1.75, (1.0, 1000.0, 10.0)), tmp_path_factory.mktemp("robot"))


def hand_and_end_effector(s):
    """World (x, y, z) of the human's hand (K, 3) and of the robot's end-effector (K, 3), by forward
    kinematics of each agent's own model (the robot's placed by the file's ``robot_base``)."""
    h, r = human(s.mass, s.height), robot(s.meta["base_distance"])
    base = pin.SE3(s.robot_base)
    dh, dr = h.model.createData(), r.model.createData()
    hand, ee = [], []
    for qh, qr in zip(s.executed_human_q, s.robot_q):
        pin.framesForwardKinematics(h.model, dh, qh)
        pin.framesForwardKinematics(r.model, dr, qr)
        hand.append(dh.oMf[h.tip].translation.copy())
        ee.append(base.act(dr.oMf[r.tip].translation))
    return np.array(hand), np.array(ee)


def check_plan(p, s, label: str) -> None:
    """Issue 4's criteria on a plan and its (reloaded) solution file."""
    assert p.human.converged, f"{label}: human {p.human.status} after {p.human.iterations} iterations"
    assert p.robot.converged, f"{label}: robot {p.robot.status} after {p.robot.iterations} iterations"
    hand, ee = hand_and_end_effector(s)
    gap = np.linalg.norm(hand - ee, axis=1)
    assert gap[0] < 1e-6, f"{label}: the robot does not start on the hand ({gap[0]:.2e} m)"
    assert gap.max() <= GAP_MAX, (
        f"{label}: end-effector {100 * gap.max():.2f} cm from the hand at step {gap.argmax()}"
    )
    rel = rms(s.robot_force - s.force) / rms(s.force)
    assert rel <= FORCE_RTOL, f"{label}: F' differs from F* by {100 * rel:.1f}% RMS"
    h, r = human(s.mass, s.height), robot(s.meta["base_distance"])
    assert_stands(h, s.executed_human_q, s.executed_human_v, f"{label}, executed human")
    speed = np.abs(s.robot_v[-1]).max()
    assert speed < STILL, f"{label}: robot joint at {speed:.4f} rad/s at T"
    excess = limit_violation_deg(r, s.robot_q)
    assert excess <= 1.0, (
        f"{label}: robot joint limits exceeded by {excess:.2f} deg ({worst_limit(r, s.robot_q)})"
    )
    heel, toe = r.support
    com = whole_body_com_x(r, s.robot_q[-1])
    assert heel <= com <= toe, f"{label}: robot CoM x {com:.3f} m outside its support [{heel:.3f}, {toe:.3f}]"


def test_plan_meets_the_criteria(planned):
    p, s = planned
    check_plan(p, s, "75 kg, 1.75 m, R = (1, 1000, 10)")


# --- independent re-simulation of the file ---------------------------------------------------------


def simulate(model, frame, q0, v0, tau, force, damping, dt):
    """Semi-implicit Euler with pin.aba: a = ABA(q, v, tau - b v + J^T f), v+ = v + dt a, q+ = q + dt v+.

    ``force`` (T, 2): the (x, z) force at ``frame`` in the model's own world frame [N]."""
    data = model.createData()
    Q, V = [np.array(q0, dtype=float)], [np.array(v0, dtype=float)]
    for t in range(len(tau)):
        q, v = Q[-1], V[-1]
        J = pin.computeFrameJacobian(model, data, q, frame, WORLD)[[0, 2]]
        a = pin.aba(model, data, q, v, tau[t] - damping * v + J.T @ force[t])
        v = v + dt * a
        Q.append(q + dt * v)
        V.append(v)
    return np.array(Q), np.array(V)


def one_step_errors(model, frame, Q, V, tau, force, damping, dt) -> float:
    """Largest error of one step taken from each stored state (no accumulation)."""
    worst = 0.0
    for t in range(len(tau)):
        q1, v1 = simulate(model, frame, Q[t], V[t], tau[t : t + 1], force[t : t + 1], damping, dt)
        worst = max(worst, np.abs(q1[1] - Q[t + 1]).max(), np.abs(v1[1] - V[t + 1]).max())
    return worst


def robot_frame_force(s) -> np.ndarray:
    """-F' on the robot's end-effector, expressed in the robot's base frame (T, 2): the base is turned
    by pi about z, so a world (x, z) vector (fx, fz) reads (-fx, fz) there; -F' reads (F'x, -F'z)."""
    return np.stack([s.robot_force[:, 0], -s.robot_force[:, 1]], axis=1)


def test_file_records_the_integrator_and_damping(planned):
    _, s = planned
    m = s.meta
    assert m["integrator"].startswith("semi-implicit Euler")
    assert m["dt"] > 0 and min(m["human_damping"]) >= 0 and m["robot_damping"] >= 0
    assert len(m["human_damping"]) == 5
    assert np.allclose(s.time, m["dt"] * np.arange(s.T + 1))
    assert np.allclose(s.robot_base, robot(m["base_distance"]).base.homogeneous)


def test_file_prediction_resimulates(planned):
    """(i) human_q, human_v from human_tau and force at the hand: every single step reproduces to rounding
    (1e-10), and the free replay from the first state follows the file. The free replay's drift is the
    open-loop instability amplifying rounding (about 1.4x per step): the file was made by the compiled
    core (pinsts.core), whose arithmetic is not this replay's to the last bit (measured 6e-6 rad; the
    Python path's own rollout, the same operations as this replay, reproduces it to 1e-8)."""
    _, s = planned
    m, h = s.meta, human(s.mass, s.height)
    args = (s.human_tau, s.force, m["human_damping"], m["dt"])
    assert one_step_errors(h.model, h.tip, s.human_q, s.human_v, *args) < 1e-10
    Q, V = simulate(h.model, h.tip, s.human_q[0], s.human_v[0], *args)
    assert np.abs(Q - s.human_q).max() < 1e-3 and np.abs(V - s.human_v).max() < 1e-2


def test_file_executed_motion_resimulates_agent_by_agent(planned):
    """(ii) the executed human under robot_force, (iii) the robot under -robot_force at its end-effector,
    each agent on its own Pinocchio model. Every single step reproduces to rounding (1e-10); the free
    replay over the whole motion drifts: it replays the robot's feedback torques (its Cartesian
    spring-damper to the hand) open loop, which amplifies the rounding differences between one coupled
    and two separate ABA passes (measured 6e-5 rad at most over 2 s; the coupled replay below, with
    the same torques, reproduces the file to 1e-8)."""
    _, s = planned
    m, h, r = s.meta, human(s.mass, s.height), robot(s.meta["base_distance"])
    dt, bh, br = m["dt"], m["human_damping"], m["robot_damping"]
    cases = {
        "executed human": (
            h,
            s.executed_human_q,
            s.executed_human_v,
            s.executed_human_tau,
            s.robot_force,
            bh,
        ),
        "robot": (r, s.robot_q, s.robot_v, s.robot_tau, robot_frame_force(s), br),
    }
    for label, (agent, Qs, Vs, tau, force, b) in cases.items():
        err = one_step_errors(agent.model, agent.tip, Qs, Vs, tau, force, b, dt)
        assert err < 1e-10, f"{label}: one step off by {err:.2e}"
        Q, V = simulate(agent.model, agent.tip, Qs[0], Vs[0], tau, force, b, dt)
        assert np.abs(Q - Qs).max() < 1e-3 and np.abs(V - Vs).max() < 1e-2, label


def test_file_executed_motion_resimulates_coupled(planned):
    """(ii) and (iii) together, both agents in one model joined with pin.appendModel (built here), the
    force +F' at the hand and -F' at the end-effector: every step from the file's own state reproduces the
    next to 1e-10, and the free replay follows the file (its drift: the open-loop amplification of the
    rounding differences between the compiled core and this replay, as in the human's replay above)."""
    _, s = planned
    m, h, r = s.meta, human(s.mass, s.height), robot(s.meta["base_distance"])
    rm = pin.Model(r.model)
    for i in range(len(rm.frames)):
        f = rm.frames[i]
        f.name = "R_" + f.name
        rm.frames[i] = f
    for j in range(len(rm.names)):
        rm.names[j] = "R_" + rm.names[j]
    model = pin.appendModel(h.model, rm, 0, pin.SE3(s.robot_base))
    data = model.createData()
    hand, ee = model.getFrameId("hand"), model.getFrameId("R_end_effector")
    b = np.concatenate([np.asarray(m["human_damping"]), np.full(5, m["robot_damping"])])
    tau = np.hstack([s.executed_human_tau, s.robot_tau])
    q, v = (
        np.concatenate([s.executed_human_q[0], s.robot_q[0]]),
        np.concatenate([s.executed_human_v[0], s.robot_v[0]]),
    )
    def step(q, v, t):
        pin.computeJointJacobians(model, data, q)
        J_hand = pin.getFrameJacobian(model, data, hand, WORLD)[[0, 2]]
        J_ee = pin.getFrameJacobian(model, data, ee, WORLD)[[0, 2]]
        F = s.robot_force[t]
        a = pin.aba(model, data, q, v, tau[t] - b * v + J_hand.T @ F - J_ee.T @ F)
        v = v + m["dt"] * a
        return q + m["dt"] * v, v

    Qs, Vs = np.hstack([s.executed_human_q, s.robot_q]), np.hstack([s.executed_human_v, s.robot_v])
    one_step = max(np.abs(np.concatenate(step(Qs[t], Vs[t], t)) - np.concatenate([Qs[t + 1], Vs[t + 1]])).max()
                   for t in range(s.T))
    assert one_step < 1e-10, one_step
    Q, V = [q], [v]
    for t in range(s.T):
        q, v = step(q, v, t)
        Q.append(q)
        V.append(v)
    Q, V = np.array(Q), np.array(V)
    assert np.abs(Q - Qs).max() < 1e-3 and np.abs(V - Vs).max() < 1e-2


def test_cold_start_gives_the_planned_force_and_the_human_executes_its_prediction(planned):
    """F' = F* + Psi w_F: at zero weights the robot gives exactly F*, so the simulated human, driven by
    its predicted torques, moves exactly as predicted (no projection error for it to amplify)."""
    from pinsts.ilqr import Solver
    from pinsts.tasks.robot import cold_start

    p, _ = planned
    X, U = Solver(p.robot_ocp).rollout(cold_start(p.robot_ocp))
    assert np.abs(U[:, 10:] - p.human.U[:, 5:]).max() < 1e-12
    assert np.abs(X[:, :5] - p.human.X[:, :5]).max() < 1e-9
    assert np.abs(X[:, 10:15] - p.human.X[:, 5:]).max() < 1e-9


def test_imitation_target_moves_another_bodys_robot_motion_onto_this_hand(planned):
    """A demonstration made with a taller, heavier human: its robot angles, imitated as they are, would
    hold the end-effector centimetres off this human's hand; the retargeted target keeps only the
    demonstration's own deviation from its hand (here a known 0.01 rad wobble)."""
    from pinsts.tasks.robot import hand_path, imitation_target, robot_motion_along

    p, s = planned
    h, r = human(s.mass, s.height), robot(s.meta["base_distance"])
    demo_h = human(95.0, 1.95)
    Q_H = s.human_q
    wobble = 0.01 * np.sin(np.linspace(0.0, 2.0 * np.pi, len(Q_H)))[:, None] * np.array([0, 0, 1, 1, 1])
    demo_Q_R = robot_motion_along(r, demo_h, Q_H) + wobble

    def miss(Q_R):  # world end-effector to this human's hand, every knot [m]
        data = r.model.createData()
        ee = []
        for q in Q_R:
            pin.framesForwardKinematics(r.model, data, q)
            ee.append(r.base.act(data.oMf[r.tip].translation)[[0, 2]])
        return np.linalg.norm(np.array(ee) - hand_path(h, Q_H), axis=1).max()

    target = imitation_target(r, robot_motion_along(r, h, Q_H), demo_h, Q_H, demo_Q_R)
    assert np.abs(target - robot_motion_along(r, h, Q_H) - wobble).max() < 1e-9
    assert miss(demo_Q_R) > 0.05, "the two bodies' hands should be far apart for this test to mean anything"
    assert miss(target) < 0.02  # the wobble alone: 0.01 rad on a ~1 m arm
    assert miss(robot_motion_along(r, h, Q_H)) < 1e-6


# --- subjects across the experiment ranges (slow) --------------------------------------------------


def _subjects(n: int = 6, seed: int = 4):
    rng = np.random.default_rng(seed)
    return [
        Situation(
            round(float(rng.uniform(60, 100)), 1),
            round(float(rng.uniform(1.6, 2.0)), 3),
            tuple(round(float(10 ** rng.uniform(0, 4)), 1) for _ in range(3)),
        )
        for _ in range(n)
    ]


SUBJECTS = _subjects()


@pytest.mark.slow
@pytest.mark.parametrize(
    "situation",
    SUBJECTS,
    ids=[f"{s.mass:g}kg-{s.height:g}m-R{'-'.join(f'{r:g}' for r in s.weights)}" for s in SUBJECTS],
)
def test_subjects_meet_the_criteria(situation, tmp_path):
    p, s = _planned(situation, tmp_path)
    check_plan(p, s, f"{situation.mass:g} kg, {situation.height:g} m, R = {situation.weights}")
