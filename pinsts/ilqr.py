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
from typing import NamedTuple

import numpy as np

from . import core
from .control import ControlLaw, core_step, rollout
from .cost import Cost, Residual, Term  # noqa: F401 (Residual and Term: the cost API, importable here)
from .dynamics import Plant
from .kinematics import Workspace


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
    status : 'converged', 'stalled' or 'max_iterations'
    time_s : wall time [s]
    cost : final emulation cost c (extra terms excluded)
    costs : (iterations + 1,) emulation cost at the start and after every iteration
    total_cost : final cost including the extra terms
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

    def summary(self) -> dict:
        """JSON-able: iterations, converged, status, time_s and the final emulation cost."""
        return {
            "iterations": self.iterations,
            "converged": self.converged,
            "status": self.status,
            "time_s": self.time_s,
            "cost": self.cost,
        }


@dataclass
class _Eval:
    w: np.ndarray
    X: np.ndarray
    U: np.ndarray
    cost: float  # emulation
    total: float  # emulation + extra
    r: np.ndarray | None = None  # all residuals stacked, emulation terms first


class Stacked(NamedTuple):
    """Every weighted residual r (m,) and its Jacobian in the weights Jw (m, nw), stacked in summing
    order (what ``Solver.linearise`` returns from the costs' compiled twin); or, with ``rows`` (k,),
    only those rows of the stack, the others' Jacobian being zero (the solver's own linearisation)."""

    Jw: np.ndarray
    r: np.ndarray
    rows: np.ndarray | None = None


@dataclass
class _Direction:
    """The Gauss-Newton model at the current weights (eq. 11): gw (nw,), Hw (nw, nw), the stacked
    residual Jacobian Jw (m, nw) and the damping's scaling D (nw, nw); ``rows``: the rows of the
    residual stack Jw holds (None: all)."""

    gw: np.ndarray
    Hw: np.ndarray
    Jw: np.ndarray
    D: np.ndarray
    rows: np.ndarray | None = None


def _scored(w, X, U, cost: float, total: float, r: np.ndarray) -> _Eval:
    """The evaluation of w with its rollout X, U, costs and residuals r; inf costs (and no residuals)
    where the total is not finite (a diverged trial, simply rejected)."""
    return _Eval(w, X, U, cost, total, r) if np.isfinite(total) else _Eval(w, X, U, np.inf, np.inf)


_TINY = 1e-300  # keeps D's floor positive when Hw is zero


