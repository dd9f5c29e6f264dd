"""Closed-loop execution (issue 36, ``pinsts.simulate``): a world that follows its plan reproduces it in
both executions; the simulated person's dynamics are the plant's; each perturbation does what it says
(against hand-computed values); replanning starts from the previous plan shifted in time; bad
perturbations are one line and exit 2; the simulation file is written atomically; the command end to end."""

from __future__ import annotations

import json
import os
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from pinsts import cli
from pinsts.dynamics import step
from pinsts.errors import PinstsError
from pinsts.ilqr import Solver
from pinsts.models import coupled_plant
from pinsts.plan import plan
from pinsts.simulate import (
    PUSH_DURATION_S, PUSH_START_S, Controller, Perturbation, Replanning, make_world, parse_perturbations,
    residual_torque, robot_law, simulate, tail_problem, trunk_com_jacobian,
)
from pinsts.situation import Situation
from pinsts.solution import load
from pinsts.viz.scene import ReplayScene, trunk_com

SUBJECT = ["--mass", "80", "--height", "1.8", "--weights", "1,1,1"]


@pytest.fixture(scope="module")
def p():
    return plan(Situation(80.0, 1.8, (1.0, 1.0, 1.0)))


@pytest.mark.parametrize("mode", ["open-loop", "replan"])
def test_zero_perturbation_reproduces_the_plan(p, mode):
    e = simulate(p, Perturbation(), mode)
    assert np.abs(e.X - p.robot.X).max() < 1e-9
    assert np.abs(e.U - p.robot.U).max() < 1e-9
    assert e.replans == ()  # a world that follows its plan is never replanned


def _state(p, rng):
    """A state near the plan's knot 40 and robot controls there."""
    x = p.robot.X[40] + 0.01 * rng.standard_normal(p.robot_ocp.plant.nx)
    return x


