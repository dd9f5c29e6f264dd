"""Batch iLQR over control primitives (issue 3, issue 4): exactness on a linear-quadratic problem, the
reduced gradient and the forward sensitivities against central finite differences on the real human
and coupled human-robot problems, one cost for the step and the line search, and the status rules."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from itertools import pairwise

import numpy as np
import pytest
from helpers import assert_numdiff, numdiff

from pinsts.cost import Cost, Residual, Term
from pinsts.ilqr import OCP, Settings, Solver, Start, solve
from pinsts.primitives import psi, rbf
from pinsts.tasks.costs import BoxPenalty, ControlRegularisation, Imitation, StateTarget
from pinsts.tasks.human import HumanTask, Situation, cold_start, human_problem
from pinsts.tasks.robot import cold_start as robot_cold_start
from pinsts.tasks.robot import robot_problem

# --- a linear-quadratic problem ------------------------------------------------------------------
#
# The solver reaches the dynamics only through the plant: ``Plant.step`` (x+ = f(x, u), in the
# control law's rollout) and ``Plant.derivatives`` (A, B along a trajectory, for the forward
# sensitivities); it also asks for ``model``/``create_data()`` (a workspace: no frame is read here, so no
# kinematics pass runs), ``force_points``, ``nv``, ``nx`` and ``nu``. So a linear plant x+ = A x + B u is a
# plant of a few lines, solved by the real, unmodified ``Solver``: everything (the rollout, the
# sensitivities, the residual Jacobians, the Gauss-Newton step, the damping, the geodesic acceleration, the
# line search, the convergence rule) is the real code.


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """x+ = A x + B u, A (nx, nx), B (nx, nu)."""

    A: np.ndarray
    B: np.ndarray
    force_points: tuple = ()
    model: None = None  # no Pinocchio model: no frame is read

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

    def step(self, data, x, u):
        return self.A @ x + self.B @ u

    def derivatives(self, data, X, U, kin=None):
        T = U.shape[0]
        return np.broadcast_to(self.A, (T,) + self.A.shape), np.broadcast_to(self.B, (T,) + self.B.shape)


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
    items = (
        ("final", StateTarget(S_final, np.array([1.0, -0.5, 0.0, 0.0]), knots=-1), np.array([1e3, 1e3, 1e2, 1e2])),
        ("mid", StateTarget(S_pos, np.array([0.4, 0.3]), knots=[T // 2]), np.array([10.0, 10.0])),
        ("effort", ControlRegularisation(), np.array([1.0, 2.0])),
    )
    x0 = rng.normal(size=4) * 0.1
    ocp = OCP(plant=plant, x0=x0, Phi=rbf(T, n_basis), channels=(0, 1), cost=Cost(items, dt))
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
    for _, term, weight in ocp.cost.items:
        if isinstance(term, StateTarget):
            knots = np.atleast_1d(np.arange(T + 1)[term.knots])
            sw = np.sqrt(weight)
            for k in knots:
                block = slice(k * nx, (k + 1) * nx)
                rows.append(sw[:, None] * (term.S @ Xw[block]))
                offsets.append(sw * (term.S @ X0[block] - term.target))
        else:  # ControlRegularisation: sqrt(w dt) u_t, u_t = Psi_t w
            sw = np.sqrt(weight * ocp.cost.dt)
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
    result = Solver(lq, settings=Settings(mu0=0.0, geodesic=geodesic, max_iter=10)).solve()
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
    result = Solver(lq, settings=settings).solve()
    assert result.converged and result.iterations <= 3
    assert c_star * (1 - 1e-12) <= result.cost <= c_star + settings.tol * result.cost


def test_linear_solver_stub_matches_the_dense_model(lq, rng):
    """The stub's rollout and sensitivities agree with the dense eq. (2)-(3) construction (so the LQ
    test exercises the solver, not an inconsistent stub)."""
    w = rng.normal(size=lq.nw)
    s = Solver(lq)
    X, U = s.rollout(w)
    Su, Uw, _ = s.problem.linearise(X, U)
    assert_numdiff(Su.reshape(-1, lq.nw), lambda ww: s.rollout(ww)[0].reshape(-1), w, rtol=1e-8, label="Su")
    assert_numdiff(Uw.reshape(-1, lq.nw), lambda ww: s.rollout(ww)[1].reshape(-1), w, rtol=1e-8, label="Uw")


# --- the reduced gradient on the real problems ---------------------------------------------------


def _gradient_and_fd(solver: Solver, w: np.ndarray, eps: float = 1e-6):
    """(2 gw, FD of evaluate(w).total): the solver's dc/dw (c = sum r^2) and central differences."""
    cur = solver.evaluate(w)
    Su, Uw, residuals = solver.problem.linearise(cur.X, cur.U)
    gw, Hw, _Jw, r = solver.problem.gauss_newton(Su, Uw, residuals)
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