class Solver:
    """Batch iLQR (Gauss-Newton over CP weights) for one ``OCP``, with an optional ``extra`` cost
    (e.g. imitation, eq. 9) added to the emulation cost; keeps its own Pinocchio workspace.
    ``compiled``: the per-knot loops in the compiled core or in Python (``pinsts.core.use_compiled``:
    None, the default, is ``$PINSTS_CORE`` or the compiled core when it was built)."""

    def __init__(
        self, ocp: OCP, extra: Cost | None = None, settings: Settings = Settings(), compiled: bool | None = None
    ):
        self.ocp = ocp
        self.extra = extra
        self.settings = settings
        self.compiled = core.use_compiled(compiled) and isinstance(ocp.plant, Plant)
        self.workspace = Workspace(ocp.plant.model, ocp.plant.create_data(), self.compiled)
        self.data = self.workspace.data
        costs = (ocp.cost,) if extra is None else (ocp.cost, extra)
        self.cost_frames = tuple(dict.fromkeys(f for c in costs for f in c.frames))
        # the costs' compiled twin (None: a term without one, or the Python path); it reads its own frames
        self.program = core.cost_program(costs, ocp.T, ocp.plant.nx, ocp.plant.nu) if self.compiled else None
        self._stack = None if self.program is None else np.empty((self.program.rows, ocp.nw))
        force_frames = tuple(frame for frame, _ in ocp.plant.force_points)
        cost_frames = () if self.program is not None else self.cost_frames
        self.frames = tuple(dict.fromkeys(force_frames + ocp.law.frames(ocp.plant) + cost_frames))
        self.EPhi = ocp.EPhi
        self.evaluations = 0  # the rollouts this solver has made (each evaluation is one)
        # the problem bound once in the compiled core (the costs' twin, the step, the law, x0, the bases): its
        # evaluations, linearisation and damped step without per-call arguments; the damped step runs there
        # unless a subclass overrides a method of it (its own evaluate, line search or geodesic correction)
        self.problem = None
        if self.program is not None:
            self.problem = core.module().Problem(
                ocp.plant.model, self.data, ocp.x0, ocp.Phi, list(ocp.channels), ocp.u0,
                core_step(ocp.plant, ocp.law), self.EPhi.reshape(-1, ocp.nw), self.program,
            )
        self._compiled_step = self.problem is not None and all(
            getattr(type(self), name) is getattr(Solver, name)
            for name in ("evaluate", "line_search", "_geodesic_acceleration")
        )
        self._bound_settings = None
        # (w, _Eval, _Direction or None): the last evaluation, with the model model_minimum took there, for
        # a solve from its weights (``solve``)
        self._start = None

    # --- rollout and cost ----------------------------------------------------------------------
    def rollout(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States X (T+1, nx) and applied controls U (T, nu) of the control law with weights w (the open-loop
        controls from the bound problem where there is one: the same numbers as ``evaluate``'s)."""
        ocp = self.ocp
        U0 = ocp.weights_to_controls(w) if self.problem is None else self.problem.controls(np.asarray(w, dtype=float))
        return rollout(ocp.plant, ocp.law, self.data, ocp.x0, U0, self.compiled)

    def residuals(self, kin, X: np.ndarray, U: np.ndarray, derivatives: bool) -> list[Residual]:
        """Every weighted residual at (X, U), the emulation cost's terms first; ``kin`` the kinematics
        of X (at least the costs' frames)."""
        out = self.ocp.cost.residuals(kin, X, U, derivatives)
        if self.extra is not None:
            out += self.extra.residuals(kin, X, U, derivatives)
        return out

    def evaluate(self, w: np.ndarray) -> _Eval:
        """The rollout of the weights w (nw,) and its costs (one rollout: ``evaluations`` counts them).
        A solve from w next goes on from it (``solve``)."""
        e = self._evaluate(w)
        self._start = (np.array(w, dtype=float), e, None)  # its own copy of w: the caller's may change
        return e

    def _evaluate(self, w: np.ndarray) -> _Eval:
        self.evaluations += 1
        if self.problem is not None:  # the controls, the rollout, the same residuals and sums: one compiled call
            X, U, r, cost, total = self.problem.evaluate(np.asarray(w, dtype=float))
            return _scored(w, X, U, cost, total, r)  # (inf where a state is not finite: the core checks X)
        X, U = self.rollout(w)
        return self._costs(w, X, U)

    def evaluate_rollout(self, w: np.ndarray, X: np.ndarray, U: np.ndarray) -> _Eval:
        """The evaluation of the weights w whose rollout X (T+1, nx), U (T, nu) is known (another solver's
        of the same OCP: a rollout does not depend on the costs): this solver's residuals and costs on
        it, no rollout. A solve or ``model_minimum`` from w next goes on from it."""
        if self.program is not None and np.all(np.isfinite(X)):
            r, cost, total = self.program.evaluate(self.ocp.plant.model, self.data, X, U)
            e = _scored(w, X, U, cost, total, r)
        else:
            e = self._costs(w, X, U)
        self._start = (np.array(w, dtype=float), e, None)
        return e

    def _costs(self, w: np.ndarray, X: np.ndarray, U: np.ndarray) -> _Eval:
        """The costs of the rollout X, U of w on the Python path."""
        if not np.all(np.isfinite(X)):
            return _Eval(w, X, U, np.inf, np.inf)
        n = len(self.ocp.cost.items)
        kin = self.workspace.kinematics(X, self.cost_frames)
        r = [res.r.reshape(-1) for res in self.residuals(kin, X, U, False)]
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged trial is simply rejected
            cost = float(sum(np.sum(ri**2) for ri in r[:n]))
            total = cost + float(sum(np.sum(ri**2) for ri in r[n:]))
        return _scored(w, X, U, cost, total, np.concatenate(r))

    def emulation_cost(self, w: np.ndarray) -> float:
        return self.evaluate(w).cost

    def term_costs(self, X: np.ndarray, U: np.ndarray) -> dict[str, float]:
        """{name: that term's weighted cost} at (X, U), the emulation cost's terms and the extra's."""
        kin = self.workspace.kinematics(X, self.cost_frames)
        out = self.ocp.cost.by_name(kin, X, U)
        return out if self.extra is None else {**out, **self.extra.by_name(kin, X, U)}

    # --- linearisation ---------------------------------------------------------------------------
    def linearise(self, X: np.ndarray, U: np.ndarray, sensitivities: bool = True, out: np.ndarray | None = None):
        """Su (T+1, nx, nw) = dx_t/dw, Uw (T, nu, nw) = du_t/dw (forward recursion, eqs. 2-3) and the
        weighted residuals with their Jacobians, all from one kinematics pass over X: a list of
        ``Residual`` (the Python path), or, from the costs' compiled twin, ``Stacked``: the residuals
        and their Jacobian in w already assembled (each compiled step makes its own pass).

        ``sensitivities=False`` (the solver's own use: the Gauss-Newton model needs only Jw and r): with
        the costs' compiled twin, the whole linearisation is one call of the compiled core, the same
        steps without handing A, B, Su, Uw back, only the rows of nonzero Jacobian (``Stacked.rows``),
        and Su, Uw are None. ``out`` (``(program.rows, nw)``): the array that Jacobian is written into
        (``Stacked.Jw`` is then a view of it, until the next call with it), else a new one."""
        ocp, plant = self.ocp, self.ocp.plant
        nv, T = plant.nv, ocp.T
        compiled = self.compiled
        if not sensitivities and self.program is not None:
            nw = ocp.nw
            Jw = np.empty((self.program.rows, nw)) if out is None else out
            k, r, rows = self.problem.linearise(X, U, Jw)
            return None, None, Stacked(Jw[:k], r, rows)
        kin = None if self.program is not None else self.workspace.kinematics(X, self.frames)
        A, B = plant.derivatives(self.data, X, U, kin, compiled)
        Kx, KF = ocp.law.jacobians(plant, self.data, X, U, kin, compiled)
        biased = ocp.law.biased
        if compiled:
            nx, nu, nw = plant.nx, plant.nu, ocp.nw
            bias = (Kx.reshape(T * nv, nx), KF.reshape(T * nv, 2)) if biased else (None, None)
            Su, Uw = core.module().sensitivities(
                A.reshape(T * nx, nx), B.reshape(T * nx, nu), self.EPhi.reshape(T * nu, nw), *bias, nv, plant.dt
            )
            Su, Uw = Su.reshape(T + 1, nx, nw), Uw.reshape(T, nu, nw)
        else:
            Su = np.zeros((T + 1, plant.nx, ocp.nw))
            Uw = self.EPhi.copy()
            for t in range(T):
                if biased:  # du/dw through the control law's bias: K_t Su_t (+ its force dependence)
                    Uw[t, :nv] += Kx[t] @ Su[t] + KF[t] @ Uw[t, nv:]
                Su[t + 1] = A[t] @ Su[t] + B[t] @ Uw[t]  # eq. (2), column block of S_u Psi
        if self.program is not None:
            return Su, Uw, self.program_jacobian(X, U, Su, Uw)
        return Su, Uw, self.residuals(kin, X, U, True)

    def program_jacobian(self, X: np.ndarray, U: np.ndarray, Su: np.ndarray, Uw: np.ndarray) -> Stacked:
        """The residuals at (X, U) and their Jacobian in w from Su, Uw, by the costs' compiled twin."""
        nw = self.ocp.nw
        Jw, r = self.program.jacobian(self.ocp.plant.model, self.data, X, U, Su.reshape(-1, nw), Uw.reshape(-1, nw))
        return Stacked(Jw, r)

    def sensitivities(self, X: np.ndarray, U: np.ndarray):
        """Su (T+1, nx, nw) = dx_t/dw and Uw (T, nu, nw) = du_t/dw by forward recursion (eqs. 2-3)."""
        return self.linearise(X, U)[:2]

    def gauss_newton(self, Su, Uw, residuals):
        """Gradient gw (nw,) and Gauss-Newton Hessian Hw (nw, nw) of sum ||r||^2 / 2 (eq. 11), with the
        stacked residual Jacobian Jw (m, nw) and residuals r (m,). ``residuals``: ``linearise``'s."""
        if isinstance(residuals, Stacked):  # assembled by the compiled core
            J, r = residuals.Jw, residuals.r
            return J.T @ r, J.T @ J, J, r
        nw = self.ocp.nw
        blocks = []
        for res in residuals:
            if res.r.size == 0:
                continue
            Jw = np.zeros(res.r.shape + (nw,))
            if res.Jx is not None:
                Jw += np.matmul(res.Jx, Su[res.knots])
            if res.Ju is not None:
                Jw += np.matmul(res.Ju, Uw[res.knots])
            blocks.append((Jw.reshape(-1, nw), res.r.reshape(-1)))
        J = np.concatenate([b[0] for b in blocks])
        r = np.concatenate([b[1] for b in blocks])
        return J.T @ r, J.T @ J, J, r

    def _geodesic_acceleration(self, cur: _Eval, Jw: np.ndarray, v: np.ndarray, M, rows=None):
        """Second-order correction along the valley (Transtrum and Sethna's geodesic acceleration).

        r_vv ~ (2/h) ((r(w + h v) - r(w)) / h - Jw v) is the residuals' second directional derivative;
        a = -M^-1 Jw^T r_vv (M: the step's damped matrix, factored, ``_Factor``; ``rows``: the rows of
        the residuals Jw holds, None for all). Returned only when it is small beside v
        (2|a| <= ratio |v|), else None.
        """
        h = self.settings.geodesic_h
        probe = self.evaluate(cur.w + h * v)
        if probe.r is None:
            return None
        dr = probe.r - cur.r if rows is None else probe.r[rows] - cur.r[rows]
        r_vv = (2.0 / h) * (dr / h - Jw @ v)
        a = M.solve(-(Jw.T @ r_vv))
        return a if 2.0 * np.linalg.norm(a) <= self.settings.geodesic_ratio * np.linalg.norm(v) else None

    # --- the iterations --------------------------------------------------------------------------
    def direction(self, cur: _Eval) -> _Direction:
        """The Gauss-Newton model at ``cur`` (eq. 11) and the scaling D of its damping."""
        s = self.settings
        self._start = None  # a model kept from model_minimum is in the array written below
        # the stacked Jacobian in the solver's own array: this direction's until the next one
        Su, Uw, residuals = self.linearise(cur.X, cur.U, sensitivities=False, out=self._stack)
        gw, Hw, Jw, _ = self.gauss_newton(Su, Uw, residuals)
        diag = np.diag(Hw)
        D = np.diag(np.maximum(diag, s.diag_floor * max(np.max(diag), _TINY)))
        return _Direction(gw, Hw, Jw, D, residuals.rows if isinstance(residuals, Stacked) else None)

    def predicted_decrease(self, d: _Direction) -> float:
        """The decrease of the total cost the full, undamped Gauss-Newton step promises (eq. 11): the cost
        less the minimum of its model, -gw^T dw with Hw dw = -gw (damped by diag_floor D)."""
        dw_gn = _Factor(d.Hw + self.settings.diag_floor * d.D, self.compiled).solve(-d.gw)
        return -d.gw @ dw_gn

    def model_minimum(self, w: np.ndarray) -> float:
        """The total cost the Gauss-Newton model at the weights w predicts at its minimum (one rollout and
        one linearisation, no iteration; the solver's last evaluation where it was at w); inf where the
        rollout diverges."""
        kept = self._kept(w)
        cur = self.evaluate(w) if kept is None else kept[0]
        if not np.isfinite(cur.total):
            return np.inf
        d = self.direction(cur)
        self._start = (np.array(w, dtype=float), cur, d)  # a solve from w starts from this model (``solve``)
        return cur.total - self.predicted_decrease(d)

    def _kept(self, w: np.ndarray):
        """(the last evaluation, the model model_minimum took there or None) if they are at the weights w,
        else None; taken: a later call does not find them again."""
        kept, self._start = self._start, None
        return None if kept is None or not np.array_equal(kept[0], w) else kept[1:]

    def converged(self, d: _Direction, cur: _Eval) -> bool:
        """The convergence rule: the full, undamped Gauss-Newton step predicts a relative decrease of
        at most ``tol``."""
        return self.predicted_decrease(d) <= self.settings.tol * cur.total

    def line_search(self, d: _Direction, cur: _Eval, mu: float):
        """The step of damping mu (eq. 11, Levenberg-Marquardt), with its geodesic correction,
        backtracked until the Armijo condition holds. Returns (accepted _Eval or None, last alpha)."""
        s = self.settings
        M = _Factor(d.Hw + mu * d.D, self.compiled)  # factored once for the step and its geodesic correction
        v = M.solve(-d.gw)
        a = self._geodesic_acceleration(cur, d.Jw, v, M, d.rows) if s.geodesic else None
        slope = 2.0 * d.gw @ v  # d c / d alpha at alpha = 0 (c = sum r^2)
        alpha = 1.0
        while alpha >= s.alpha_min:
            step = alpha * v if a is None else alpha * v + 0.5 * alpha**2 * a
            trial = self.evaluate(cur.w + step)
            if trial.total <= cur.total + s.armijo * alpha * slope:
                return trial, alpha
            alpha *= s.backtrack
        return None, alpha

    def damped_step(self, d: _Direction, cur: _Eval, mu: float):
        """A line search at damping mu, the damping raised until one is accepted (at most
        ``max_damping_raises`` times). Returns (accepted _Eval or None, alpha, the damping used).
        With the problem bound in the compiled core, the same steps run there (``_core.Problem.damped_step``)."""
        s = self.settings
        if self._compiled_step and d.rows is not None:  # (rows: the compiled linearisation's stacked Jacobian)
            return self._compiled_damped_step(d, cur, mu)
        for _ in range(s.max_damping_raises + 1):
            accepted, alpha = self.line_search(d, cur, mu)
            if accepted is not None:
                return accepted, alpha, mu
            mu = max(mu * s.mu_raise, s.mu_after_raise)
        return None, alpha, mu

    def _compiled_damped_step(self, d: _Direction, cur: _Eval, mu: float):
        """``damped_step`` in the compiled core: its line search, geodesic probe and damping raises, the
        trials' rollouts counted in ``evaluations``."""
        s = self.settings
        if s is not self._bound_settings:  # the settings the core reads, bound again when they change
            self.problem.set_settings(
                s.alpha_min, s.backtrack, s.armijo, s.mu_raise, s.mu_after_raise, s.max_damping_raises,
                s.geodesic, s.geodesic_h, s.geodesic_ratio,
            )
            self._bound_settings = s
        self._start = None  # the core's trials are not evaluate's
        accepted, alpha, mu, n, w, X, U, r, cost, total = self.problem.damped_step(
            cur.w, cur.r, cur.total, d.gw, d.Hw, d.D, d.Jw, d.rows, mu
        )
        self.evaluations += n
        return (_Eval(w, X, U, cost, total, r) if accepted else None), alpha, mu

    def next_damping(self, mu: float, alpha: float) -> float:
        """Less damping after a full step, more after a shortened one, within [mu_min, mu_max]."""
        s = self.settings
        mu = mu / s.mu_shrink if alpha == 1.0 else mu * s.mu_grow
        return min(max(mu, s.mu_min), s.mu_max)

    def solve(self, w0: np.ndarray | None = None, callback: Callable | None = None) -> ILQRResult:
        """Iterate from ``w0`` (zeros by default) until the convergence rule, a stall or max_iter. Where
        the solver's last evaluation was at ``w0`` (e.g. ``emulation_cost``), that rollout is its first,
        and the model of a ``model_minimum`` there its first model: neither is made again."""
        start = time.perf_counter()
        w = np.zeros(self.ocp.nw) if w0 is None else np.array(w0, dtype=float)
        if w.shape != (self.ocp.nw,):
            raise ValueError(f"initial weights must have shape ({self.ocp.nw},), got {w.shape}")
        cur, model = self._kept(w) or (self.evaluate(w), None)
        costs = [cur.cost]
        mu = self.settings.mu0
        status, iterations = ("max_iterations" if np.isfinite(cur.total) else "stalled"), 0
        while iterations < self.settings.max_iter and status == "max_iterations":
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
            time_s=time.perf_counter() - start,
            cost=cur.cost,
            costs=np.array(costs),
            total_cost=cur.total,
        )


class _Factor:
    """A symmetric positive (semi-)definite H (n, n) factored once for several right-hand sides:
    Cholesky (NumPy's, or with ``compiled`` Eigen's in the compiled core), least squares where it
    fails."""

    def __init__(self, H: np.ndarray, compiled: bool = False):
        self.H = H
        self._solve = None
        if compiled:
            factor = core.module().Cholesky(H)
            self._solve = factor.solve if factor.ok else None
            return
        try:
            L = np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return
        self._solve = lambda b: np.linalg.solve(L.T, np.linalg.solve(L, b))

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self._solve is None:
            return np.linalg.lstsq(self.H, b, rcond=None)[0]
        return self._solve(b)


def solve(
    ocp: OCP, w0=None, extra: Cost | None = None, settings: Settings = Settings(), callback=None, compiled=None
):
    """Solve ``ocp`` from ``w0`` with an optional ``extra`` cost (e.g. imitation); returns ILQRResult.
    ``compiled``: the compiled core or the Python path (``pinsts.core.use_compiled``)."""
    return Solver(ocp, extra, settings, compiled).solve(w0, callback)