def test_the_persons_dynamics_are_the_plants(p):
    """The world's step is ``dynamics.step`` of the coupled plant of the real body and the robot, with the
    person's torque (its predicted torque plus its gravity torque) in its slots; for a heavier body the
    plant is the one of the anthropometry at the heavier mass."""
    rng = np.random.default_rng(0)
    pert = Perturbation(mass=1.1)
    world = make_world(p, pert)
    real = p.scene.human(88.0, 1.8)
    plant = coupled_plant(real, p.scene.robot(), p.robot_ocp.plant.dt)
    assert world.person.real.model.inertias[3].mass == pytest.approx(real.model.inertias[3].mass)
    moving = lambda model: sum(i.mass for i in model.inertias[1:6])  # noqa: E731 (the foot is fixed)
    assert moving(world.plant.model) == pytest.approx(1.1 * moving(p.robot_ocp.plant.model))
    x, u_robot = _state(p, rng), np.zeros(plant.nu)
    u_robot[5:] = rng.standard_normal(plant.nu - 5)
    data = world.plant.create_data()
    x_next, u = world.step(data, 40, x, u_robot, world.person.predicted.model.createData())
    hm = p.scene.human(80.0, 1.8).model  # the person's law: the predicted body's gravity torque
    tau = pin.computeGeneralizedGravity(hm, hm.createData(), x[:5]) + world.person.tau_plan[40]
    np.testing.assert_allclose(u[:5], tau, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(u[5:], u_robot[5:])
    np.testing.assert_allclose(x_next, step(plant, plant.create_data(), x, u), rtol=0, atol=1e-12)
    # and the plant's step is Pinocchio's forward dynamics, semi-implicit Euler
    nv, dt = plant.nv, plant.dt
    fdata = plant.create_data()
    J = [pin.computeFrameJacobian(plant.model, fdata, x[:nv], f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[[0, 2]] * s
         for f, s in plant.force_points]
    tau_eff = u[:nv] - plant.damping * x[nv:] + sum(Ji.T @ u[nv:] for Ji in J)
    v = x[nv:] + dt * pin.aba(plant.model, fdata, x[:nv], x[nv:], tau_eff)
    np.testing.assert_allclose(x_next[nv:], v, atol=1e-10)
    np.testing.assert_allclose(x_next[:nv], x[:nv] + dt * v, atol=1e-12)


def test_a_weaker_knee_scales_the_knee_torque(p):
    rng = np.random.default_rng(1)
    q = p.human.X[30, :5] + 0.05 * rng.standard_normal(5)
    base, weak = make_world(p, Perturbation()), make_world(p, Perturbation(weaker=(0.0, 0.3, 0.0)))
    data = base.person.predicted.model.createData()
    t0, t1 = base.person.torque(data, 30, q), weak.person.torque(data, 30, q)
    np.testing.assert_allclose(t1, t0 * np.array([1, 0.7, 1, 1, 1]), rtol=1e-14)
    assert t1[1] != t0[1]


def test_a_delay_holds_still_then_starts_the_predicted_torques_late(p):
    dt = p.robot_ocp.plant.dt
    world = make_world(p, Perturbation(delay=0.1))
    n = round(0.1 / dt)
    hm = world.person.predicted.model
    data = hm.createData()
    q = p.human.X[0, :5]
    for t in range(n):  # the posture-holding law only: the gravity torque
        np.testing.assert_allclose(world.person.torque(data, t, q), pin.computeGeneralizedGravity(hm, hm.createData(), q))
    g = pin.computeGeneralizedGravity(hm, hm.createData(), q)
    np.testing.assert_allclose(world.person.torque(data, n + 7, q), g + world.person.tau_plan[7], rtol=1e-14)
    e = simulate(p, Perturbation(delay=0.1), "open-loop")
    X = e.X[:, :5]
    for t in range(n):
        np.testing.assert_allclose(e.U[t, :5], pin.computeGeneralizedGravity(hm, hm.createData(), X[t]), atol=1e-9)


def test_the_push_is_J_transpose_F_on_the_trunk_com(p):
    """The push's generalised torque is ``J^T F`` with J the finite-difference Jacobian of the trunk's CoM
    (hand-computable from its position); it acts from 0.6 s for 0.2 s, backwards for a positive push,
    and shows in the step as ``dt M^-1 J^T F``."""
    pert = Perturbation(push=100.0)
    world = make_world(p, pert)
    data = world.plant.create_data()
    q = p.robot.X[35, :world.plant.nv]
    body = world.person.real
    com = lambda qh: trunk_com(body, qh)[[0, 2]]  # noqa: E731
    J_fd = np.column_stack([(com(q[:5] + h) - com(q[:5] - h)) / 2e-6 for h in 1e-6 * np.eye(5)])
    J = trunk_com_jacobian(world, data, q)
    np.testing.assert_allclose(J[:, :5], J_fd, atol=1e-8)
    np.testing.assert_array_equal(J[:, 5:], 0.0)
    F = pert.push_force(0.65)
    np.testing.assert_array_equal(F, [-100.0, 0.0])
    assert not pert.push_force(PUSH_START_S - 0.02).any() and not pert.push_force(PUSH_START_S + PUSH_DURATION_S).any()
    np.testing.assert_allclose(world.push_torque(data, q, F)[:5], J_fd.T @ F, atol=1e-5)
    # in the dynamics: the step at 0.66 s differs from the same step without the push by dt M^-1 J^T F
    x = p.robot.X[33]
    u = np.zeros(world.plant.nu)
    hd = world.person.predicted.model.createData()
    pushed, _ = world.step(data, 33, x, u, hd)
    calm, _ = make_world(p, Perturbation()).step(data, 33, x, u, hd)
    nv = world.plant.nv
    M = pin.crba(world.plant.model, data, x[:nv])
    M = np.triu(M) + np.triu(M, 1).T
    J = trunk_com_jacobian(world, data, x[:nv])
    dv = world.plant.dt * np.linalg.solve(M, J.T @ F)
    np.testing.assert_allclose(pushed[nv:] - calm[nv:], dv, atol=1e-9)
    # the robot's estimate of what its model missed recovers the push's torque
    law = robot_law(p.robot_ocp)
    ctrl = Controller(p.robot_ocp, p.robot.w, 0, p.robot.X)
    U_open = ctrl.open_loop
    rdata = p.robot_ocp.plant.create_data()
    u_r = ctrl.controls(rdata, law, 33, x, U_open)
    x1, _ = world.step(data, 33, x, u_r, hd)
    u_model = U_open[33].copy()
    p.robot_ocp.law.apply(p.robot_ocp.plant, rdata, x, u_model)
    np.testing.assert_allclose(residual_torque(p.robot_ocp.plant, rdata, x, u_model, x1), (J.T @ F)[:5], atol=1e-6)


def test_a_heavier_body_is_the_anthropometry_at_the_heavier_mass_same_height(p):
    world = make_world(p, Perturbation(mass=0.9))
    real, pred = world.person.real, world.person.predicted
    assert real.anthro.mass == pytest.approx(72.0) and real.anthro.height == pred.anthro.height
    for j in range(1, 6):
        np.testing.assert_allclose(real.model.jointPlacements[j].translation, pred.model.jointPlacements[j].translation)
        assert real.model.inertias[j].mass == pytest.approx(0.9 * pred.model.inertias[j].mass)


def test_the_tail_problem_at_zero_weights_is_the_previous_plan_shifted(p):
    t0 = 37
    ctrl = Controller(p.robot_ocp, p.robot.w, 0, p.robot.X)
    ocp = tail_problem(p.robot_ocp, t0, p.robot.X[t0], ctrl.open_loop[t0:], 5)
    assert ocp.T == p.robot_ocp.T - t0
    X, U = Solver(ocp).rollout(np.zeros(ocp.nw))
    np.testing.assert_allclose(X, p.robot.X[t0:], atol=1e-9)
    np.testing.assert_allclose(U, p.robot.U[t0:], atol=1e-9)


def test_replanning_follows_a_push_and_records_each_replanning(p):
    e = simulate(p, Perturbation(push=-20.0), "replan", Replanning())
    knots = [r.knot for r in e.replans]
    assert knots and knots[0] == round((PUSH_START_S) / 0.02) + 1  # the first knot off the plan
    assert all(r.iterations <= 1 for r in e.replans) and all(r.time_s > 0 for r in e.replans)
    assert max(knots) <= p.robot_ocp.T - Replanning().min_steps
    s = e.summary()
    assert s["replans"][0]["knot"] == knots[0] and "stands" in s and s["peak_force_N"] > 0


@pytest.mark.parametrize(
    "texts, word",
    [
        (["knee-weaker=1"], "knee-weaker"), (["knee-weaker=-0.1"], "knee-weaker"), (["ankle-weaker=nan"], "finite"),
        (["delay=0.6"], "delay"), (["delay=-0.1"], "delay"), (["mass=1.5"], "mass"), (["mass=0"], "mass"),
        (["push=1000"], "push"), (["push=x"], "number"), (["shove=3"], "NAME=VALUE"), (["delay"], "NAME=VALUE"),
        (["delay=0.1", "delay=0.2"], "twice"),
    ],
)
def test_bad_perturbations_are_refused(texts, word):
    with pytest.raises(PinstsError, match=word):
        parse_perturbations(texts)


def test_perturbations_combine():
    pert = parse_perturbations(["knee-weaker=0.2", "delay=0.1", "mass=1.1", "push=-50"])
    assert pert == Perturbation(weaker=(0.0, 0.2, 0.0), delay=0.1, mass=1.1, push=-50.0)
    assert pert.named() == {"knee-weaker": 0.2, "delay": 0.1, "mass": 1.1, "push": -50.0}


@pytest.mark.parametrize("bad", ["knee-weaker=1", "delay=2", "mass=2", "push=500", "wobble=1"])
def test_cli_bad_perturbation_one_line_exit_2_nothing_written(tmp_path, capsys, bad):
    out = tmp_path / "sim.npz"
    code = cli.main(["simulate", *SUBJECT, "--perturb", bad, "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("pinsts simulate: error:")
    assert not out.exists()


def test_the_file_is_written_atomically(p, tmp_path, monkeypatch):
    """A write that fails half-way leaves no file and no temporary behind."""
    from pinsts import solution

    out = tmp_path / "sim.npz"
    e = simulate(p, Perturbation(push=-20.0), "open-loop")

    def broken(path, **arrays):
        with open(path, "wb") as f:
            f.write(b"PK half a file")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(solution.np, "savez_compressed", broken)
    with pytest.raises(PinstsError, match="No space left"):
        solution.save(out, e.to_solution())
    assert os.listdir(tmp_path) == []


def test_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "sim.npz"
    code = cli.main(["simulate", *SUBJECT, "--perturb", "push=-20", "--perturb", "knee-weaker=0.005",
                     "--execute", "replan", "--output", str(out), "--json"])
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert code == (0 if summary["stands"] else 3)
    assert summary["perturbation"] == {"knee-weaker": 0.005, "push": -20.0}
    assert set(summary["final"]) >= {"human_segments_from_vertical_deg", "max_joint_speed", "human_q_deg"}
    assert summary["replans"] and {"knot", "iterations", "time_s"} <= set(summary["replans"][0])
    assert summary["peak_force_N"] > 0 and len(summary["peak_robot_torque_N_m"]) == 5
    s = load(out)
    sim = s.meta["simulation"]
    assert sim["execute"] == "replan" and sim["perturbation"] == summary["perturbation"]
    assert [r["knot"] for r in sim["replans"]] == [r["knot"] for r in summary["replans"]]
    assert s.meta["plan"]["ok"] is True
    # the executed person is the file's executed human, its predicted one the plan's
    e_q = s.executed_human_q
    assert np.abs(e_q - s.human_q).max() > 1e-3
    np.testing.assert_allclose(np.degrees(e_q[-1]), summary["final"]["human_q_deg"], atol=1e-3)
    # the replay draws the push while it acts, at the trunk's CoM
    scene = ReplayScene(s)
    on, off = scene.placements(32), scene.placements(10)
    assert on["pinsts/push/head"][0, 0] > 0.5 and off["pinsts/push/head"][0, 0] < 1e-5  # 20 N: a 4 cm arrow
    np.testing.assert_allclose(on["pinsts/push"][:3, 3], trunk_com(scene.body, scene.human_q[32]))
    assert on["pinsts/push"][0, 1] > 0.99  # along +x: a forward push (negative)
    # open-loop of the same world, and the replay's HTML page
    out2 = tmp_path / "open.npz"
    code = cli.main(["simulate", *SUBJECT, "--perturb", "push=-20", "--execute", "open-loop", "--output", str(out2)])
    text = capsys.readouterr()
    assert code in (0, 3) and "executed open-loop" in text.out and out2.exists()
    assert load(out2).meta["simulation"]["replans"] == []
    page = tmp_path / "sim.html"
    assert cli.main(["replay", str(out), "--html", str(page)]) == 0 and page.stat().st_size > 1000


def test_a_diverged_world_is_written_without_its_motion(p, tmp_path):
    from pinsts.solution import save

    e = simulate(p, Perturbation(), "open-loop")
    X = e.X.copy()
    X[60:] = np.nan
    s = replace(e, X=X).to_solution()
    assert not s.has_robot and "diverged" in s.meta["simulation"]
    save(tmp_path / "d.npz", s)
    assert "diverged" in load(tmp_path / "d.npz").meta["simulation"]


def test_a_plan_without_a_robot_is_refused(p):
    with pytest.raises(PinstsError, match="robot"):
        simulate(replace(p, robot=None, robot_ocp=None), Perturbation(), "open-loop")
    with pytest.raises(PinstsError, match="execute"):
        simulate(p, Perturbation(), "closed")