def _inactive_terms(solver: Solver, w: np.ndarray) -> list[str]:
    """The names of the cost terms whose residuals are all zero at w (their Jacobians go unchecked)."""
    X, U = solver.rollout(w)
    return [name for name, c in solver.term_costs(X, U).items() if c == 0.0]


def test_human_reduced_gradient_matches_finite_differences(human_ocp):
    """Real human problem, gravity feed-forward in the control law, two random w around the cold start,
    drawn so that every weighted term is active (the hinge terms, the CoM and the hand's box included)."""
    assert human_ocp.law.gravity is not None
    solver = Solver(human_ocp)
    w_cold = cold_start(human_ocp)
    scale = np.tile([10.0] * 5 + [40.0, 40.0], human_ocp.Phi.shape[1])  # N m, N
    for seed in (0, 2):
        w = w_cold + scale * np.random.default_rng(seed).normal(size=human_ocp.nw)
        assert not _inactive_terms(solver, w), (seed, _inactive_terms(solver, w))
        g, fd, _ = _gradient_and_fd(solver, w)
        _assert_close(g, fd, 1e-6, f"human, sample {seed}")


def test_human_reduced_gradient_with_imitation_term(human_ocp, rng):
    """The imitation term of eq. (9) as an extra term: part of the cost the gradient differentiates."""
    T = human_ocp.T
    q_desired = np.linspace(human_ocp.x0[:5], np.zeros(5), T + 1) + 0.05 * rng.normal(size=(T + 1, 5))
    imitation = Cost((("imitation", Imitation(q_desired, np.arange(5)), 1.0),), human_ocp.plant.dt)
    solver = Solver(human_ocp, extra=imitation)
    w = cold_start(human_ocp) + np.tile([5.0] * 5 + [20.0, 20.0], 5) * rng.normal(size=human_ocp.nw)
    g, fd, (cur, *_) = _gradient_and_fd(solver, w)
    assert cur.total > cur.cost  # the imitation term is active
    _assert_close(g, fd, 1e-6, "human + imitation")


def test_robot_reduced_gradient_matches_finite_differences(robot_setup):
    """The coupled plant: the human under u_H* and F', the robot under its compensating control law
    (g_R(q_R) + J_ee^T F' + Psi w) and -F' at the end-effector (issue 4's coupled Jacobians); at two
    samples where every weighted term is active (both CoM hinges included)."""
    ocp = robot_setup
    assert ocp.law.gravity is not None and ocp.law.compensate is not None
    solver = Solver(ocp)
    w0 = robot_cold_start(ocp)
    scale = np.tile([5.0] * 5 + [10.0, 10.0], ocp.Phi.shape[1])
    for seed in (5, 7):
        w = w0 + scale * np.random.default_rng(seed).normal(size=ocp.nw)
        assert not _inactive_terms(solver, w), (seed, _inactive_terms(solver, w))
        g, fd, _ = _gradient_and_fd(solver, w)
        _assert_close(g, fd, 1e-6, f"robot, sample {seed}")


CONTROL_LAWS = {  # the robot problem's control law, and variants of its bias: (changes, sample seed, rtol)
    "as built": ({}, 7, 1e-6),
    # not a physical controller: its rollout is chaotic (|dX/dw| ~ 1e5), so central differences are
    # good to about 1e-5 here; a swapped frame in the Jacobians is an O(1) error
    "compensating at the hand": ({"compensate": 0}, 0, 1e-4),
    "tracking alone": ({"gravity": None, "compensate": None}, 7, 1e-6),
}


