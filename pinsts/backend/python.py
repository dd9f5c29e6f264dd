"""The Python backend: the reference implementation of a solver's problem (``PythonProblem``) and of the
kinematic loops the tasks run (``PythonBackend``), on Pinocchio's Python bindings.

A problem is one ``ilqr.OCP`` with an optional extra cost (e.g. imitation, eq. 9), bound once. It gives the
solver four things, nothing else::

    evaluate(w)                   the rollout of the weights w and its costs           (one rollout)
    model(evaluation)             the Gauss-Newton model there: gw, Hw, Jw (eq. 11)    (one linearisation)
    damped_step(d, cur, mu, s)    the Levenberg-Marquardt step at damping mu, its line search and
                                  geodesic correction, the damping raised until a step is accepted
    factor(H)                     H factored for several right-hand sides

The symbols and shapes (X, U, A, B, Su, Uw, r, Jw, gw, Hw) are the legend of ``pinsts.ilqr``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..control import rollout
from ..cost import Cost, Residual
from ..dynamics import motion_torques
from ..kinematics import Workspace, damped_ik, frame_kinematics, ik_path


@dataclass
class Evaluation:
    """The weights w (nw,), their rollout X (T+1, nx), U (T, nu), the emulation cost c and the total with
    the extra terms, and every weighted residual stacked (emulation terms first; None where the rollout
    diverged, its costs then inf)."""

    w: np.ndarray
    X: np.ndarray
    U: np.ndarray
    cost: float
    total: float
    r: np.ndarray | None = None


def scored(w, X, U, cost: float, total: float, r: np.ndarray) -> Evaluation:
    """The evaluation of w with its rollout X, U, costs and residuals r; inf costs (and no residuals)
    where the total is not finite (a diverged trial, simply rejected)."""
    return Evaluation(w, X, U, cost, total, r) if np.isfinite(total) else Evaluation(w, X, U, np.inf, np.inf)


class Stacked(NamedTuple):
    """Every weighted residual r (m,) and its Jacobian in the weights Jw (m, nw), stacked in summing
    order (what the compiled core's cost program returns); or, with ``rows`` (k,), only those rows of the
    stack, the others' Jacobian being zero (the compiled linearisation)."""

    Jw: np.ndarray
    r: np.ndarray
    rows: np.ndarray | None = None


class Model(NamedTuple):
    """The Gauss-Newton model at an evaluation (eq. 11): gw (nw,), Hw (nw, nw), the stacked residual
    Jacobian Jw (m, nw); ``rows``: the rows of the residual stack Jw holds (None: all)."""

    gw: np.ndarray
    Hw: np.ndarray
    Jw: np.ndarray
    rows: np.ndarray | None = None


class Step(NamedTuple):
    """A damped step: the accepted evaluation (None: no step length was accepted), the last step length
    tried and the damping it was taken at."""

    accepted: Evaluation | None
    alpha: float
    mu: float


Timer = Callable[[str, float], None]  # timer(stage, seconds): a stage of a solve and its wall time


@contextmanager
def timed(timer: Timer | None, stage: str):
    """Report the wall time of the block to ``timer`` as ``stage`` (nothing without one)."""
    if timer is None:
        yield
        return
    start = time.perf_counter()
    try:
        yield
    finally:
        timer(stage, time.perf_counter() - start)


class NumpyFactor:
    """A symmetric positive (semi-)definite H (n, n) factored once for several right-hand sides: NumPy's
    Cholesky, least squares where it fails."""

    def __init__(self, H: np.ndarray):
        self.H = H
        self._solve = None
        try:
            L = np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return
        self._solve = lambda b: np.linalg.solve(L.T, np.linalg.solve(L, b))

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self._solve is None:
            return np.linalg.lstsq(self.H, b, rcond=None)[0]
        return self._solve(b)


class PythonProblem:
    """An ``OCP`` (and an optional ``extra`` cost) on the Python path: the reference (module docstring).

    ``timer(stage, seconds)`` hears the wall time of the stages (``linearisation``, ``Gauss-Newton
    assembly``; on this path also ``rollouts`` and ``derivatives``). ``evaluations`` counts the rollouts.
    The steps a backend replaces (the rollout, the kinematics pass, the derivatives, the law's Jacobians,
    the sensitivity recursion, the residuals' Jacobian, the factor) are methods of their own.
    """

    def __init__(self, ocp, extra: Cost | None = None, timer: Timer | None = None, kinematics_backend=None):
        self.ocp = ocp
        self.extra = extra
        self.timer = timer
        self.costs = (ocp.cost,) if extra is None else (ocp.cost, extra)
        self.workspace = Workspace(ocp.plant.model, ocp.plant.create_data(), kinematics_backend)
        self.data = self.workspace.data
        self.cost_frames = tuple(dict.fromkeys(f for c in self.costs for f in c.frames))
        force_frames = tuple(frame for frame, _ in ocp.plant.force_points)
        self.frames = tuple(dict.fromkeys(force_frames + ocp.law.frames(ocp.plant) + self.cost_frames))
        self.EPhi = ocp.EPhi
        self.evaluations = 0  # the rollouts this problem has made (each evaluation is one)
        self._stack = None  # the array a linearisation writes its Jacobian into (None: a new one each time)

    # --- rollout and cost ----------------------------------------------------------------------
    def controls(self, w: np.ndarray) -> np.ndarray:
        """The open-loop controls (T, nu) of the weights w (eq. 10)."""
        return self.ocp.weights_to_controls(w)

    def rollout(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States X (T+1, nx) and applied controls U (T, nu) of the control law with weights w."""
        return self._rollout(self.controls(np.asarray(w, dtype=float)))

    def _rollout(self, U0: np.ndarray):
        ocp = self.ocp
        with timed(self.timer, "rollouts"):
            return rollout(ocp.plant, ocp.law, self.data, ocp.x0, U0)

    def residuals(self, kin, X: np.ndarray, U: np.ndarray, derivatives: bool) -> list[Residual]:
        """Every weighted residual at (X, U), the emulation cost's terms first; ``kin`` the kinematics
        of X (at least the costs' frames)."""
        out = []
        for cost in self.costs:
            out += cost.residuals(kin, X, U, derivatives)
        return out

    def evaluate(self, w: np.ndarray) -> Evaluation:
        """The rollout of the weights w (nw,) and its costs (one rollout: ``evaluations`` counts it)."""
        self.evaluations += 1
        X, U = self.rollout(w)
        return self._costs(w, X, U)

    def evaluate_rollout(self, w: np.ndarray, X: np.ndarray, U: np.ndarray) -> Evaluation:
        """The evaluation of the weights w whose rollout X (T+1, nx), U (T, nu) is known (another problem's
        of the same OCP: a rollout does not depend on the costs): this problem's costs on it, no rollout."""
        return self._costs(w, X, U)

    def _costs(self, w: np.ndarray, X: np.ndarray, U: np.ndarray) -> Evaluation:
        """The costs of the rollout X, U of w on the Python path."""
        if not np.all(np.isfinite(X)):
            return Evaluation(w, X, U, np.inf, np.inf)
        n = len(self.ocp.cost.items)
        kin = self.workspace.kinematics(X, self.cost_frames)
        r = [res.r.reshape(-1) for res in self.residuals(kin, X, U, False)]
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged trial is simply rejected
            cost = float(sum(np.sum(ri**2) for ri in r[:n]))
            total = cost + float(sum(np.sum(ri**2) for ri in r[n:]))
        return scored(w, X, U, cost, total, np.concatenate(r))

    def term_costs(self, X: np.ndarray, U: np.ndarray) -> dict[str, float]:
        """{name: that term's weighted cost} at (X, U), the emulation cost's terms and the extra's."""
        kin = self.workspace.kinematics(X, self.cost_frames)
        out = {}
        for cost in self.costs:
            out.update(cost.by_name(kin, X, U))
        return out

    # --- linearisation ---------------------------------------------------------------------------
    def linearise(self, X: np.ndarray, U: np.ndarray, sensitivities: bool = True, out: np.ndarray | None = None):
        """Su (T+1, nx, nw) = dx_t/dw, Uw (T, nu, nw) = du_t/dw (forward recursion, eqs. 2-3) and the
        weighted residuals with their Jacobians, all from one kinematics pass over X: a list of
        ``Residual`` (the Python path's terms), or ``Stacked`` (the residuals and their Jacobian in w
        assembled by a compiled cost program). ``sensitivities`` and ``out``: whether the caller needs
        Su and Uw, and an array for the stacked Jacobian (used by the compiled core's one-call
        linearisation; here Su and Uw are always returned)."""
        kin = self.linearisation_kinematics(X)
        with timed(self.timer, "derivatives"):
            A, B = self.derivatives(X, U, kin)
        Kx, KF = self.law_jacobians(X, U, kin)
        Su, Uw = self.sensitivities(A, B, Kx, KF)
        return Su, Uw, self.residual_jacobians(kin, X, U, Su, Uw)

    def linearisation_kinematics(self, X: np.ndarray):
        return self.workspace.kinematics(X, self.frames)

    def derivatives(self, X, U, kin):
        return self.ocp.plant.derivatives(self.data, X, U, kin)

    def law_jacobians(self, X, U, kin):
        return self.ocp.law.jacobians(self.ocp.plant, self.data, X, U, kin)

    def sensitivities(self, A, B, Kx, KF):
        """Su, Uw by the forward recursion (eqs. 2-3), through the control law's bias where it has one."""
        ocp, plant = self.ocp, self.ocp.plant
        nv, T = plant.nv, ocp.T
        Su = np.zeros((T + 1, plant.nx, ocp.nw))
        Uw = self.EPhi.copy()
        biased = ocp.law.biased
        for t in range(T):
            if biased:  # du/dw through the control law's bias: K_t Su_t (+ its force dependence)
                Uw[t, :nv] += Kx[t] @ Su[t] + KF[t] @ Uw[t, nv:]
            Su[t + 1] = A[t] @ Su[t] + B[t] @ Uw[t]  # eq. (2), column block of S_u Psi
        return Su, Uw

    def residual_jacobians(self, kin, X, U, Su, Uw):
        return self.residuals(kin, X, U, True)

    def gauss_newton(self, Su, Uw, residuals):
        """Gradient gw (nw,) and Gauss-Newton Hessian Hw (nw, nw) of sum ||r||^2 / 2 (eq. 11), with the
        stacked residual Jacobian Jw (m, nw) and residuals r (m,). ``residuals``: ``linearise``'s."""
        if isinstance(residuals, Stacked):  # assembled by a compiled cost program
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

    def model(self, cur: Evaluation) -> Model:
        """The Gauss-Newton model at ``cur`` (eq. 11). Its Jw may live in the problem's own array, this
        model's until the next linearisation."""
        with timed(self.timer, "linearisation"):
            Su, Uw, residuals = self.linearise(cur.X, cur.U, sensitivities=False, out=self._stack)
        with timed(self.timer, "Gauss-Newton assembly"):
            gw, Hw, Jw, _ = self.gauss_newton(Su, Uw, residuals)
        return Model(gw, Hw, Jw, residuals.rows if isinstance(residuals, Stacked) else None)

    # --- the damped step ---------------------------------------------------------------------------
    def factor(self, H: np.ndarray):
        """H factored once (``solve(b)``)."""
        return NumpyFactor(H)

    def geodesic_acceleration(self, cur: Evaluation, Jw: np.ndarray, v: np.ndarray, M, rows, settings):
        """Second-order correction along the valley (Transtrum and Sethna's geodesic acceleration).

        r_vv ~ (2/h) ((r(w + h v) - r(w)) / h - Jw v) is the residuals' second directional derivative;
        a = -M^-1 Jw^T r_vv (M: the step's damped matrix, factored; ``rows``: the rows of the residuals
        Jw holds, None for all). Returned only when it is small beside v (2|a| <= ratio |v|), else None.
        """
        h = settings.geodesic_h
        probe = self.evaluate(cur.w + h * v)
        if probe.r is None:
            return None
        dr = probe.r - cur.r if rows is None else probe.r[rows] - cur.r[rows]
        r_vv = (2.0 / h) * (dr / h - Jw @ v)
        a = M.solve(-(Jw.T @ r_vv))
        return a if 2.0 * np.linalg.norm(a) <= settings.geodesic_ratio * np.linalg.norm(v) else None

    def line_search(self, d, cur: Evaluation, mu: float, settings):
        """The step of damping mu (eq. 11, Levenberg-Marquardt), with its geodesic correction,
        backtracked until the Armijo condition holds. ``d``: the solver's direction (the model and the
        damping's scaling D). Returns (accepted Evaluation or None, last alpha)."""
        s = settings
        M = self.factor(d.Hw + mu * d.D)  # factored once for the step and its geodesic correction
        v = M.solve(-d.gw)
        a = self.geodesic_acceleration(cur, d.Jw, v, M, d.rows, s) if s.geodesic else None
        slope = 2.0 * d.gw @ v  # d c / d alpha at alpha = 0 (c = sum r^2)
        alpha = 1.0
        while alpha >= s.alpha_min:
            step = alpha * v if a is None else alpha * v + 0.5 * alpha**2 * a
            trial = self.evaluate(cur.w + step)
            if trial.total <= cur.total + s.armijo * alpha * slope:
                return trial, alpha
            alpha *= s.backtrack
        return None, alpha

    def damped_step(self, d, cur: Evaluation, mu: float, settings) -> Step:
        """A line search at damping mu, the damping raised until one is accepted (at most
        ``max_damping_raises`` times)."""
        s = settings
        for _ in range(s.max_damping_raises + 1):
            accepted, alpha = self.line_search(d, cur, mu, s)
            if accepted is not None:
                return Step(accepted, alpha, mu)
            mu = max(mu * s.mu_raise, s.mu_after_raise)
        return Step(None, alpha, mu)


class PythonBackend:
    """The Python path: every loop in Python on Pinocchio's bindings, the reference and the fallback."""

    name = "python"

    def problem(self, ocp, extra: Cost | None = None, timer: Timer | None = None) -> PythonProblem:
        return PythonProblem(ocp, extra, timer)

    def kinematics(self, model: pin.Model, data: pin.Data, X: np.ndarray, frames: tuple[int, ...]):
        """({frame: P (K, 3)}, {frame: J (K, 6, nv)}) along the knots of X (``kinematics.frame_kinematics``)."""
        return frame_kinematics(model, data, X, frames)

    def motion_torques(self, model: pin.Model, Q: np.ndarray, dt: float, data: pin.Data | None = None):
        """``M(q) a + C(q, v) v`` (T, nv) along Q (T+1, nv) and V (``dynamics.motion_torques``)."""
        return motion_torques(model, Q, dt, data)

    def ik(self, model, data, tip: int, target, q, joints, pull, iterations: int) -> np.ndarray:
        """Damped least-squares IK of the frame ``tip`` to the (x, z) ``target`` of the model's own frame
        (``kinematics.damped_ik``)."""
        return damped_ik(model, data, tip, target, q, joints, pull, iterations)

    def ik_path(self, model, data, tip: int, base: pin.SE3, targets, q0, joints, pull, iterations: int):
        """The IK of each world (x, z) target (K-1, 2) from the previous answer (``kinematics.ik_path``)."""
        return ik_path(model, data, tip, base, targets, q0, joints, pull, iterations)


__all__ = [
    "Evaluation", "Model", "NumpyFactor", "PythonBackend", "PythonProblem", "Stacked", "Step", "Timer",
    "scored", "timed",
]
