"""The compiled core against the Python path (issue 15): the same rollouts, kinematics, derivatives and
sensitivities to 1e-12 on both problems, and the same solves to 1e-8."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from pinsts import core
from pinsts.backend import COMPILED, PYTHON, PythonProblem
from pinsts.backend.compiled import CoreFactor
from pinsts.backend.python import NumpyFactor
from pinsts.control import rollout
from pinsts.ilqr import Settings, Solver, solve
from pinsts.kinematics import Workspace
from pinsts.models import human
from pinsts.situation import Situation
from pinsts.tasks.human import cold_start, human_problem
from pinsts.tasks.robot import robot_problem

PYTHON_ONLY = os.environ.get(core.ENV, "").strip().lower() == "python"
pytestmark = pytest.mark.skipif(PYTHON_ONLY, reason=f"{core.ENV}=python: the Python path only, by choice")


def test_the_compiled_core_was_built():
    """`make test` builds it (a C++ compiler is installed if missing): its absence is a failed build."""
    assert core.available(), f"pinsts._core did not load ({core.why()}); rebuild with `make` (needs g++)"


@pytest.fixture(scope="module")
def problems():
    """The human problem of a disabled person and the robot problem that follows its solution."""
    situation = Situation(75.0, 1.75, (10.0, 300.0, 30.0))
    h = human(situation.mass, situation.height)
    hocp = human_problem(situation, agent=h)
    hres = solve(hocp, cold_start(hocp), backend="python")
    return {"human": hocp, "robot": robot_problem(h, hocp, hres)}


def _sample(ocp, seed):
    rng = np.random.default_rng(seed)
    scale = np.tile([5.0] * 5 + [20.0, 20.0], ocp.Phi.shape[1])
    return rng.normal(size=ocp.nw) * scale


def _close(a, b, label, rtol=1e-12):
    err = np.abs(np.asarray(a) - np.asarray(b)).max() / max(np.abs(np.asarray(b)).max(), 1e-300)
    assert err <= rtol, f"{label}: max |compiled - python| / max |python| = {err:.2e}"


@pytest.mark.parametrize("problem", ["human", "robot"])
def test_rollout_and_kinematics_equal_the_python_path(problems, problem):
    ocp = problems[problem]
    p = ocp.plant
    w = _sample(ocp, 1)
    X_py, U_py = PYTHON.problem(ocp).rollout(w)
    X_c, U_c = COMPILED.problem(ocp).rollout(w)
    assert np.all(np.isfinite(X_py))
    _close(X_c, X_py, f"{problem} states")
    _close(U_c, U_py, f"{problem} applied controls")
    frames = [f for f, _ in p.force_points]
    kin_py = Workspace(p.model).kinematics(X_py, frames)
    kin_c = Workspace(p.model, backend=COMPILED).kinematics(X_py, frames)
    for f in frames:
        _close(kin_c.P[f], kin_py.P[f], f"{problem} frame {f} positions")
        _close(kin_c.J[f], kin_py.J[f], f"{problem} frame {f} Jacobians")


@pytest.mark.parametrize("problem", ["human", "robot"])
def test_derivatives_sensitivities_and_residuals_equal_the_python_path(problems, problem):
    ocp = problems[problem]
    w = _sample(ocp, 2)
    py, c = PYTHON.problem(ocp), COMPILED.problem(ocp)
    X, U = py.rollout(w)
    kin = py.workspace.kinematics(X, py.frames)
    A_py, B_py = py.derivatives(X, U, kin)
    A_c, B_c = c.derivatives(X, U, kin)
    _close(A_c, A_py, f"{problem} A")
    _close(B_c, B_py, f"{problem} B")
    K_py = py.law_jacobians(X, U, kin)
    K_c = c.law_jacobians(X, U, kin)
    for name, a, b in zip(("Kx", "KF"), K_c, K_py):
        if np.any(b):
            _close(a, b, f"{problem} law {name}")
    Su_py, Uw_py, res_py = py.linearise(X, U)
    Su_c, Uw_c, res_c = c.linearise(X, U)
    _close(Su_c, Su_py, f"{problem} Su", rtol=1e-11)
    _close(Uw_c, Uw_py, f"{problem} Uw", rtol=1e-11)
    # the cost terms: the compiled twin's residuals and their Jacobian in w, stacked, against the
    # Python terms' assembled by the Python path's Gauss-Newton (from the same Su, Uw), term by term
    assert c.program is not None, "every term of the task costs has a compiled twin"
    gw_py, Hw_py, Jw_py, r_py = py.gauss_newton(Su_py, Uw_py, res_py)
    gw_c, Hw_c, Jw_c, r_c = c.gauss_newton(Su_py, Uw_py, c.program_jacobian(X, U, Su_py, Uw_py))
    rows = np.cumsum([0] + [res.r.size for res in res_py])
    for i, name in enumerate(ocp.cost.names):
        block = slice(rows[i], rows[i + 1])
        _close(r_c[block], r_py[block], f"{problem} {name} residuals")
        if np.any(Jw_py[block]):
            _close(Jw_c[block], Jw_py[block], f"{problem} {name} Jacobian in w")
    _close(gw_c, gw_py, f"{problem} gradient gw")
    _close(Hw_c, Hw_py, f"{problem} Gauss-Newton Hessian Hw")
    # the solver's own call: the whole linearisation at once, the same Jw and r as step by step, but
    # only the rows whose Jacobian in w is not zero
    _, _, fused = c.linearise(X, U, sensitivities=False)
    Jw_steps, r_steps, _ = c.linearise(X, U)[2]
    dropped = np.setdiff1d(np.arange(len(r_steps)), fused.rows)
    assert 0 < len(dropped) < len(r_steps) and not np.any(Jw_steps[dropped])
    assert np.array_equal(fused.Jw, Jw_steps[fused.rows]) and np.array_equal(fused.r, r_steps[fused.rows])
    e_py, e_c = py.evaluate(w), c.evaluate(w)
    _close(e_c.r, e_py.r, f"{problem} evaluated residuals")
    _close([e_c.cost, e_c.total], [e_py.cost, e_py.total], f"{problem} emulation and total cost")


class _PythonLoop:
    """The Python path's damped step (``PythonProblem.damped_step``: its line search, geodesic probe and
    damping raises) run on a compiled problem's own evaluations and factor."""

    def __init__(self, solver):
        self.solver = solver

    def damped_step(self, d, cur, mu):
        return tuple(PythonProblem.damped_step(self.solver.problem, d, cur, mu, self.solver.settings))


