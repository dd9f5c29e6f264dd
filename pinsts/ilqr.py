"""Batch iLQR over control primitives (paper Section II-B and III-E, eqs. 1-6, 10, 11).

The decision is the vector ``w`` of control-primitive weights. The plant gives the dynamics
(``Plant.step``, ``Plant.derivatives``: eq. 1), the control law its bias, the cost its residuals.
Controls are an open-loop part and a control law's bias (``control.ControlLaw``)::

    u_t = u0_t + E Phi_t w  + bias(x_t)                                  (eq. 10, with a bias)

where ``u0`` (T, nu) is a fixed open-loop part and ``E Phi_t`` places the basis functions on the
decision channels. With no bias this is exactly the paper's ``u = Psi w``. The solver sees the plant,
the law (its rollout and Jacobians) and the cost (``cost.Cost``) only.

Legend (T steps, K = T + 1 knots)::

    X   (T+1, nx)  states           U   (T, nu)  controls
    A   (T, nx, nx) df/dx           B   (T, nx, nu) df/du              (eq. 1)
    Su  (T+1, nx, nw) dx_t/dw, the paper's S_u Psi built by forward sensitivity, never dense (eqs. 2-3)
    Uw  (T, nu, nw) du_t/dw
    r   residuals, c = sum ||r||^2 ;  Jw = dr/dw = Jx Su + Ju Uw
    gw  = Jw^T r  (nw,)             Hw = Jw^T Jw (nw, nw)   Gauss-Newton

With c = sum ||r||^2, ``gx = 2 Jx^T r``, ``Hx = 2 Jx^T Jx`` and so on (eqs. 4-5); substituting
``dx = Su Psi dw`` and ``du = Psi dw`` gives the corrected eq. (11)::

    dw* = -(Psi^T (Su^T Hx Su + Su^T Hxu + Hux Su + Hu) Psi)^-1 Psi^T (Su^T gx + gu)

which is ``-(Jw^T Jw)^-1 Jw^T r``: the Gauss-Newton step. We add Levenberg-Marquardt damping
``mu diag(Hw)`` and a backtracking line search on the true cost (the same function the step models).

Convergence rule (one for every method): stop when the Gauss-Newton model predicts that a full step
would lower the cost by less than ``tol`` relative, ``gw^T Hw^-1 gw <= tol * c``, after an accepted
iteration. A line search that finds no decrease even with heavy damping is a stall, reported as not
converged; so is reaching ``max_iter``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .backend import Evaluation, Stacked, Timer, choose, timed  # noqa: F401 (Stacked: importable here)
from .control import ControlLaw
from .cost import Cost, Residual, Term  # noqa: F401 (Residual and Term: the cost API, importable here)
from .dynamics import Plant


@dataclass(frozen=True, eq=False)
class OCP:
    """An optimal control problem over control-primitive weights.

    Attributes
    ----------
    plant : the dynamics
    x0 : (nx,) initial state
    Phi : (T, n_basis) basis functions at the control steps
    channels : indices into u of the decision channels (w has n_basis * len(channels) entries)
    cost : the emulation cost (``cost.Cost``: named, weighted terms; its sum is the task cost c)
    u0 : (T, nu) fixed open-loop part of the controls, or None for zeros
    law : the control law adding its bias to the controls (``control.ControlLaw``; none by default)
    """

    plant: Plant
    x0: np.ndarray
    Phi: np.ndarray
    channels: tuple[int, ...]
    cost: Cost
    u0: np.ndarray | None = None
    law: ControlLaw = field(default_factory=ControlLaw)

    @property
    def T(self) -> int:
        return self.Phi.shape[0]

    @property
    def nw(self) -> int:
        return self.Phi.shape[1] * len(self.channels)

    @cached_property
    def EPhi(self) -> np.ndarray:
        """E Phi_t (T, nu, nw), du_t/dw of the open-loop controls: basis k of channel c at w[k * nc + c]
        (read-only; made once, shared by the problem's solvers)."""
        nb, nc = self.Phi.shape[1], len(self.channels)
        EPhi = np.zeros((self.T, self.plant.nu, nb * nc))
        for c, channel in enumerate(self.channels):
            EPhi[:, channel, c::nc] = self.Phi
        EPhi.flags.writeable = False
        return EPhi

    def __getstate__(self) -> dict:
        """Pickled without the ``EPhi`` it keeps (remade on use)."""
        return {k: v for k, v in self.__dict__.items() if k != "EPhi"}

    def weights_to_controls(self, w: np.ndarray) -> np.ndarray:
        """The open-loop part of U decided by w: (T, nu), zero outside the decision channels."""
        W = w.reshape(self.Phi.shape[1], len(self.channels))
        if self.channels == tuple(range(self.plant.nu)):  # every channel, in order (the human problem)
            U = self.Phi @ W
        else:
            U = np.zeros((self.T, self.plant.nu))
            U[:, list(self.channels)] = self.Phi @ W
        if self.u0 is not None:
            U += self.u0
        return U


@dataclass(frozen=True)
class Settings:
    """Solver settings.

    Attributes
    ----------
    max_iter : maximum number of iterations
    tol : convergence tolerance on the predicted relative decrease of the Gauss-Newton step; 1e-5
        (benchmarks/check_tolerance.py: at 1e-4 5 of 16 sampled human solves stopped on a plateau
        0.9-4.7% above the cost at 1e-5; at 1e-5, 14 of 16 within 0.003% of the cost at 1e-6)
    mu0 : initial Levenberg-Marquardt damping (relative to diag(Hw))
    mu_min : smallest damping; far below the conditioning of Hw, or the steps crawl along its sloppy
        directions (a floor of 1e-9 made 6% of cold starts crawl to max_iter at 0.001% per iteration)
    mu_max : largest damping
    mu_raise : factor on the damping when no step length is accepted; ``mu_after_raise``: the least
        damping after a raise
    mu_shrink : divisor of the damping after a full step; ``mu_grow``: its factor after a shortened one
    alpha_min : smallest line-search step before the damping is raised
    backtrack : factor on the step length at each line-search trial
    max_damping_raises : how many times the damping may be raised in one iteration before a stall
    armijo : sufficient-decrease constant of the line search
    diag_floor : D = diag(Hw), each entry at least diag_floor times the largest (the scaling of the
        damping); the convergence test's step is damped by diag_floor D too
    geodesic : add the geodesic acceleration to each step (Transtrum and Sethna 2012): one extra
        rollout per iteration buys steps that follow the curved valleys the terminal penalties carve
    geodesic_h : finite-difference step of the geodesic probe, relative to the step v
    geodesic_ratio : the acceleration a is used only when 2 |a| <= geodesic_ratio |v|
    """

    max_iter: int = 1000
    tol: float = 1e-5
    mu0: float = 1e-6
    mu_min: float = 1e-15
    mu_max: float = 1e9
    mu_raise: float = 10.0
    mu_after_raise: float = 1e-6
    mu_shrink: float = 3.0
    mu_grow: float = 2.0
    alpha_min: float = 1.0 / 64
    backtrack: float = 0.5
    max_damping_raises: int = 8
    armijo: float = 1e-4
    diag_floor: float = 1e-12
    geodesic: bool = True
    geodesic_h: float = 0.1
    geodesic_ratio: float = 0.75


@dataclass(frozen=True, eq=False)
class ILQRResult:
    """Outcome of a solve.

    Attributes
    ----------
    w : (nw,) final weights
    X : (T+1, nx) states, U : (T, nu) controls of the final rollout
    iterations : accepted iterations
    converged : True only if the convergence rule fired
    status : 'converged', 'stalled', 'max_iterations' or 'stopped' (its ``stop`` said so: a race's loser,
        ``pinsts.race``)
    time_s : wall time [s]
    cost : final emulation cost c (extra terms excluded)
    costs : (iterations + 1,) emulation cost at the start and after every iteration
    total_cost : final cost including the extra terms
    open_loop : (T, nu) the open-loop controls of the solution where they are not the primitives' (a
        refined solve, ``pinsts.refine``: full-rate controls; ``w`` is then the primitives' solution it
        started from); None: ``OCP.weights_to_controls(w)``
    race : a race's result (``pinsts.race``): ``{"kept": name, "runs": {name: {"iterations", "status"}}}``,
        how each of its runs ended; None for one solve
    """

    w: np.ndarray
    X: np.ndarray
    U: np.ndarray
    iterations: int
    converged: bool
    status: str
    time_s: float
    cost: float
    costs: np.ndarray
    total_cost: float
    open_loop: np.ndarray | None = None
    race: dict | None = None

    def open_loop_controls(self, ocp: OCP) -> np.ndarray:
        """The open-loop controls (T, nu) of this solution of ``ocp``: ``open_loop``, or those of ``w``."""
        return ocp.weights_to_controls(self.w) if self.open_loop is None else self.open_loop

    def summary(self) -> dict:
        """JSON-able: iterations, converged, status, time_s and the final emulation cost (and ``race``
        where it was one)."""
        summary = {
            "iterations": self.iterations,
            "converged": self.converged,
            "status": self.status,
            "time_s": self.time_s,
            "cost": self.cost,
        }
        if self.race is not None:
            summary["race"] = self.race
        return summary


@dataclass(frozen=True, eq=False)
class Direction:
    """The Gauss-Newton model at an evaluation (eq. 11, ``backend.Model``: gw, Hw, Jw, rows) with the
    scaling D (nw, nw) of its Levenberg-Marquardt damping."""

    gw: np.ndarray
    Hw: np.ndarray
    Jw: np.ndarray
    D: np.ndarray
    rows: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Start:
    """Where a solve begins: the evaluation of its first weights (``Solver.evaluate``,
    ``Solver.evaluate_rollout``) and, where it was taken there, its Gauss-Newton model (``Solver.model_at``;
    it may live in the solver's own array: valid for that solver's solve until its next linearisation).
    A solve from a ``Start`` makes neither again."""

    evaluation: Evaluation
    model: Direction | None = None

    @property
    def w(self) -> np.ndarray:
        return self.evaluation.w


_TINY = 1e-300  # keeps D's floor positive when Hw is zero


class Solver:
    """Batch iLQR (Gauss-Newton over CP weights) for one ``OCP``, with an optional ``extra`` cost
    (e.g. imitation, eq. 9) added to the emulation cost.

    The solver keeps only the loop (``solve``): the stopping rule, the damping's schedule and the order
    of the steps. Everything per knot is its problem's (``self.problem``, made once by the backend:
    ``backend.choose(backend)``, the Python reference or the compiled core): ``evaluate`` (a rollout and
    its costs), ``model`` (the Gauss-Newton model, eq. 11), ``damped_step`` (the line search at a
    damping, raised until a step is accepted) and ``factor``. ``timer(stage, seconds)`` hears the wall
    time of each stage (``linearisation``, ``Gauss-Newton assembly``, ``damped steps``; on the Python
    path also ``rollouts`` and ``derivatives``): instrumentation, not another path.
    """

    def __init__(
        self, ocp: OCP, extra: Cost | None = None, settings: Settings = Settings(), backend=None,
        timer: Timer | None = None,
    ):
        self.ocp = ocp
        self.extra = extra
        self.settings = settings
        self.timer = timer
        self.problem = choose(backend).problem(ocp, extra, timer)

    @property
    def evaluations(self) -> int:
        """The rollouts this solver has made (each evaluation is one)."""
        return self.problem.evaluations

    # --- rollout and cost ----------------------------------------------------------------------
    def rollout(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States X (T+1, nx) and applied controls U (T, nu) of the control law with weights w."""
        return self.problem.rollout(w)

    def evaluate(self, w: np.ndarray) -> Evaluation:
        """The rollout of the weights w (nw,) and its costs (one rollout: ``evaluations`` counts them)."""
        return self.problem.evaluate(w)

    def evaluate_rollout(self, w: np.ndarray, X: np.ndarray, U: np.ndarray) -> Evaluation:
        """The evaluation of the weights w whose rollout X (T+1, nx), U (T, nu) is known (another solver's
        of the same OCP: a rollout does not depend on the costs): this solver's costs on it, no rollout."""
        return self.problem.evaluate_rollout(w, X, U)

    def emulation_cost(self, w: np.ndarray) -> float:
        return self.evaluate(w).cost

    def term_costs(self, X: np.ndarray, U: np.ndarray) -> dict[str, float]:
        """{name: that term's weighted cost} at (X, U), the emulation cost's terms and the extra's."""
        return self.problem.term_costs(X, U)

    # --- the iterations --------------------------------------------------------------------------
    def direction(self, cur: Evaluation) -> Direction:
        """The Gauss-Newton model at ``cur`` (eq. 11) and the scaling D of its damping."""
        gw, Hw, Jw, rows = self.problem.model(cur)
        diag = np.diag(Hw)
        D = np.diag(np.maximum(diag, self.settings.diag_floor * max(np.max(diag), _TINY)))
        return Direction(gw, Hw, Jw, D, rows)

    def predicted_decrease(self, d: Direction) -> float:
        """The decrease of the total cost the full, undamped Gauss-Newton step promises (eq. 11): the cost
        less the minimum of its model, -gw^T dw with Hw dw = -gw (damped by diag_floor D)."""
        dw_gn = self.problem.factor(d.Hw + self.settings.diag_floor * d.D).solve(-d.gw)
        return -d.gw @ dw_gn

    def model_at(self, evaluation: Evaluation) -> Start:
        """A solve's start at ``evaluation`` with its Gauss-Newton model (one linearisation; none where the
        rollout diverged)."""
        return Start(evaluation, self.direction(evaluation) if np.isfinite(evaluation.total) else None)

    def model_minimum(self, start: Start) -> float:
        """The total cost the Gauss-Newton model of ``start`` (``model_at``) predicts at its minimum;
        inf where the rollout diverges."""
        if start.model is None:
            return np.inf
        return start.evaluation.total - self.predicted_decrease(start.model)

    def converged(self, d: Direction, cur: Evaluation) -> bool:
        """The convergence rule: the full, undamped Gauss-Newton step predicts a relative decrease of
        at most ``tol``."""
        return self.predicted_decrease(d) <= self.settings.tol * cur.total

    def damped_step(self, d: Direction, cur: Evaluation, mu: float):
        """A line search at damping mu (eq. 11, Levenberg-Marquardt), the damping raised until a step is
        accepted (at most ``max_damping_raises`` times). Returns (accepted Evaluation or None, alpha, the
        damping used)."""
        with timed(self.timer, "damped steps"):
            return tuple(self.problem.damped_step(d, cur, mu, self.settings))

    def next_damping(self, mu: float, alpha: float) -> float:
        """Less damping after a full step, more after a shortened one, within [mu_min, mu_max]."""
        s = self.settings
        mu = mu / s.mu_shrink if alpha == 1.0 else mu * s.mu_grow
        return min(max(mu, s.mu_min), s.mu_max)

    def solve(
        self, w0: np.ndarray | None = None, callback: Callable | None = None, *, start: Start | None = None,
        max_iter: int | None = None, stop: Callable[[int], bool] | None = None,
    ) -> ILQRResult:
        """Iterate from ``w0`` (zeros by default), or from ``start`` (its evaluation and model, made by
        this solver: neither is made again), until the convergence rule, a stall or ``max_iter``
        (``settings.max_iter`` by default) iterations. ``callback(iteration, evaluation)`` after each.
        ``stop(iterations)``, asked before each linearisation with the iterations made so far, ends the
        solve with status ``'stopped'`` when it returns True (a race's loser, ``pinsts.race``)."""
        t0 = time.perf_counter()
        if start is None:
            w = np.zeros(self.ocp.nw) if w0 is None else np.array(w0, dtype=float)
            if w.shape != (self.ocp.nw,):
                raise ValueError(f"initial weights must have shape ({self.ocp.nw},), got {w.shape}")
            start = Start(self.evaluate(w))
        cur, model = start.evaluation, start.model
        max_iter = self.settings.max_iter if max_iter is None else max_iter
        costs = [cur.cost]
        mu = self.settings.mu0
        status, iterations = ("max_iterations" if np.isfinite(cur.total) else "stalled"), 0
        while iterations < max_iter and status == "max_iterations":
            if stop is not None and stop(iterations):
                status = "stopped"
                break
            d, model = (self.direction(cur) if model is None else model), None
            if self.converged(d, cur):
                status = "converged"
                break
            accepted, alpha, mu = self.damped_step(d, cur, mu)
            if accepted is None:
                status = "stalled"
                break
            mu = self.next_damping(mu, alpha)
            cur = accepted
            iterations += 1
            costs.append(cur.cost)
            if callback is not None:
                callback(iterations, cur)
        return ILQRResult(
            w=cur.w,
            X=cur.X,
            U=cur.U,
            iterations=iterations,
            converged=status == "converged",
            status=status,
            time_s=time.perf_counter() - t0,
            cost=cur.cost,
            costs=np.array(costs),
            total_cost=cur.total,
        )


def solve(
    ocp: OCP, w0=None, extra: Cost | None = None, settings: Settings = Settings(), callback=None, backend=None
):
    """Solve ``ocp`` from ``w0`` with an optional ``extra`` cost (e.g. imitation); returns ILQRResult.
    ``backend``: where it runs (``backend.choose``: the compiled core by default where it was built)."""
    return Solver(ocp, extra, settings, backend).solve(w0, callback)
