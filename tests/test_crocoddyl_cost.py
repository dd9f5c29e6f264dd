"""The human assistance prediction problem in Crocoddyl is pinsts' problem (issue 7).

``pinsts/refine/human.py`` translates a pinsts ``OCP`` term by term (gravity feed-forward in the
actuation, the effort on the applied torque, the hinge-squared penalties as quadratic barriers). For
the same controls, Crocoddyl's ``problem.calc`` must give pinsts' cost, term by term, to 1e-8
relative, and each node's gradient and dynamics Jacobians must match finite differences, so that
FDDP and pinsts minimise the same function over the same dynamics.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import numdiff

crocoddyl = pytest.importorskip("crocoddyl")

from pinsts.ilqr import Settings, Solver, solve
from pinsts.refine.human import applied_to_croco, croco_cost, croco_problem, pinsts_cost, term_costs
from pinsts.scene import Scene
from pinsts.tasks.human import HumanTask, Situation, cold_start, human_problem

TASK, SCENE = HumanTask(), Scene(T=60, dt=0.02)


@pytest.fixture(scope="module")
def problems():
    """pinsts OCPs of two situations and their Crocoddyl twins."""
    out = []
    for s in (Situation(80.0, 1.8, (1.0, 1.0, 1.0)), Situation(67.0, 1.66, (300.0, 3.0, 30.0))):
        ocp = human_problem(s, TASK, SCENE)
        out.append((ocp, croco_problem(ocp)))
    return out


def _weights(ocp, rng):
    """Weights to test: the cold start, a few solver iterations from it, and large random ones (every
    hinge active)."""
    w_iter = solve(ocp, cold_start(ocp), settings=Settings(max_iter=4)).w
    return {
        "cold": cold_start(ocp),
        "iterated": w_iter,
        "random": w_iter + rng.normal(0.0, 30.0, ocp.nw),
    }


def test_crocoddyl_cost_equals_pinsts_cost(problems, rng):
    seen = set()
    for ocp, problem in problems:
        solver = Solver(ocp)
        for label, w in _weights(ocp, rng).items():
            ev = solver.evaluate(w)
            u = applied_to_croco(ocp, ev.X, ev.U)
            np.testing.assert_allclose(u, ocp.weights_to_controls(w), rtol=0, atol=1e-10)
            c, X = croco_cost(problem, u)
            err_x = np.abs(X - ev.X).max()
            assert err_x < 1e-8, f"{label}: max |X_croco - X_pinsts| = {err_x:.3e}"
            assert abs(c - ev.cost) <= 1e-8 * ev.cost, f"{label}: croco {c!r} vs pinsts {ev.cost!r}"
            assert abs(pinsts_cost(ocp, u) - ev.cost) <= 1e-12 * ev.cost
            by_term = term_costs(problem)
            for name, ref in solver.term_costs(ev.X, ev.U).items():
                got = by_term.get(name, 0.0)
                assert abs(got - ref) <= 1e-8 * max(ev.cost, 1e-300), f"{label}, {name}: {got!r} vs {ref!r}"
                if ref > 1e-6 * ev.cost:
                    seen.add(name)
    weighted = {name for name, _, weight in problems[0][0].cost.items if np.any(weight)}
    missing = weighted - seen
    assert not missing, f"weighted terms never active in the check: {missing}"


def _random_point(ocp, rng):
    nv = ocp.plant.nv
    x = np.concatenate([rng.uniform(-2.5, 2.5, nv), rng.uniform(-3.0, 3.0, nv)])
    u = np.concatenate([rng.normal(0.0, 30.0, nv), rng.normal(0.0, 200.0, 2)])
    return x, u


def _node_checks(model, terminal: bool, x: np.ndarray, u: np.ndarray):
    """(name, analytic, finite differences) of Lx (and Lu, Fx, Fu on a running node) at (x, u)."""
    data = model.createData()

    def calc(z, w):
        model.calc(data, z) if terminal else model.calc(data, z, w)
        return data

    if terminal:
        model.calc(data, x)
        model.calcDiff(data, x)
    else:
        model.calc(data, x, u)
        model.calcDiff(data, x, u)
    Lx, Lu, Fx, Fu = data.Lx.copy(), data.Lu.copy(), data.Fx.copy(), data.Fu.copy()
    checks = [("Lx", Lx, numdiff(lambda z: np.array([calc(z, u).cost]), x)[0])]
    if not terminal:
        checks += [
            ("Lu", Lu, numdiff(lambda w: np.array([calc(x, w).cost]), u)[0]),
            ("Fx", Fx, numdiff(lambda z: calc(z, u).xnext.copy(), x)),
            ("Fu", Fu, numdiff(lambda w: calc(x, w).xnext.copy(), u)),
        ]
    return checks


def test_crocoddyl_node_derivatives_match_finite_differences(problems, rng):
    """Each distinct node model: Lx, Lu against central differences of its cost, Fx, Fu against those of
    its next state (the Python residuals and the gravity actuation)."""
    ocp, problem = problems[1]
    running = {id(m): m for m in problem.runningModels}.values()
    for model, terminal in [*((m, False) for m in running), (problem.terminalModel, True)]:
        for _ in range(3):
            x, u = _random_point(ocp, rng)
            for name, analytic, fd in _node_checks(model, terminal, x, u):
                res = np.abs(analytic - fd).max()
                assert res <= 1e-5 * max(1.0, np.abs(fd).max()), f"{name}: residual {res:.3e}"