@pytest.mark.parametrize("problem", ["human", "robot"])
def test_the_compiled_damped_step_takes_the_python_loops_steps(problems, problem):
    """The damped step in the core (``_core.Problem.damped_step``: the line search, the geodesic probe,
    the damping raises) against the Python loop's own, on the same compiled evaluations and the same
    Gauss-Newton model: the same step length, damping and number of rollouts, the same weights and costs
    to 1e-12. From the cold start (its first steps backtrack), then with settings changed on the solver
    (only the full step tried, alpha_min = 0.75, and a stricter decrease, armijo = 0.5: the damping is
    raised until one is accepted)."""
    from dataclasses import replace

    ocp = problems[problem]
    c = Solver(ocp, backend="compiled")
    py = _PythonLoop(c)
    assert c.problem.bound is not None
    cur = c.evaluate(cold_start(ocp))
    raised = 0
    for settings in (c.settings, replace(c.settings, alpha_min=0.75, armijo=0.5)):
        c.settings = settings
        mu = settings.mu0
        for _ in range(3):
            d = c.direction(cur)
            n_c = c.evaluations
            got, alpha_c, mu_c = c.damped_step(d, cur, mu)
            n_py = c.evaluations
            want, alpha_py, mu_py = py.damped_step(d, cur, mu)
            assert got is not None and want is not None
            assert (alpha_c, mu_c) == (alpha_py, mu_py)
            assert n_py - n_c == c.evaluations - n_py >= 2  # the probe and at least one trial
            _close(got.w, want.w, f"{problem} accepted weights")
            _close(got.X, want.X, f"{problem} accepted states")
            _close([got.cost, got.total], [want.cost, want.total], f"{problem} accepted costs")
            _close(got.r, want.r, f"{problem} accepted residuals")
            raised += mu_c > mu
            cur, mu = got, c.next_damping(mu_c, alpha_c)
    assert raised > 0, "no damping raise was exercised"
    # a model whose damped matrix is not positive definite (Hw negated): both factor it by least squares,
    # and take the same steps (the damping raised until -Hw + mu D is positive definite, or a stall)
    d = c.direction(cur)
    d = replace(d, Hw=-d.Hw)
    assert not np.all(np.linalg.eigvalsh(d.Hw + settings.mu0 * d.D) > 0)
    n_c = c.evaluations
    got, alpha_c, mu_c = c.damped_step(d, cur, settings.mu0)
    n_py = c.evaluations
    want, alpha_py, mu_py = py.damped_step(d, cur, settings.mu0)
    assert (alpha_c, mu_c, n_py - n_c) == (alpha_py, mu_py, c.evaluations - n_py)
    assert (got is None) == (want is None)
    if got is not None:
        _close(got.w, want.w, f"{problem} accepted weights (indefinite model)")