@pytest.mark.parametrize("law", list(CONTROL_LAWS))
def test_robot_forward_sensitivities_match_finite_differences(robot_setup, law):
    """Su = dx_t/dw (the paper's S_u Psi, by forward recursion) and Uw = du_t/dw against central FD of
    the rollout itself, at every knot of the coupled plant. The robot problem compensates the force at
    the end-effector, the frame the tracking spring also pulls; compensating it at the human's hand
    (force point 0) keeps the three frames of the control law's Jacobians apart, and the tracking
    spring alone is a bias of its own."""
    changes, seed, rtol = CONTROL_LAWS[law]
    ocp = replace(robot_setup, law=replace(robot_setup.law, **changes))
    solver = Solver(ocp)
    rng = np.random.default_rng(seed)  # a sample whose rollout stays finite under the law
    w = robot_cold_start(ocp) + np.tile([5.0] * 5 + [10.0, 10.0], ocp.Phi.shape[1]) * rng.normal(size=ocp.nw)
    X, U = solver.rollout(w)
    assert np.all(np.isfinite(X))
    Su, Uw, _ = solver.problem.linearise(X, U)
    assert_numdiff(
        Su.reshape(-1, ocp.nw), lambda ww: solver.rollout(ww)[0].reshape(-1), w, rtol=rtol, label="robot Su"
    )
    assert_numdiff(
        Uw.reshape(-1, ocp.nw), lambda ww: solver.rollout(ww)[1].reshape(-1), w, rtol=rtol, label="robot Uw"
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


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_known_rollout_is_evaluated_with_the_solvers_own_costs(human_ocp, backend, rng):
    """``evaluate_rollout``: another solver's rollout of the same weights (without the extra cost) given
    this solver's costs, the same residuals and sums as its own evaluation, without a rollout; its
    model minimum and solve from there are a fresh solver's."""
    w0 = cold_start(human_ocp) + 0.3
    q = np.arange(human_ocp.plant.nx)[human_ocp.plant.layout.human_q]
    extra = Cost((("imitation", Imitation(rng.normal(size=(human_ocp.T + 1, len(q))), q), 2.0),), human_ocp.plant.dt)
    settings = Settings(max_iter=4)
    known = Solver(human_ocp, backend=backend).evaluate(w0)
    own = Solver(human_ocp, extra, settings, backend)
    want = own.evaluate(w0)
    want_minimum = own.model_minimum(own.model_at(want))
    want_solve = Solver(human_ocp, extra, settings, backend).solve(w0)
    solver = Solver(human_ocp, extra, settings, backend)
    got = solver.evaluate_rollout(w0, known.X, known.U)
    assert solver.evaluations == 0
    assert got.cost == pytest.approx(want.cost, rel=1e-12) and got.total == pytest.approx(want.total, rel=1e-12)
    np.testing.assert_allclose(got.r, want.r, rtol=1e-12, atol=1e-12)
    assert got.total > got.cost  # the extra's rows were added
    start = solver.model_at(got)
    assert solver.model_minimum(start) == pytest.approx(want_minimum, rel=1e-9) and solver.evaluations == 0
    solved = solver.solve(start=start)
    assert solved.iterations == want_solve.iterations
    np.testing.assert_allclose(solved.w, want_solve.w, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_solve_from_a_start_makes_neither_its_rollout_nor_its_model_again(human_ocp, backend):
    """A solve from a ``Start`` (an evaluation, or ``model_at``'s evaluation and model) starts from that
    rollout (and model): the same iterations and weights as a solve from the weights, one rollout (and
    one linearisation) fewer. A solver keeps nothing between calls: after an evaluation, a solve from
    weights rolls them out anew."""
    w0 = cold_start(human_ocp) + 0.3
    settings = Settings(max_iter=6)

    def counted(first=None):  # (result, rollouts and linearisations of the solve)
        solver = Solver(human_ocp, settings=settings, backend=backend)
        start = None
        if first == "evaluate":
            start = Start(solver.evaluate(w0))
        elif first == "model_at":
            start = solver.model_at(solver.evaluate(w0))
        linearisations = []
        solver.direction = lambda cur, own=solver.direction: linearisations.append(1) or own(cur)
        before = solver.evaluations
        result = solver.solve(None if start else w0, start=start)
        return result, solver.evaluations - before, len(linearisations)

    want, rollouts, linearisations = counted()
    for first in ("evaluate", "model_at"):
        got, n, k = counted(first)
        assert got.iterations == want.iterations and np.array_equal(got.w, want.w), first
        assert np.array_equal(got.costs, want.costs)
        assert n == rollouts - 1 and k == linearisations - (first == "model_at"), first
    solver = Solver(human_ocp, settings=settings, backend=backend)
    solver.evaluate(w0)
    before = solver.evaluations
    again = solver.solve(w0)
    assert solver.evaluations - before == rollouts and np.array_equal(again.w, want.w)


@pytest.mark.parametrize("smoothing", [0.0, 0.05])
def test_box_penalty_residual_and_jacobian(smoothing, rng):
    """The joint-limit penalty: hinge values by hand, softplus tends to the hinge far outside the box and
    to zero far inside, and its Jacobian matches finite differences wherever y is (inside, near a
    bound, outside)."""
    nx, T = 4, 6
    S = np.eye(nx)[:2]
    term = BoxPenalty(S, np.array([-1.0, 0.0]), np.array([1.0, 2.0]), smoothing)
    U = np.zeros((T, 1))
    X = np.zeros((T + 1, nx))
    X[1:, 0] = np.linspace(-2.0, 2.0, T)  # crosses both bounds
    X[1:, 1] = np.linspace(-0.3, 2.4, T) + 0.01 * rng.standard_normal(T)
    res = term.calcDiff(None, X, U)
    hinge = X[1:, :2] - np.clip(X[1:, :2], [-1.0, 0.0], [1.0, 2.0])
    if smoothing == 0.0:
        np.testing.assert_allclose(res.r, hinge, rtol=0, atol=1e-15)
    else:
        far = np.abs(hinge) > 20 * smoothing
        np.testing.assert_allclose(res.r[far], hinge[far], rtol=1e-6)
        deep = BoxPenalty(S, np.array([-10.0, -10.0]), np.array([10.0, 10.0]), smoothing)
        assert np.abs(deep.calc(None, X, U).r).max() < 1e-12
    knots = res.knots

    def r_of(x_flat):
        Xp = X.copy()
        Xp[knots] = x_flat.reshape(len(knots), nx)
        return term.calc(None, Xp, U).r.reshape(-1)

    J = np.zeros((len(knots) * 2, len(knots) * nx))
    for i in range(len(knots)):
        J[2 * i : 2 * i + 2, nx * i : nx * i + nx] = res.Jx[i]
    if smoothing == 0.0:  # the hinge is not differentiable at a bound: keep the samples off them
        assert np.all(np.abs(np.abs(X[1:, :2]) - 1.0) > 1e-3)
    assert_numdiff(J, r_of, X[knots].reshape(-1), rtol=1e-6, eps=1e-7, label=f"BoxPenalty eps={smoothing}")

# --- a nonlinear toy residual problem: the line search, the geodesic step, stalls and tol ----------
#
# One control step (T = 1, Phi = [[1]]) and every channel decided, so u_0 = w; the plant does not move
# (x+ = x), so only the term below shapes the cost: r(w) with its Jacobian, by hand.


@dataclass(frozen=True, eq=False)
class WeightResidual(Term):
    """A cost term ``r(w)`` of the decision itself (u_0 = w): ``fun`` (n,) -> (m,), ``jac`` -> (m, n)."""

    fun: object
    jac: object
    running: bool = False

    def residual(self, kin, X, U, derivatives):
        w = U[0]
        r = np.atleast_1d(self.fun(w))[None]
        Ju = np.atleast_2d(self.jac(w))[None] if derivatives else None
        return Residual(np.array([0]), r, None, Ju)


def toy_solver(fun, jac, n, **settings) -> Solver:
    """The real solver on ``sum r(w)**2`` (w of size n), no damping unless asked for."""
    plant = LinearPlant(np.eye(2), np.zeros((2, n)))
    ocp = OCP(plant=plant, x0=np.zeros(2), Phi=np.ones((1, 1)), channels=tuple(range(n)),
              cost=Cost((("toy", WeightResidual(fun, jac), 1.0),), 1.0))
    return Solver(ocp, settings=Settings(**{"mu0": 0.0, **settings}))


def rosenbrock(w):
    return np.array([10.0 * (w[1] - w[0] ** 2), 1.0 - w[0]])


def rosenbrock_jacobian(w):
    return np.array([[-20.0 * w[0], 10.0], [-1.0, 0.0]])


def solve_recording(solver, w0):
    """Solve from w0; returns (result, [w after each accepted iteration])."""
    steps = []
    result = solver.solve(np.array(w0, dtype=float), callback=lambda i, cur: steps.append(cur.w.copy()))
    return result, steps


def test_toy_jacobians_match_finite_differences():
    """The hand-written Jacobians the toy tests rely on."""
    w = np.array([0.3, -0.7])
    assert_numdiff(rosenbrock_jacobian(w), rosenbrock, w, rtol=1e-8, label="rosenbrock")
    assert_numdiff(np.array([[1.0 / (1.0 + 0.49)]]), np.arctan, np.array([0.7]), rtol=1e-8, label="arctan")


def test_an_overshooting_step_is_halved_until_the_cost_drops_enough():
    """Rosenbrock from (-1.2, 1): the Gauss-Newton step v = (2.2, -4.84) (hand-solved: r_2 = 0 gives
    dw_0, then r_1's linearisation dw_1) overshoots; its geodesic correction a = (0, 2 dw_0^2) is too
    large (2|a| > 0.75|v|) and dropped. Trials at alpha = 1, 1/2, 1/4, 1/8 raise the cost
    (hand-computed: 2342, 206, 42.7, 24.9 against 24.2); alpha = 1/16 lowers it (22.9): the first
    iterate is w0 + v / 16. Then the solve reaches (1, 1), the cost never rising."""
    w0 = np.array([-1.2, 1.0])
    v = np.array([2.2, 1.44 + 2 * -1.2 * 2.2 - 1.0])  # dw_1 = x^2 + 2 x dx - y
    assert v == pytest.approx([2.2, -4.84])
    solver = toy_solver(rosenbrock, rosenbrock_jacobian, 2)
    trial = [float(np.sum(rosenbrock(w0 + v / 2**k) ** 2)) for k in range(5)]
    c0 = float(np.sum(rosenbrock(w0) ** 2))
    assert all(c > c0 for c in trial[:4]) and trial[4] < c0
    result, steps = solve_recording(solver, w0)
    assert np.allclose(steps[0], w0 + v / 16, rtol=0, atol=1e-12)
    assert result.converged and np.allclose(result.w, [1.0, 1.0], atol=1e-6)
    assert np.all(np.diff(result.costs) < 0), result.costs


def test_the_geodesic_acceleration_corrects_the_step_along_the_curved_valley():
    """Rosenbrock from (0.9, 0.5): v = (0.1, 0.49); the residuals are quadratic, r_vv = (-20 v_0^2, 0)
    exactly, so a = -J^-1 r_vv = (0, 2 v_0^2) = (0, 0.02) and w0 + v + a / 2 = (1, 1), the minimum,
    in one step (the next only cleans up rounding). Without it the step stops at (1, 0.99); with a's sign flipped at (1, 0.98)."""
    w0 = [0.9, 0.5]
    result, steps = solve_recording(toy_solver(rosenbrock, rosenbrock_jacobian, 2), w0)
    assert np.allclose(steps[0], [1.0, 1.0], rtol=0, atol=1e-12)
    assert result.converged and result.iterations <= 2 and result.cost < 1e-20
    _, plain = solve_recording(toy_solver(rosenbrock, rosenbrock_jacobian, 2, geodesic=False), w0)
    assert np.allclose(plain[0], [1.0, 0.99], rtol=0, atol=1e-12)


def _newton_overshoot(ratio: float) -> float:
    """w0 > 0 whose Newton step on r = arctan(w) lands at |r| = sqrt(ratio) |r(w0)|, by bisection
    (ratio 1 is the 2-cycle w -> -w at w0 = 1.3917...)."""
    def excess(w):
        w1 = w - np.arctan(w) * (1.0 + w * w)
        return np.arctan(w1) ** 2 - ratio * np.arctan(w) ** 2

    lo, hi = 1.0, 2.0  # excess < 0 at 1 (Newton contracts), > 0 at 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) < 0 else (lo, mid)
    return hi


def test_the_line_search_refuses_a_step_that_raises_the_cost_a_little():
    """arctan(w) from a w0 whose full Newton step raises the cost by 1e-5 relative (less than the Armijo
    slack 2e-4 c a sign error would grant): the full step is refused, the half step accepted, and no
    accepted iteration ever raises the cost."""
    w0 = _newton_overshoot(1.0 + 1e-5)
    solver = toy_solver(np.arctan, lambda w: np.array([[1.0 / (1.0 + w[0] ** 2)]]), 1, geodesic=False)
    result, steps = solve_recording(solver, [w0])
    full = w0 - np.arctan(w0) * (1.0 + w0**2)
    assert np.arctan(full) ** 2 > np.arctan(w0) ** 2  # the full step would raise the cost
    assert steps[0] == pytest.approx([0.5 * (w0 + full)], abs=1e-12)
    assert np.all(np.diff(result.costs) <= 0), result.costs
    assert result.converged and abs(result.w[0]) < 1e-6


def test_a_line_search_that_finds_no_decrease_stalls_without_moving():
    """A term whose Jacobian has the wrong sign: every step the model promises ascends the true cost.
    All (max_damping_raises + 1) x 7 trials (alpha = 1 ... 1/64) are refused: 'stalled', w unchanged."""
    solver = toy_solver(rosenbrock, lambda w: -rosenbrock_jacobian(w), 2, geodesic=False)
    w0 = np.array([-1.2, 1.0])
    result = solver.solve(w0)
    assert result.status == "stalled" and not result.converged and result.iterations == 0
    assert np.array_equal(result.w, w0) and result.costs.shape == (1,)
    s = solver.settings
    assert solver.evaluations == 1 + (s.max_damping_raises + 1) * 7


def test_a_non_finite_start_stalls_at_once():
    solver = toy_solver(lambda w: 1.0 / w, lambda w: np.diag(-1.0 / w**2), 1)
    with np.errstate(divide="ignore"):
        result = solver.solve(np.zeros(1))
    assert result.status == "stalled" and result.iterations == 0 and not np.isfinite(result.cost)


def _exponential_fit():
    """A nonzero-residual least-squares fit, r_i = a exp(b t_i) - y_i: Gauss-Newton converges linearly,
    here by a factor of about 7.5 per iteration from 1e-2 on, less than 10: a rule 10 times looser
    would stop one iterate early, where the predicted decrease is still above tol."""
    t = np.linspace(0.0, 1.0, 8)
    y = np.exp(t) + 3.0 * np.cos(3.0 * t)

    def fun(w):
        return w[0] * np.exp(w[1] * t) - y

    def jac(w):
        e = np.exp(w[1] * t)
        return np.column_stack([e, w[0] * t * e])

    return fun, jac


def _predicted_relative_decrease(fun, jac, w):
    """g^T H^-1 g / c with g = J^T r, H = J^T J: what the undamped Gauss-Newton step promises."""
    r, J = fun(w), jac(w)
    g = J.T @ r
    return float(g @ np.linalg.solve(J.T @ J, g) / np.sum(r**2))


@pytest.mark.parametrize("tol", [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9])
def test_the_solve_stops_exactly_when_the_predicted_decrease_falls_below_tol(tol):
    """The convergence rule, recomputed outside the solver: at every iterate before the last the
    predicted relative decrease is above tol, at the last at most tol."""
    fun, jac = _exponential_fit()
    assert_numdiff(jac(np.array([0.5, 2.0])), fun, np.array([0.5, 2.0]), rtol=1e-8, label="fit")
    w0 = np.array([0.2, 2.5])
    result, steps = solve_recording(toy_solver(fun, jac, 2, tol=tol, mu0=1e-6), w0)
    assert result.converged
    predicted = [_predicted_relative_decrease(fun, jac, w) for w in [w0, *steps]]
    tail = [p for p in predicted if p < 1e-2]
    assert max(a / b for a, b in pairwise(tail)) < 10  # the premise above
    assert all(p > tol for p in predicted[:-1]), (tol, predicted)
    assert predicted[-1] <= tol, (tol, predicted)


def test_summary_is_the_json_record_of_the_result():
    """What the experiments store per solve (docs/file-formats.md): these five keys, the result's own values."""
    result = toy_solver(rosenbrock, rosenbrock_jacobian, 2).solve(np.array([0.9, 0.5]))
    summary = result.summary()
    assert summary == {
        "iterations": result.iterations,
        "converged": True,
        "status": "converged",
        "time_s": result.time_s,
        "cost": result.cost,
    }
    assert json.loads(json.dumps(summary)) == summary and 0 < result.time_s < 1
