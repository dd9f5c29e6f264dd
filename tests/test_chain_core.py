"""The closed chain on the compiled core (issue 33: ``_core.Chain``, ``backend.compiled.CompiledChainProblem``).

Each compiled function against its Python twin in ``pinsts.contact`` (the reference) at loaded states, the
step's and the force's Jacobians against central differences of the compiled step itself, the compiled
problem's evaluation, Gauss-Newton model and whole solve against the Python path's, and the backend
choosing the compiled problem for a contact problem."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import numdiff, relative_error

from pinsts import contact
from pinsts.backend import COMPILED, PYTHON, PythonProblem
from pinsts.backend.compiled import CompiledChainProblem, core_chain
from pinsts.contact import ChainPlant, closed_chain
from pinsts.core import available
from pinsts.ilqr import Solver
from pinsts.tasks.robot import cold_start

pytestmark = pytest.mark.skipif(not available(), reason="the compiled core is not built")

TWIN_RTOL = 1e-9  # the compiled twin against the Python reference (the same algorithms, rounded apart)
FD_RTOL = 1e-6  # the exact Jacobians against central differences (1e-9..1e-10 on the Python path)


@pytest.fixture(scope="module")
def contact_ocp(contact_setting):
    """The contact robot problem of 80 kg, 1.8 m, R = (1, 1, 1) (conftest's ``contact_setting``)."""
    return contact_setting[3]


def weights(ocp, scale, seed=0):
    return cold_start(ocp) + np.random.default_rng(seed).normal(0.0, scale, ocp.nw)


@pytest.fixture(scope="module")
def loaded(contact_ocp):
    """(X, U) of a perturbed rollout (Python path) and the knot of its largest force."""
    plant = contact_ocp.plant
    X, U = PythonProblem(contact_ocp).rollout(weights(contact_ocp, 3.0))
    F = plant.force(plant.create_data(), X[:-1], U)
    return X, U, int(np.argmax(np.linalg.norm(F, axis=1)))


def chains(ocp):
    """The problem's chain (one Euler step, projected) and two variants of its plant for the other
    branches: two sub-steps with the projection, and the raw Euler step (no projection)."""
    c = ocp.plant.chain
    q0 = ocp.x0[: c.nu]
    return {
        "projected": c,
        "2 sub-steps": closed_chain(c.coupled, q0, substeps=2, projection=True),
        "raw Euler": closed_chain(c.coupled, q0),
    }


@pytest.mark.parametrize("name", ["projected", "2 sub-steps", "raw Euler"])
def test_the_compiled_step_and_its_jacobians_are_the_python_references(contact_ocp, loaded, name):
    X, U, t = loaded
    chain = chains(contact_ocp)[name]
    cd, twin = chain.create_data(), core_chain(ChainPlant(chain))
    x, u = X[t], U[t]
    ref = contact.step_derivatives(chain, cd, x, u)
    out = twin.step_derivatives(x, u)
    assert np.linalg.norm(ref[1]) > 50.0  # a loaded state
    for label, a, b in zip(("x+", "F", "A", "B", "F_x", "F_u"), out, ref):
        err = relative_error(np.asarray(a), b)
        assert err < TWIN_RTOL, f"{name}: the compiled {label} differs from contact.step_derivatives' by {err:.1e}"
    xs, F = twin.step(x, u)
    np.testing.assert_allclose(xs, contact.step(chain, cd, x, u)[0], rtol=TWIN_RTOL, atol=1e-12)
    np.testing.assert_allclose(F, ref[1], rtol=TWIN_RTOL)


def test_the_compiled_projection_and_its_jacobian_are_the_python_references(contact_ocp, loaded):
    X, U, t = loaded
    chain = contact_ocp.plant.chain
    cd, twin = chain.create_data(), core_chain(contact_ocp.plant)
    x_euler = contact._substeps(chain, cd, X[t], U[t])[0]  # off the loop by the Euler step's own error
    assert np.abs(x_euler - contact.project(chain, cd, x_euler)).max() > 1e-6
    np.testing.assert_allclose(twin.project(x_euler), contact.project(chain, cd, x_euler), rtol=TWIN_RTOL, atol=1e-12)
    x_ref, P_ref = contact.project_derivatives(chain, cd, x_euler)
    x_out, P = twin.project_derivatives(x_euler)
    np.testing.assert_allclose(x_out, x_ref, rtol=TWIN_RTOL, atol=1e-12)
    assert relative_error(P, P_ref) < TWIN_RTOL
    err = relative_error(P, numdiff(twin.project, x_euler))
    assert err < FD_RTOL, f"the compiled projection's Jacobian differs from central differences by {err:.1e}"


def test_the_compiled_step_jacobians_match_central_differences_of_the_compiled_step(contact_ocp, loaded):
    """The core's own A, B, F_x, F_u against differences of the core's own step (no Python in the check)."""
    X, U, t = loaded
    twin = core_chain(contact_ocp.plant)
    x, u = X[t], U[t]
    _, F, A, B, F_x, F_u = twin.step_derivatives(x, u)
    assert np.linalg.norm(F) > 50.0
    for label, exact, fun, at in (
        ("A", A, lambda y: twin.step(y, u)[0], x),
        ("B", B, lambda w: twin.step(x, w)[0], u),
        ("dF/dx", F_x, lambda y: twin.step(y, u)[1], x),
        ("dF/du", F_u, lambda w: twin.step(x, w)[1], u),
    ):
        err = relative_error(exact, numdiff(fun, at))
        assert err < FD_RTOL, f"the compiled {label} differs from central differences by {err:.1e} (|F| = {np.linalg.norm(F):.0f} N)"


def test_the_compiled_trajectory_functions_are_the_python_references(contact_ocp, loaded):
    """The rollout (with the law's gravity), the derivatives and forces along it, the law's Jacobians and
    the sensitivities, each against the Python path's."""
    ocp, plant = contact_ocp, contact_ocp.plant
    T, nx, nu = ocp.T, plant.nx, plant.nu
    py, cp = PythonProblem(ocp), CompiledChainProblem(ocp)
    w = weights(ocp, 3.0)
    X, U = py.rollout(w)
    Xc, Uc = cp.rollout(w)
    assert relative_error(Xc, X) < TWIN_RTOL and relative_error(Uc, U) < TWIN_RTOL
    A, B = py.derivatives(X, U, None)
    F, F_x, F_u = plant.force_derivatives(plant.create_data(), X[:T], U)
    Ac, Bc, Fc, Fxc, Fuc = cp.chain.derivatives(X[:T], U)
    for label, a, b in (
        ("A", Ac.reshape(T, nx, nx), A), ("B", Bc.reshape(T, nx, nu), B), ("F", Fc, F),
        ("F_x", Fxc.reshape(T, 2, nx), F_x), ("F_u", Fuc.reshape(T, 2, nu), F_u),
    ):
        err = relative_error(a, b)
        assert err < TWIN_RTOL, f"the compiled {label} along the trajectory differs by {err:.1e}"
    np.testing.assert_allclose(cp.chain.force(X[:T], U), F, rtol=TWIN_RTOL, atol=1e-9)
    # with the knots the steps end at (the projection started there): the same Jacobians
    Aw, Bw = cp.derivatives(X, U, None)
    assert relative_error(Aw, A) < TWIN_RTOL and relative_error(Bw, B) < TWIN_RTOL
    Kx, KF = py.law_jacobians(X, U, None)
    Kxc, KFc = cp.law_jacobians(X, U, None)
    assert relative_error(Kxc, Kx) < TWIN_RTOL and KFc.shape == KF.shape
    Su, Uw = py.sensitivities(A, B, Kx, KF)
    Suc, Uwc = cp.sensitivities(A, B, Kx, KF)
    assert relative_error(Suc, Su) < TWIN_RTOL and relative_error(Uwc, Uw) < TWIN_RTOL
    Su1, Uw1 = cp.chain.linearise(X, U, cp.EPhi.reshape(-1, ocp.nw), cp.gravity, cp.K)  # all in one call
    assert relative_error(Su1.reshape(Su.shape), Su) < TWIN_RTOL and relative_error(Uw1.reshape(Uw.shape), Uw) < TWIN_RTOL


def test_the_compiled_problem_evaluates_and_models_as_the_python_path(contact_ocp):
    """The residuals (ChainForce's twin among them), the costs, gw and Hw at a perturbed point."""
    py, cp = PythonProblem(contact_ocp), CompiledChainProblem(contact_ocp)
    assert cp.program is not None  # every term has its twin: ChainForce's too
    w = weights(contact_ocp, 1.0, seed=3)
    ev, evc = py.evaluate(w), cp.evaluate(w)
    assert relative_error(evc.r, ev.r) < TWIN_RTOL
    np.testing.assert_allclose([evc.cost, evc.total], [ev.cost, ev.total], rtol=TWIN_RTOL)
    m, mc = py.model(ev), cp.model(evc)
    assert relative_error(mc.gw, m.gw) < 1e-8 and relative_error(mc.Hw, m.Hw) < 1e-8


def test_the_compiled_linearisation_matches_differences_of_its_residuals_in_the_weights(contact_ocp):
    cp = CompiledChainProblem(contact_ocp)
    w = weights(contact_ocp, 1.0, seed=5)
    ev = cp.evaluate(w)
    model = cp.model(ev)  # the one-call linearisation: only the rows of nonzero Jacobian
    Jw, rows = model.Jw, model.rows
    assert rows is not None and 0 < len(rows) < len(ev.r)
    zero = np.setdiff1d(np.arange(len(ev.r)), rows)
    rng = np.random.default_rng(6)
    for _ in range(2):
        d = rng.normal(size=contact_ocp.nw)
        h = 1e-5
        fd = (cp.evaluate(w + h * d).r - cp.evaluate(w - h * d).r) / (2 * h)
        assert np.abs(fd[zero]).max() < 1e-6  # the rows left out do not move
        fd = fd[rows]
        err = relative_error(Jw @ d, fd)
        assert err < 1e-5, f"the compiled Jw d differs from central differences by {err:.1e}"


def test_a_compiled_solve_is_the_python_paths(contact_ocp):
    """Same status, same iterations, the same cost to 1e-8 relative."""
    py = Solver(contact_ocp, backend=PYTHON).solve(cold_start(contact_ocp))
    cp = Solver(contact_ocp, backend=COMPILED).solve(cold_start(contact_ocp))
    assert isinstance(Solver(contact_ocp, backend=COMPILED).problem, CompiledChainProblem)
    assert (cp.status, cp.iterations) == (py.status, py.iterations)
    np.testing.assert_allclose(cp.cost, py.cost, rtol=1e-8)
    assert relative_error(cp.w, py.w) < 1e-6


def test_the_compiled_rollout_marks_a_wild_trial_diverged(contact_ocp):
    """A trial whose state is not finite (the projection did not settle, or the step blew up) ends the
    rollout: the rest NaN, its cost inf (rejected as the Python path rejects it)."""
    cp = CompiledChainProblem(contact_ocp)
    x0 = contact_ocp.x0.copy()
    x0[0] = np.nan
    X, U, F = cp.chain.rollout(x0, contact_ocp.u0, cp.gravity, cp.K)
    assert np.isnan(X[1:]).all() and np.isnan(U).all() and np.isnan(F).all()
    ev = cp.evaluate_rollout(np.zeros(contact_ocp.nw), X, U)
    assert ev.total == np.inf and ev.r is None


def test_a_chain_force_term_of_another_plant_has_no_twin(contact_ocp):
    """The force is read from the problem's own chain: a term of another chain's plant runs on the
    Python path (its costs there), not silently on the wrong chain."""
    from pinsts.backend.compiled import cost_program

    other = ChainPlant(chains(contact_ocp)["raw Euler"])
    cp = CompiledChainProblem(contact_ocp)
    T, nx, nu = contact_ocp.T, other.nx, other.nu
    assert cost_program(cp.costs, T, nx, nu, chain=(other, core_chain(other))) is None
    assert cost_program(cp.costs, T, nx, nu, chain=None) is None