def test_the_bound_problem_and_a_timer_that_changes_nothing(problems):
    """The bound problem's open-loop controls are ``OCP.weights_to_controls``' (to 1e-12: its own sums)
    on both problems (the robot's decides a subset of its channels). A timer (the benchmarks'
    instrumentation) hears every stage of every iteration and changes nothing: the same solve, bit for
    bit, on the same path, with as many rollouts."""
    for problem in ("human", "robot"):
        ocp = problems[problem]
        w = _sample(ocp, 7)
        _close(COMPILED.problem(ocp).controls(w), ocp.weights_to_controls(w), f"{problem} controls")
    ocp = problems["human"]
    heard = []
    timed, plain = Solver(ocp, backend="compiled", timer=lambda stage, s: heard.append(stage)), Solver(ocp)
    a, b = timed.solve(cold_start(ocp)), plain.solve(cold_start(ocp))
    assert a.converged and a.iterations == b.iterations and np.array_equal(a.w, b.w)
    assert np.array_equal(a.costs, b.costs) and timed.evaluations == plain.evaluations > 2 * a.iterations
    for stage in ("linearisation", "Gauss-Newton assembly", "damped steps"):
        assert heard.count(stage) >= a.iterations, stage
    python_stages = []
    Solver(ocp, backend="python", settings=Settings(max_iter=2), timer=lambda stage, s: python_stages.append(stage)).solve(
        cold_start(ocp)
    )
    assert {"rollouts", "derivatives", "linearisation", "damped steps"} <= set(python_stages)


def _fused(solver, X, U):
    stacked = solver.problem.linearise(X, U, sensitivities=False)[2]
    return stacked.Jw.copy(), stacked.r.copy(), stacked.rows.copy()


def test_a_linearisation_at_the_last_evaluation_reads_its_recorded_kinematics(problems):
    """The solver linearises at its accepted trial, the last trajectory it evaluated: the compiled
    linearisation then reads the kinematics that evaluation's rollout recorded instead of a pass of its
    own. Both give the same numbers, bit for bit; another trajectory evaluated in between (or a plain
    evaluation of the costs) makes it run its own pass again. The arrays the linearisation keeps from one
    call to the next are shared by every solver on a thread: a robot solver's call in between changes
    nothing of a human solver's."""
    human_ocp, robot_ocp = problems["human"], problems["robot"]
    w, w2 = _sample(human_ocp, 4), _sample(human_ocp, 5)
    fresh = Solver(human_ocp, backend="compiled")
    X, U = fresh.rollout(w)
    want = _fused(fresh, X, U)  # no evaluation before it: its own pass
    s = Solver(human_ocp, backend="compiled")
    e = s.evaluate(w)
    np.testing.assert_array_equal(e.X, X)
    got = _fused(s, e.X, e.U)  # the recorded kinematics
    other = s.evaluate(w2)
    after_other = _fused(s, X, U)  # X is no longer the last evaluation's
    s.problem.program.evaluate(human_ocp.plant.model, s.problem.data, other.X, other.U)
    robot = Solver(robot_ocp, backend="compiled")
    re = robot.evaluate(_sample(robot_ocp, 6))
    _fused(robot, re.X, re.U)  # the thread's shared arrays, at the robot problem's sizes
    s.evaluate(w)
    again = _fused(s, X, U)
    for label, res in (("recorded", got), ("after another", after_other), ("after the robot", again)):
        for a, b in zip(res, want):
            np.testing.assert_array_equal(a, b, err_msg=label)
    assert not np.array_equal(_fused(s, other.X, other.U)[1], want[1])


