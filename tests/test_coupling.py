"""The robot problem's contact coupling (issue 33: ``RobotTask(coupling="contact")``, the closed chain of
``pinsts.contact`` as the problem's plant; the Python reference here, the core's twin in test_chain_core).

Each claim against an independent computation: the rollout holds hand and gripper together (the
projected step: docs/design.md, "The closed chain"), the step, force and law Jacobians the problem uses
against central differences at a loaded knot, the problem's whole linearisation against differences of
its residuals in the weights, the force it reports against the chain's own, a solve that converges
with the person standing, and the compiled backend running the problem on the core."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from helpers import numdiff, relative_error

from pinsts.backend import COMPILED, PythonProblem
from pinsts.backend.compiled import CompiledChainProblem, CompiledProblem
from pinsts.contact import ChainPlant, dynamics, hand_force, hand_moment
from pinsts import core
from pinsts.core import available
from pinsts.errors import PinstsError
from pinsts.ilqr import Solver, solve
from pinsts.outcome import assess
from pinsts.scene import Scene
from pinsts.situation import Situation
from pinsts.tasks.human import cold_start as human_cold_start
from pinsts.tasks.human import human_problem
from pinsts.tasks.robot import RobotTask, cold_start, robot_motion_along, robot_problem

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
GAP_MAX = 1e-4  # m: the bound on hand to gripper at every knot
SLIP_MAX = 1e-3  # m/s: on their relative velocity
DERIVATIVE_RTOL = 1e-6  # the step's Jacobians agree with central differences to 1e-9..1e-10 (test_contact)


@pytest.fixture(scope="module")
def setting(contact_setting):
    """(human agent, human OCP, its std solution, the contact OCP, the penalty OCP) for 80 kg, 1.8 m,
    R = (1, 1, 1) (conftest's ``contact_setting``)."""
    return contact_setting


def loop_error(plant, X):
    """Gap [m] and relative velocity [m/s] (K,) of the human's hand and the robot's end-effector at each
    knot of X (K, nx), by Pinocchio's frame kinematics."""
    model, data, nv = plant.model, plant.model.createData(), plant.nv
    hand, ee = plant.force_points[0][0], plant.force_points[1][0]
    gap, slip = [], []
    for x in X:
        pin.forwardKinematics(model, data, x[:nv], x[nv:])
        pin.updateFramePlacements(model, data)
        gap.append(np.linalg.norm(data.oMf[hand].translation - data.oMf[ee].translation))
        slip.append(np.linalg.norm(pin.getFrameVelocity(model, data, hand, WORLD).linear - pin.getFrameVelocity(model, data, ee, WORLD).linear))
    return np.array(gap), np.array(slip)


def perturbed_weights(ocp, scale=2.0, seed=0):
    return cold_start(ocp) + np.random.default_rng(seed).normal(0.0, scale, ocp.nw)


def test_the_contact_problem_is_the_closed_chain_with_the_robots_torques_its_decision(setting):
    _, _, _, contact, penalty = setting
    assert isinstance(contact.plant, ChainPlant) and contact.plant.chain.projection
    assert contact.plant.nu == 10 and contact.plant.nx == 22
    assert contact.channels == tuple(range(5, 10))  # the robot's torques, no force channel
    names = [name for name, _, _ in contact.cost.items]
    assert "force" in names and "together" not in names and "track" in names
    assert penalty.plant.nu == 12  # the default stays the paper's coupling


@pytest.mark.parametrize("scale", [0.0, 3.0], ids=["cold start", "perturbed"])
def test_the_rollout_holds_hand_and_gripper_together_at_every_knot(setting, scale):
    """The projected step closes the loop at every knot (to ~1e-12 m), however far the weights push the
    robot; the same rollout's raw Euler step would leave tens of mm/s (bench_chain_integrator)."""
    contact = setting[3]
    problem = PythonProblem(contact)
    X, _ = problem.rollout(perturbed_weights(contact, scale))
    assert np.all(np.isfinite(X))
    gap, slip = loop_error(contact.plant, X)
    assert gap.max() < GAP_MAX, f"hand and gripper {gap.max() * 1e3:.4f} mm apart at knot {gap.argmax()}"
    assert slip.max() < SLIP_MAX, f"relative velocity {slip.max() * 1e3:.4f} mm/s at knot {slip.argmax()}"


def loaded_knot(setting):
    """(x, u) of the perturbed rollout's knot of largest interaction force, and that force [N]."""
    contact = setting[3]
    plant, problem = contact.plant, PythonProblem(contact)
    X, U = problem.rollout(perturbed_weights(contact, 3.0))
    F = plant.force(plant.create_data(), X[:-1], U)
    t = int(np.argmax(np.linalg.norm(F, axis=1)))
    return X[t], U[t], np.linalg.norm(F[t])


def test_the_problems_step_force_and_law_jacobians_match_central_differences(setting):
    contact = setting[3]
    plant, law = contact.plant, contact.law
    x, u, F = loaded_knot(setting)
    assert F > 50.0  # a loaded state
    data, fd = plant.create_data(), plant.create_data()
    A, B = plant.derivatives(data, x[None], u[None])
    _, F_x, F_u = plant.force_derivatives(data, x[None], u[None])
    Kx, KF = law.jacobians(plant, data, x[None], u[None][:, :], None)

    def law_torque(y):
        v = np.zeros(plant.nu)
        law.apply(plant, fd, y, v)
        return v

    for name, exact, fun, at in (
        ("A", A[0], lambda y: plant.step(fd, y, u), x),
        ("B", B[0], lambda w: plant.step(fd, x, w), u),
        ("dF/dx", F_x[0], lambda y: plant.force(fd, y[None], u[None])[0], x),
        ("dF/du", F_u[0], lambda w: plant.force(fd, x[None], w[None])[0], u),
        ("law dtau/dx", Kx[0], law_torque, x),
    ):
        err = relative_error(exact, numdiff(fun, at))
        assert err < DERIVATIVE_RTOL, f"{name} differs from central differences by {err:.1e} (|F| = {F:.0f} N)"
    assert KF.shape == (1, plant.nu, 0)


def test_the_problems_linearisation_matches_differences_of_its_residuals_in_the_weights(setting):
    """Jw (the sensitivities through the chain, the law and every term, the force's included) times a
    direction against central differences of the stacked residuals along it."""
    contact = setting[3]
    problem = PythonProblem(contact)
    w = perturbed_weights(contact, 1.0, seed=3)
    ev = problem.evaluate(w)
    Su, Uw, residuals = problem.linearise(ev.X, ev.U)
    _, _, Jw, r = problem.gauss_newton(Su, Uw, residuals)
    np.testing.assert_allclose(r, ev.r, rtol=1e-12, atol=1e-14)
    rng = np.random.default_rng(4)
    for _ in range(2):
        d = rng.normal(size=contact.nw)
        h = 1e-5
        fd = (problem.evaluate(w + h * d).r - problem.evaluate(w - h * d).r) / (2 * h)
        err = relative_error(Jw @ d, fd)
        assert err < 1e-5, f"the linearisation's Jw d differs from central differences by {err:.1e}"


def test_the_force_the_problem_reports_is_the_chains(setting):
    """The ``force`` term's residual plus F* is ``contact.hand_force`` of the constraint's wrench at each
    step (test_contact checks that force against each agent's own dynamics)."""
    h, _, hres, contact, _ = setting
    plant, problem = contact.plant, PythonProblem(contact)
    X, U = problem.rollout(perturbed_weights(contact, 1.0))
    term = dict((name, term) for name, term, _ in contact.cost.items)["force"]
    F = term.residual(None, X, U, False).r + hres.U[:, 5:]
    cd = plant.chain.create_data()
    nv = plant.nv
    for t in (0, 30, 60, 99):
        _, lam = dynamics(plant.chain, cd, X[t, :nv], X[t, nv:], U[t])
        np.testing.assert_allclose(F[t], hand_force(cd, lam), rtol=1e-12, atol=1e-9)


def test_a_solve_converges_with_the_person_standing_and_the_loop_closed(setting):
    _, _, hres, contact, _ = setting
    res = Solver(contact, backend="python").solve(cold_start(contact))
    assert res.converged, f"{res.status} after {res.iterations} iterations"
    out = assess(hres, res)
    assert out.ok, out.reasons
    gap, slip = loop_error(contact.plant, res.X)
    assert gap.max() < GAP_MAX and slip.max() < SLIP_MAX
    F = contact.plant.force(contact.plant.create_data(), res.X[:-1], res.U)
    rms = np.sqrt(np.mean(np.sum((F - hres.U[:, 5:]) ** 2, axis=1)))
    assert rms < 10.0, f"the chain's force is {rms:.1f} N RMS from the predicted F*"


@pytest.mark.skipif(not available(), reason="the compiled core is not built")
def test_the_compiled_backend_runs_the_contact_problem_on_the_core(setting, capsys, monkeypatch):
    """Its own problem (the chain's twin: tests/test_chain_core.py), nothing said on stderr; the plain
    compiled problem, which takes a Pinocchio Plant, refuses it in one line."""
    contact = setting[3]
    monkeypatch.setattr(core, "_said", set())  # as in a fresh process
    problem = COMPILED.problem(contact)
    assert type(problem) is CompiledChainProblem and problem.program is not None
    assert capsys.readouterr().err == ""
    with pytest.raises(PinstsError, match="CompiledChainProblem") as info:
        CompiledProblem(contact)
    assert "\n" not in str(info.value)


def test_an_unknown_coupling_is_a_one_line_error():
    with pytest.raises(PinstsError, match="coupling") as info:
        RobotTask(coupling="spring")
    assert "\n" not in str(info.value)


def test_pinsts_solve_with_the_contact_coupling_writes_the_chains_force_and_says_so(tmp_path):
    """End to end: ``--coupling contact`` plans with the closed chain (learning from the shipped penalty
    library); the file says so, holds the chain's force at each step (``test_the_force_the_problem_
    reports_is_the_chains``) and a hand and gripper together at every knot, recomputed here from the
    file's arrays alone (the penalty coupling's plant: the same two chains, no grip joint)."""
    from helpers import run_cli

    from pinsts.models import coupled_plant
    from pinsts.solution import load

    out = tmp_path / "contact.npz"
    run = run_cli("solve", "--mass", "80", "--height", "1.8", "--weights", "1,1,1", "--method", "combined",
                  "--coupling", "contact", "--output", str(out), "--json")
    assert run.returncode == 0, run.stderr
    s = load(out)
    assert s.meta["coupling"] == "contact" and s.meta["robot_task"]["coupling"] == "contact"
    assert json.loads(run.stdout)["ok"] is True
    assert s.robot_force.shape == (s.T, 2) and np.abs(s.robot_force).max() > 10.0  # the robot holds the person
    scene = Scene()
    h, r = scene.human(s.mass, s.height), scene.robot()
    plant = coupled_plant(h, r, s.meta["dt"])
    X = np.hstack([s.executed_human_q, s.robot_q, s.executed_human_v, s.robot_v])
    gap, slip = loop_error(plant, X)
    assert gap.max() < GAP_MAX, f"hand and gripper {gap.max() * 1e3:.4f} mm apart at knot {gap.argmax()}"
    assert slip.max() < SLIP_MAX, f"relative velocity {slip.max() * 1e3:.4f} mm/s at knot {slip.argmax()}"


def test_the_cold_start_executes_the_prediction_and_the_person_moves_by_its_own_dynamics(setting):
    """The contact problem's reference (``contact.follow``) realises the prediction: at the cold start
    the person moves as predicted and the chain's force is F*. And at any weights the person's states
    are Pinocchio's forward dynamics of its own model under its torques, the chain's force at the hand
    and the grip's small moment (semi-implicit Euler, to 1e-9): the loop is closed by the robot and the
    grip (``HELD_HUMAN_WEIGHT``), whose states carry the projection's correction instead."""
    h, _, hres, contact, _ = setting
    plant, problem = contact.plant, PythonProblem(contact)
    chain, nv, dt = plant.chain, plant.nv, plant.dt
    X, U = problem.rollout(cold_start(contact))
    F = plant.force(plant.create_data(), X[:-1], U)
    assert np.abs(X[:, :5] - hres.X[:, :5]).max() < 1e-6 and np.abs(X[:, nv : nv + 5] - hres.X[:, 5:]).max() < 1e-5
    np.testing.assert_allclose(F, hres.U[:, 5:], atol=1e-3)

    X, U = problem.rollout(perturbed_weights(contact, 1.0))
    F = plant.force(plant.create_data(), X[:-1], U)
    model, data, b = h.model, h.model.createData(), h.model.damping
    cd = chain.create_data()
    for t in range(U.shape[0]):
        q, v = X[t, :5], X[t, nv : nv + 5]
        _, lam = dynamics(chain, cd, X[t, :nv], X[t, nv:], U[t])
        pin.computeJointJacobians(model, data, q)
        J = pin.getFrameJacobian(model, data, h.tip, WORLD)
        tau = U[t, :5] - b * v + J[[0, 2]].T @ F[t] + J[4] * hand_moment(cd, lam)
        v_next = v + dt * pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(v_next, X[t + 1, nv : nv + 5], atol=1e-9, err_msg=f"step {t}")
        np.testing.assert_allclose(q + dt * v_next, X[t + 1, :5], atol=1e-9, err_msg=f"step {t}")


def test_the_robots_joint_impedance_is_the_laws_feedback_and_holds_the_reference():
    """``joint_impedance``: the robot rows of K are M_R (w^2, 2 w) on its own joints, nothing on the
    person's; on the chain, a kicked robot returns to its posture (critically damped at w = 20 rad/s),
    where the per-joint gains w^2 M_ii of the same bandwidth would diverge."""
    scene = Scene()
    h, r = scene.human(80.0, 1.8), scene.robot()
    from pinsts.contact import close_loop, closed_chain, step
    from pinsts.models import coupled_plant
    from pinsts.tasks.human import sitting_state
    from pinsts.tasks.robot import HOLD_BANDWIDTH, joint_impedance

    q_H = sitting_state()[:5]
    Q = robot_motion_along(r, h, np.tile(q_H, (2, 1)))
    chain = closed_chain(coupled_plant(h, r, 0.02), np.r_[q_H, Q[0]], projection=True)
    cd, nv = chain.create_data(), chain.nv
    q0 = close_loop(chain, cd, np.r_[q_H, Q[0], 0.0])[0]
    x0 = np.r_[q0, np.zeros(nv)]
    K = joint_impedance(chain, x0, HOLD_BANDWIDTH)
    M = pin.crba(chain.model, cd.data, q0)
    M_R = (np.triu(M) + np.triu(M, 1).T)[5:10, 5:10]
    np.testing.assert_allclose(K[5:, 5:10], HOLD_BANDWIDTH**2 * M_R)
    np.testing.assert_allclose(K[5:, nv + 5 : nv + 10], 2 * HOLD_BANDWIDTH * M_R)
    assert not K[:5].any() and not K[:, [10, 2 * nv - 1]].any() and not K[5:, :5].any()

    def kicked(gain):
        x = x0.copy()
        x[nv + 5] = 0.1  # rad/s at the robot's ankle
        for _ in range(50):
            u = pin.computeGeneralizedGravity(chain.model, cd.data, x[:nv])[:10] - gain @ (x - x0)
            x = step(chain, cd, x, u)[0]
        return np.abs(x[5:10] - q0[5:10]).max()

    assert kicked(K) < 1e-3
    diagonal = np.zeros_like(K)
    diagonal[5:, 5:10] = HOLD_BANDWIDTH**2 * np.diag(np.diag(M_R))
    diagonal[5:, nv + 5 : nv + 10] = 2 * HOLD_BANDWIDTH * np.diag(np.diag(M_R))
    assert not np.isfinite(kicked(diagonal)) or kicked(diagonal) > 1.0


def test_the_robot_is_held_as_softly_as_the_prediction_allows(setting):
    """``softest_holding``: for a person who rises by itself (R = 1) every impedance executes the
    prediction alike and the softest is kept; for a person hanging on the robot (R = 1e4) the soft ones
    let the chain drift from it (cold costs 4e6 and 3e4 against 887) and the stiffest is kept."""
    from pinsts.tasks.robot import HOLD_BANDWIDTHS, joint_impedance

    contact = setting[3]
    chain = contact.plant.chain
    np.testing.assert_allclose(contact.law.K, joint_impedance(chain, contact.x0, HOLD_BANDWIDTHS[0]))
    scene = Scene()
    s = Situation(80.0, 1.8, (1e4, 1e4, 1e4))
    h = scene.human(s.mass, s.height)
    hocp = human_problem(s, scene=scene, agent=h)
    hanging = robot_problem(h, hocp, solve(hocp, human_cold_start(hocp)), RobotTask(coupling="contact"), scene)
    np.testing.assert_allclose(hanging.law.K, joint_impedance(hanging.plant.chain, hanging.x0, HOLD_BANDWIDTHS[-1]))
