"""Batch iLQR over control primitives (issue 3, issue 4): exactness on a linear-quadratic problem, the
reduced gradient and the forward sensitivities against central finite differences on the real human
and coupled human-robot problems, one cost for the step and the line search, and the status rules."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from helpers import assert_numdiff, numdiff

from pinsts.ilqr import OCP, Settings, Solver, solve
from pinsts.primitives import psi, rbf
from pinsts.tasks.costs import ControlRegularisation, Imitation, StateTarget
from pinsts.tasks.human import HumanTask, Situation, cold_start, human_problem
from pinsts.tasks.robot import cold_start as robot_cold_start
from pinsts.tasks.robot import robot_problem

# --- a linear-quadratic problem ------------------------------------------------------------------
#
# The solver reaches the dynamics only through ``Solver.rollout`` (the states and applied controls of
# the control law) and ``Solver.sensitivities`` (Su = dx_t/dw, Uw = du_t/dw); ``Solver.__init__`` asks
# the plant for ``create_data()`` and ``nu``. So a linear plant x+ = A x + B u is a stub plant plus a
# Solver subclass overriding those two methods; everything else (the residual Jacobians, the Gauss-Newton
# step, the damping, the geodesic acceleration, the line search, the convergence rule) is the real code.


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """x+ = A x + B u, A (nx, nx), B (nx, nu)."""

    A: np.ndarray
    B: np.ndarray

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nv(self) -> int:
        return self.nx // 2

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    def create_data(self):
        return None


class LinearSolver(Solver):
    """The real solver on a linear plant: rollout and sensitivities of x+ = A x + B u, u = Psi w."""

    def rollout(self, w):
        p = self.ocp.plant
        U = self.ocp.weights_to_controls(w)
        X = np.empty((self.ocp.T + 1, p.nx))
        X[0] = self.ocp.x0
        for t in range(self.ocp.T):
            X[t + 1] = p.A @ X[t] + p.B @ U[t]
        return X, U

    def sensitivities(self, X, U):
        p = self.ocp.plant
        Su = np.zeros((self.ocp.T + 1, p.nx, self.ocp.nw))
        Uw = self.EPhi.copy()
        for t in range(self.ocp.T):
            Su[t + 1] = p.A @ Su[t] + p.B @ Uw[t]
        return Su, Uw


@pytest.fixture
def lq(rng):
    """A double integrator pair (nx = 4, nu = 2, dt = 0.1), lightly coupled, driven to a target.

    Terms: final state on a target, a mid-course position target, control regularisation."""
    dt, T, n_basis = 0.1, 30, 6
    A = np.eye(4)
    A[:2, 2:] = dt * np.eye(2)
    A[2:, :2] = -0.05 * dt * np.array([[1.0, 0.3], [0.3, 1.0]])
    B = np.zeros((4, 2))
    B[2:] = dt * np.array([[1.0, 0.2], [0.0, 1.0]])
    plant = LinearPlant(A, B)
    S_final = np.eye(4)
    S_pos = np.hstack([np.eye(2), np.zeros((2, 2))])
    terms = (
        StateTarget(
            "final", S_final, np.array([1.0, -0.5, 0.0, 0.0]), np.array([1e3, 1e3, 1e2, 1e2]), knots=-1
        ),
        StateTarget("mid", S_pos, np.array([0.4, 0.3]), np.array([10.0, 10.0]), knots=[T // 2]),
        ControlRegularisation("effort", np.array([1.0, 2.0]), dt),
    )
    x0 = rng.normal(size=4) * 0.1
    ocp = OCP(plant=plant, x0=x0, Phi=rbf(T, n_basis), channels=(0, 1), terms=terms)
    return ocp


def lq_optimum(ocp):
    """The exact minimiser, built here without the solver: r(w) = J w + r0 from the dense eq. (2)
    matrices S_x, S_u and Psi = kron(Phi, I_nu) (all channels decided), then least squares."""
    A, B = ocp.plant.A, ocp.plant.B
    T, nx, nu = ocp.T, ocp.plant.nx, ocp.plant.nu
    Sx = np.zeros(((T + 1) * nx, nx))
    Su = np.zeros(((T + 1) * nx, T * nu))
    for t in range(T + 1):
        Sx[t * nx : (t + 1) * nx] = np.linalg.matrix_power(A, t)
        for s in range(t):
            Su[t * nx : (t + 1) * nx, s * nu : (s + 1) * nu] = np.linalg.matrix_power(A, t - 1 - s) @ B
    Psi = psi(ocp.Phi, nu)
    Xw, X0 = Su @ Psi, Sx @ ocp.x0  # x = X0 + Xw w, stacked over knots 0..T
    rows, offsets = [], []
    for term in ocp.terms:
        if isinstance(term, StateTarget):
            knots = np.atleast_1d(np.arange(T + 1)[term.knots])
            sw = np.sqrt(term.weights)
            for k in knots:
                block = slice(k * nx, (k + 1) * nx)
                rows.append(sw[:, None] * (term.S @ Xw[block]))
                offsets.append(sw * (term.S @ X0[block] - term.target))
        else:  # ControlRegularisation: sqrt(w dt) u_t, u_t = Psi_t w
            sw = np.sqrt(term.weights * term.dt)
            for t in range(T):
                rows.append(sw[:, None] * Psi[t * nu : (t + 1) * nu])
                offsets.append(np.zeros(nu))
    J, r0 = np.vstack(rows), np.concatenate(offsets)
    w_star = np.linalg.lstsq(J, -r0, rcond=None)[0]
    return w_star, float(np.sum((J @ w_star + r0) ** 2))


@pytest.mark.parametrize("geodesic", [False, True])
def test_linear_quadratic_problem_is_solved_in_one_iteration(lq, geodesic):
    """No damping: the first Gauss-Newton step lands on the exact optimum, and the next check converges.
    With the geodesic acceleration the step is still exact (the residuals' curvature is zero)."""
    w_star, c_star = lq_optimum(lq)
    result = LinearSolver(lq, settings=Settings(mu0=0.0, geodesic=geodesic, max_iter=10)).solve()
    assert result.iterations == 1 and result.converged and result.status == "converged"
    assert np.allclose(result.w, w_star, rtol=0, atol=1e-9 * np.abs(w_star).max())
    assert result.cost == pytest.approx(c_star, rel=1e-10)
    assert result.costs.shape == (2,) and result.costs[0] > 100 * c_star


def test_linear_quadratic_with_default_damping_stops_within_the_tolerance(lq):
    """With the default LM damping (1e-6 diag(Hw)) the first step is not exact on this ill-conditioned
    Hessian; the rule then stops when the GN model, exact for linear residuals, predicts a decrease of at
    most tol * c: so c - c* <= tol * c, the rule's own promise, and the cost is never below the optimum."""
    _w_star, c_star = lq_optimum(lq)
    settings = Settings()
    result = LinearSolver(lq, settings=settings).solve()
    assert result.converged and result.iterations <= 3
    assert c_star * (1 - 1e-12) <= result.cost <= c_star + settings.tol * result.cost


def test_linear_solver_stub_matches_the_dense_model(lq, rng):
    """The stub's rollout and sensitivities agree with the dense eq. (2)-(3) construction (so the LQ
    test exercises the solver, not an inconsistent stub)."""
    w = rng.normal(size=lq.nw)
    s = LinearSolver(lq)
    X, U = s.rollout(w)
    Su, Uw = s.sensitivities(X, U)
    assert_numdiff(Su.reshape(-1, lq.nw), lambda ww: s.rollout(ww)[0].reshape(-1), w, rtol=1e-8, label="Su")
    assert_numdiff(Uw.reshape(-1, lq.nw), lambda ww: s.rollout(ww)[1].reshape(-1), w, rtol=1e-8, label="Uw")


# --- the reduced gradient on the real problems ---------------------------------------------------


def _gradient_and_fd(solver: Solver, w: np.ndarray, eps: float = 1e-6):
    """(2 gw, FD of evaluate(w).total): the solver's dc/dw (c = sum r^2) and central differences."""
    cur = solver.evaluate(w)
    terms = solver.ocp.terms + solver.extra_terms
    Su, Uw = solver.sensitivities(cur.X, cur.U)
    gw, Hw, _Jw, r = solver.gauss_newton(cur.X, cur.U, Su, Uw, terms)
    assert np.isclose(np.sum(r**2), cur.total, rtol=1e-12), "gauss_newton's residuals are not the cost's"
    fd = numdiff(lambda ww: np.array([solver.evaluate(ww).total]), w, eps=eps)[0]
    return 2.0 * gw, fd, (cur, Su, Uw, gw, Hw)


def _assert_close(analytic, fd, rtol, label):
    err = np.linalg.norm(analytic - fd) / np.linalg.norm(fd)
    assert err <= rtol, (
        f"{label}: |2 gw - FD| / |FD| = {err:.2e} > {rtol:g} (|FD| = {np.linalg.norm(fd):.3e})"
    )


@pytest.fixture(scope="module")
def human_ocp():
    return human_problem(Situation(80.0, 1.8, (1.0, 1.0, 1.0)))


@pytest.fixture(scope="module")
def robot_setup():
    """The coupled robot problem (gravity and force compensation in the robot's control law), built on a
    human prediction after a few iterations (any prediction defines a valid robot problem)."""
    from pinsts.models import human

    situation = Situation(75.0, 1.75, (1.0, 100.0, 10.0))
    h = human(situation.mass, situation.height)
    hocp = human_problem(situation, HumanTask(), agent=h)
    hres = solve(hocp, cold_start(hocp), settings=Settings(max_iter=8))
    return robot_problem(h, hocp, hres)


def test_human_reduced_gradient_matches_finite_differences(human_ocp, rng):
    """Real human problem, gravity feed-forward in the control law, two random w near the cold start."""
    assert human_ocp.gravity_mask is not None
    solver = Solver(human_ocp)
    w_cold = cold_start(human_ocp)
    scale = np.tile([5.0] * 5 + [20.0, 20.0], human_ocp.Phi.shape[1])  # N m, N
    for i in range(2):
        w = w_cold + scale * rng.normal(size=human_ocp.nw)
        g, fd, _ = _gradient_and_fd(solver, w)
        _assert_close(g, fd, 1e-6, f"human, sample {i}")


def test_human_reduced_gradient_with_imitation_term(human_ocp, rng):
    """The imitation term of eq. (9) as an extra term: part of the cost the gradient differentiates."""
    T = human_ocp.T
    q_desired = np.linspace(human_ocp.x0[:5], np.zeros(5), T + 1) + 0.05 * rng.normal(size=(T + 1, 5))
    imitation = Imitation("imitation", q_desired, np.arange(5), 1.0, human_ocp.plant.dt, human_ocp.plant.nx)
    solver = Solver(human_ocp, extra_terms=(imitation,))
    w = cold_start(human_ocp) + np.tile([5.0] * 5 + [20.0, 20.0], 5) * rng.normal(size=human_ocp.nw)
    g, fd, (cur, *_) = _gradient_and_fd(solver, w)
    assert cur.total > cur.cost  # the imitation term is active
    _assert_close(g, fd, 1e-6, "human + imitation")


def test_robot_reduced_gradient_matches_finite_differences(robot_setup, rng):
    """The coupled plant: the human under u_H* and F', the robot under its compensating control law
    (g_R(q_R) + J_ee^T F' + Psi w) and -F' at the end-effector (issue 4's coupled Jacobians)."""
    ocp = robot_setup
    assert ocp.gravity_mask is not None and ocp.compensate is not None
    solver = Solver(ocp)
    w0 = robot_cold_start(ocp)
    scale = np.tile([5.0] * 5 + [10.0, 10.0], ocp.Phi.shape[1])
    for i in range(2):
        w = w0 + scale * rng.normal(size=ocp.nw)
        g, fd, _ = _gradient_and_fd(solver, w)
        _assert_close(g, fd, 1e-6, f"robot, sample {i}")


def test_robot_forward_sensitivities_match_finite_differences(robot_setup, rng):
    """Su = dx_t/dw (the paper's S_u Psi, by forward recursion) and Uw = du_t/dw against central FD of
    the rollout itself, at every knot of the coupled plant."""
    ocp = robot_setup
    solver = Solver(ocp)
    w = robot_cold_start(ocp) + np.tile([5.0] * 5 + [10.0, 10.0], ocp.Phi.shape[1]) * rng.normal(size=ocp.nw)
    X, U = solver.rollout(w)
    Su, Uw = solver.sensitivities(X, U)
    assert_numdiff(
        Su.reshape(-1, ocp.nw), lambda ww: solver.rollout(ww)[0].reshape(-1), w, rtol=1e-6, label="robot Su"
    )
    assert_numdiff(
        Uw.reshape(-1, ocp.nw), lambda ww: solver.rollout(ww)[1].reshape(-1), w, rtol=1e-6, label="robot Uw"
    )


def test_line_search_slope_is_the_derivative_of_the_cost_it_scores(human_ocp, rng):
    """STYLE item 4: the line search tests the cost along the step with the slope 2 gw . dw; that slope
    is the directional derivative of the very cost ``evaluate`` returns (FD along the damped GN step)."""
    solver = Solver(human_ocp)
    w = cold_start(human_ocp) + np.tile([5.0] * 5 + [20.0, 20.0], 5) * rng.normal(size=human_ocp.nw)
    _, _, (_cur, _Su, _Uw, gw, Hw) = _gradient_and_fd(solver, w)
    D = np.diag(np.diag(Hw))
    for mu in (1e-6, 1e-2, 1.0):
        v = np.linalg.solve(Hw + mu * D, -gw)
        slope = 2.0 * gw @ v
        assert slope < 0  # a descent direction
        h = 1e-6
        fd = (solver.evaluate(w + h * v).total - solver.evaluate(w - h * v).total) / (2 * h)
        assert slope == pytest.approx(fd, rel=1e-6), f"mu {mu}: slope {slope:.6e}, FD {fd:.6e}"


# --- status semantics ----------------------------------------------------------------------------


def test_max_iter_one_reports_max_iterations(human_ocp):
    result = solve(human_ocp, cold_start(human_ocp), settings=Settings(max_iter=1))
    assert result.iterations == 1
    assert result.status == "max_iterations" and not result.converged
    assert result.costs.shape == (2,) and result.costs[1] < result.costs[0]


def test_warm_start_at_a_converged_solution_converges_at_once(human_ocp):
    first = solve(human_ocp, cold_start(human_ocp))
    assert first.converged, first.status
    again = solve(human_ocp, first.w)
    assert again.converged and again.iterations <= 1
    assert again.cost <= first.cost * (1 + 1e-9)
    assert np.allclose(again.costs[0], first.cost, rtol=1e-12)


@pytest.mark.parametrize("smoothing", [0.0, 0.05])
def test_box_penalty_residual_and_jacobian(smoothing, rng):
    """The joint-limit penalty: hinge values by hand, softplus tends to the hinge far outside the box and
    to zero far inside, and its Jacobian matches finite differences wherever y is (inside, near a
    bound, outside)."""
    from pinsts.tasks.costs import BoxPenalty

    nx, T, dt, w = 4, 6, 0.02, 100.0
    S = np.eye(nx)[:2]
    term = BoxPenalty("limits", S, np.array([-1.0, 0.0]), np.array([1.0, 2.0]), w, dt, smoothing)
    U = np.zeros((T, 1))
    X = np.zeros((T + 1, nx))
    X[1:, 0] = np.linspace(-2.0, 2.0, T)  # crosses both bounds
    X[1:, 1] = np.linspace(-0.3, 2.4, T) + 0.01 * rng.standard_normal(T)
    res = term(X, U, True)
    hinge = np.sqrt(w * dt) * (X[1:, :2] - np.clip(X[1:, :2], [-1.0, 0.0], [1.0, 2.0]))
    if smoothing == 0.0:
        np.testing.assert_allclose(res.r, hinge, rtol=0, atol=1e-15)
    else:
        far = np.abs(hinge) > 20 * smoothing * np.sqrt(w * dt)
        np.testing.assert_allclose(res.r[far], hinge[far], rtol=1e-6)
        deep = BoxPenalty("limits", S, np.array([-10.0, -10.0]), np.array([10.0, 10.0]), w, dt, smoothing)
        assert np.abs(deep(X, U, False).r).max() < 1e-12
    knots = res.knots

    def r_of(x_flat):
        Xp = X.copy()
        Xp[knots] = x_flat.reshape(len(knots), nx)
        return term(Xp, U, False).r.reshape(-1)

    J = np.zeros((len(knots) * 2, len(knots) * nx))
    for i in range(len(knots)):
        J[2 * i : 2 * i + 2, nx * i : nx * i + nx] = res.Jx[i]
    if smoothing == 0.0:  # the hinge is not differentiable at a bound: keep the samples off them
        assert np.all(np.abs(np.abs(X[1:, :2]) - 1.0) > 1e-3)
    assert_numdiff(J, r_of, X[knots].reshape(-1), rtol=1e-6, eps=1e-7, label=f"BoxPenalty eps={smoothing}")