def test_every_term_kind_has_its_twin_and_a_user_subclass_runs_in_python(problems):
    """The terms the task costs do not hold (the imitation of eq. 9, the torque limits of a real robot's
    problem, a hinged box penalty) against the Python path; and a user's subclass of a built-in term,
    which may compute something else, runs on the Python path (its inherited twin is not used)."""
    from pinsts.cost import Cost
    from pinsts.tasks.costs import BoxPenalty, EffortLimits, Imitation, StateTarget

    ocp = problems["human"]
    T, nx = ocp.T, ocp.plant.nx
    rng = np.random.default_rng(5)
    S = np.eye(nx)[[0, 2, 7]]
    extra = Cost(
        (
            ("imitation", Imitation(rng.normal(size=(T + 1, 3)), np.array([0, 1, 3])), 2.0),
            ("torques", EffortLimits(np.array([0, 1, 2]), np.array([40.0, 30.0, 20.0])), 5.0),
            ("box", BoxPenalty(S, -0.2, np.array([0.3, 0.1, 0.5])), np.array([1.0, 2.0, 3.0])),
            ("at_knots", StateTarget(S, rng.normal(size=(2, 3)), knots=[40, -1]), 7.0),
        ),
        ocp.cost.dt,
    )
    py, c = PYTHON.problem(ocp, extra), COMPILED.problem(ocp, extra)
    assert c.program is not None
    w = _sample(ocp, 3)
    X, U = py.rollout(w)
    Su, Uw, res_py = py.linearise(X, U)
    _, _, Jw_py, r_py = py.gauss_newton(Su, Uw, res_py)
    _, _, Jw_c, r_c = c.gauss_newton(Su, Uw, c.program_jacobian(X, U, Su, Uw))
    n = sum(res.r.size for res in res_py[: len(ocp.cost.items)])
    for i, name in enumerate(extra.names):
        lo = n + sum(res.r.size for res in res_py[len(ocp.cost.items) : len(ocp.cost.items) + i])
        block = slice(lo, lo + res_py[len(ocp.cost.items) + i].r.size)
        assert np.any(r_py[block] != 0.0), f"{name}: the sample leaves the term inactive"
        _close(r_c[block], r_py[block], f"{name} residuals")
        _close(Jw_c[block], Jw_py[block], f"{name} Jacobian in w")

    class Shifted(StateTarget):  # a user's term: its own residual, no twin of its own
        def residual(self, kin, X, U, derivatives):
            res = super().residual(kin, X, U, derivatives)
            return type(res)(res.knots, res.r + 1.0, res.Jx, res.Ju)

    user = Cost((("shifted", Shifted(S, np.zeros(3)), 1.0),), ocp.cost.dt)
    assert COMPILED.problem(ocp, user).program is None
    a, b = Solver(ocp, user, backend="compiled").evaluate(w), Solver(ocp, user, backend="python").evaluate(w)
    _close(a.r, b.r, "a user's term, evaluated on the Python path beside the compiled rollout")
    plain = Cost((("plain", StateTarget(S, np.zeros(3)), 1.0),), ocp.cost.dt)
    assert np.allclose(a.r[-3:] - Solver(ocp, plain, backend="compiled").evaluate(w).r[-3:], 1.0)


@pytest.mark.parametrize("problem", ["human", "robot"])
def test_a_solve_ends_at_the_same_cost_on_both_paths(problems, problem):
    ocp = problems[problem]
    w0 = np.zeros(ocp.nw)
    py = solve(ocp, w0, backend="python")
    c = solve(ocp, w0, backend="compiled")
    assert py.converged and c.converged, (py.status, c.status)
    assert abs(c.cost - py.cost) <= 1e-8 * py.cost, (c.cost, py.cost)
    assert abs(c.iterations - py.iterations) <= 1, (c.iterations, py.iterations)


def test_solves_on_threads_equal_the_same_solves_one_after_the_other(problems):
    """The core lets Python's lock go while it rolls out, linearises and steps: solvers of both problems
    on four threads at once (each its own workspace) end exactly where each ends alone."""
    from concurrent.futures import ThreadPoolExecutor

    starts = [(problems[name], _sample(problems[name], seed) * 0.05) for name in ("human", "robot") for seed in (1, 2)]

    def run(job):
        ocp, w0 = job
        r = Solver(ocp, backend="compiled").solve(w0)
        return r.iterations, r.w, r.costs

    alone = [run(job) for job in starts]
    with ThreadPoolExecutor(max_workers=4) as pool:
        together = list(pool.map(run, starts))
    for (n, w, costs), (n2, w2, costs2) in zip(alone, together):
        assert n == n2 and np.array_equal(w, w2) and np.array_equal(costs, costs2)


def test_a_bad_core_choice_is_one_line():
    code = "from pinsts.ilqr import Solver; from pinsts.tasks.human import human_problem, Situation; " \
        "Solver(human_problem(Situation(80.0, 1.8, (1.0, 1.0, 1.0))))"
    run = subprocess.run([sys.executable, "-c", code], env={**os.environ, core.ENV: "fortran"},
                         capture_output=True, text=True, timeout=120)
    assert run.returncode != 0 and "PINSTS_CORE must be 'python' or 'compiled', got 'fortran'" in run.stderr


@pytest.mark.parametrize("assistant", ["anthropometric", "talos"])
def test_the_robot_ik_equals_the_python_path(problems, monkeypatch, assistant):
    """The robot's IK (``tasks.robot``): its initial posture on the sitting hand and its planned motion
    along the human's hand path, on both paths, to 1e-12 rad."""
    from pinsts.scene import Scene
    from pinsts.tasks import robot as robot_task

    ocp = problems["human"]
    r = Scene(assistant=assistant, base_distance=0.7).robot()
    h = human(75.0, 1.75)
    X, _ = rollout(ocp.plant, ocp.law, ocp.plant.create_data(), ocp.x0, ocp.weights_to_controls(np.zeros(ocp.nw)))
    out = {}
    for path in ("python", "compiled"):
        monkeypatch.setenv(core.ENV, path)
        out[path] = robot_task.robot_motion_along(r, h, X[:, :5])
    _close(out["compiled"], out["python"], f"{assistant} IK motion")


def test_the_damped_step_solves_equal_the_python_path():
    """The Levenberg-Marquardt step's factor (``backend.compiled.CoreFactor``, ``backend.python.NumpyFactor``):
    Eigen's Cholesky in the core and NumPy's give the same solutions to 1e-12 on a Gauss-Newton-like
    system (conditioning 1e8), and both fall back to least squares on an indefinite matrix."""
    rng = np.random.default_rng(6)
    J = rng.normal(size=(300, 35)) * np.logspace(0, -4, 35)
    H, b = J.T @ J + 1e-12 * np.eye(35), rng.normal(size=35)
    x_py, x_c = NumpyFactor(H).solve(b), CoreFactor(H).solve(b)
    assert np.linalg.norm(H @ x_py - b) <= 1e-6 * np.linalg.norm(b)
    _close(x_c, x_py, "Cholesky solve")
    indefinite = np.diag([1.0, -1.0, 2.0])
    for factor in (NumpyFactor, CoreFactor):
        assert np.allclose(factor(indefinite).solve(np.ones(3)), [1.0, -1.0, 0.5])


def test_motion_torques_and_a_retargeted_warm_start_equal_the_python_path(problems, monkeypatch):
    """The RNEA loop of ``dynamics.motion_torques`` and the frame Jacobians of
    ``tasks.human.inertial_torques`` (a warm start retargeted to another body) on both paths."""
    from pinsts.dynamics import motion_torques
    from pinsts.tasks.human import inertial_torques

    ocp = problems["human"]
    X, U = rollout(ocp.plant, ocp.law, ocp.plant.create_data(), ocp.x0, ocp.weights_to_controls(_sample(ocp, 4)))
    Q, F = X[:, :5], U[:, 5:]
    tau_py, V_py = PYTHON.motion_torques(ocp.plant.model, Q, 0.02)
    tau_c, V_c = COMPILED.motion_torques(ocp.plant.model, Q, 0.02)
    assert np.array_equal(motion_torques(ocp.plant.model, Q, 0.02)[0], tau_py)
    assert np.array_equal(V_c, V_py) and np.abs(tau_py).max() > 1.0
    _close(tau_c, tau_py, "motion torques")
    out = {}
    for path in ("python", "compiled"):
        monkeypatch.setenv(core.ENV, path)
        out[path] = inertial_torques(human(60.0, 1.6), Q, 0.02, F)
    _close(out["compiled"], out["python"], "inertial torques")


def test_without_the_core_pinsts_runs_on_the_python_path_and_says_so_once():
    """A build without a compiler (simulated: the extension cannot be imported): a plan still runs, on
    the Python path, and one line on stderr says so, however many solvers are made."""
    code = (
        "import sys; sys.modules['pinsts._core'] = None\n"
        "from pinsts.plan import plan; from pinsts.situation import Situation\n"
        "p = plan(Situation(80.0, 1.8, (1.0, 1.0, 1.0)), 'std')\n"
        "assert p.human.converged and p.robot.converged\n"
    )
    env = {k: v for k, v in os.environ.items() if k != core.ENV}
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stderr.count("the compiled core is not available") == 1, run.stderr


def _cpu_runs_the_kernels() -> bool:
    return core.available() and core.module().cpu_has_avx2_fma()


def test_the_kernels_run_where_the_cpu_has_avx2_and_fma():
    """On x86-64 `make test` builds pinsts._kernels too; where the CPU has AVX2 and FMA the core's
    recursion runs on them by default, elsewhere on its own (``kernels()`` is "baseline")."""
    if not _cpu_runs_the_kernels() or os.environ.get(core.SIMD_ENV, "").strip().lower() == "baseline":
        assert core.kernels() == "baseline"
        pytest.skip(f"this CPU lacks AVX2 or FMA, or {core.SIMD_ENV}=baseline: the core's own recursion")
    assert core.kernels() == "avx2-fma", "pinsts._kernels did not load; rebuild with `make`"


@pytest.mark.parametrize("problem", ["human", "robot"])
def test_the_kernels_sensitivities_equal_the_core_recursion(problems, problem):
    """The AVX2/FMA kernel of the recursion and the core's own (SSE2): the same Su, Uw to 1e-12 and the
    same linearisation (rows, Jw, r), both through ``_core.sensitivities`` and the solver's fused call."""
    if not _cpu_runs_the_kernels():
        pytest.skip("this CPU lacks AVX2 or FMA")
    ocp = problems[problem]
    s = Solver(ocp, backend="compiled")
    X, U = s.rollout(_sample(ocp, 7))
    out = {}
    was = core.kernels() == "avx2-fma"  # the process's choice, restored after
    try:
        if core.select_kernels(True) == "baseline":
            pytest.skip("pinsts._kernels was not built")
        for simd in (True, False):
            assert core.select_kernels(simd) == ("avx2-fma" if simd else "baseline")
            Su, Uw, _ = s.problem.linearise(X, U)
            out[simd] = (Su, Uw, _fused(s, X, U))
    finally:
        core.select_kernels(was)
    (Su_k, Uw_k, fused_k), (Su_b, Uw_b, fused_b) = out[True], out[False]
    _close(Su_k, Su_b, f"{problem} Su, kernel against the core's")
    _close(Uw_k, Uw_b, f"{problem} Uw, kernel against the core's")
    assert not np.array_equal(Su_k, Su_b), "the kernel should round differently (fused multiply-adds)"
    np.testing.assert_array_equal(fused_k[2], fused_b[2])
    _close(fused_k[0], fused_b[0], f"{problem} Jw")
    _close(fused_k[1], fused_b[1], f"{problem} r")


def test_a_baseline_choice_keeps_the_core_recursion_and_a_bad_one_is_said_once():
    code = "from pinsts import core; print(core.kernels())"
    for value, want in (("baseline", "baseline"), ("avx", None)):
        env = {**os.environ, core.SIMD_ENV: value}
        run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        if want is not None:
            assert run.stdout.strip() == want
        else:
            assert run.stderr.count(f"{core.SIMD_ENV} must be") == 1 and len(run.stderr.splitlines()) == 1
