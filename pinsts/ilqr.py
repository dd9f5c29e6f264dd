"""Batch iLQR over control primitives (paper Section II-B and III-E, eqs. 1-6, 10, 11).

The decision is the vector ``w`` of control-primitive weights. Controls follow a control law::

    u_t = u0_t + Kg * g(q_t) + E Phi_t w  [ - sign J_c(q_t)^T F_t ]   (eq. 10, with a bias)

where ``u0`` (T, nu) is a fixed open-loop part, ``g(q)`` Pinocchio's generalised gravity applied on the
torque channels selected by ``gravity_mask`` (an optional posture-holding feed-forward, see
``tasks.human``), and ``E Phi_t`` places the basis functions on the decision channels. Optionally
the joints of one force point ``c`` also compensate the force that acts there (``compensate``: the
robot's controller cancels the interaction force it feels, ``tasks.robot``). With no bias this is
exactly the paper's ``u = Psi w``.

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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin

from .dynamics import Plant, force_torque_derivative, point_velocity_derivative, step, trajectory_derivatives


@dataclass(frozen=True, eq=False)
class Residual:
    """Residuals of one cost term at some knots; the term's cost is ``sum(r**2)``.

    Attributes
    ----------
    knots : (K,) int, time indices in 0..T
    r : (K, m) residuals
    Jx : (K, m, nx) dr/dx, or None
    Ju : (K, m, nu) dr/du (knots < T only), or None
    """

    knots: np.ndarray
    r: np.ndarray
    Jx: np.ndarray | None = None
    Ju: np.ndarray | None = None


class Term(Protocol):
    """A cost term: ``term(X, U, derivatives) -> Residual``; X (T+1, nx), U (T, nu)."""

    name: str

    def __call__(self, X: np.ndarray, U: np.ndarray, derivatives: bool) -> Residual: ...


@dataclass(frozen=True, eq=False)
class OCP:
    """An optimal control problem over control-primitive weights.

    Attributes
    ----------
    plant : the dynamics
    x0 : (nx,) initial state
    Phi : (T, n_basis) basis functions at the control steps
    channels : indices into u of the decision channels (w has n_basis * len(channels) entries)
    terms : the emulation cost terms (their sum is the task cost c)
    u0 : (T, nu) fixed open-loop part of the controls, or None for zeros
    gravity_mask : (nv,) 1 where the control law adds g(q) to the joint torque, or None
    compensate : index into ``plant.force_points`` whose force the joint torques cancel, or None
    tracking : (follower frame, target frame, Kp [N/m], Kd [N s/m], joint mask (nv,)) or None: the
        masked joints add ``J_f^T (Kp (p_target - p_f) + Kd (pdot_target - pdot_f))``, a Cartesian
        spring-damper that keeps the follower on the target (the robot's hand on the human's)
    """

    plant: Plant
    x0: np.ndarray
    Phi: np.ndarray
    channels: tuple[int, ...]
    terms: tuple
    u0: np.ndarray | None = None
    gravity_mask: np.ndarray | None = None
    compensate: int | None = None
    tracking: tuple | None = None

    @property
    def T(self) -> int:
        return self.Phi.shape[0]

    @property
    def nw(self) -> int:
        return self.Phi.shape[1] * len(self.channels)

    def weights_to_controls(self, w: np.ndarray) -> np.ndarray:
        """The open-loop part of U decided by w: (T, nu), zero outside the decision channels."""
        U = np.zeros((self.T, self.plant.nu))
        U[:, list(self.channels)] = self.Phi @ w.reshape(self.Phi.shape[1], len(self.channels))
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
    alpha_min : smallest line-search step before the damping is raised
    max_damping_raises : how many times the damping may be raised in one iteration before a stall
    armijo : sufficient-decrease constant of the line search
    geodesic : add the geodesic acceleration to each step (Transtrum and Sethna 2012): one extra
        rollout per iteration buys steps that follow the curved valleys the terminal penalties carve
    """

    max_iter: int = 1000
    tol: float = 1e-5
    mu0: float = 1e-6
    mu_min: float = 1e-15
    alpha_min: float = 1.0 / 64
    max_damping_raises: int = 8
    armijo: float = 1e-4
    geodesic: bool = True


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


class Solver:
    """Batch iLQR (Gauss-Newton over CP weights) for one ``OCP``; keeps its own Pinocchio data."""

    def __init__(self, ocp: OCP, extra_terms: Sequence = (), settings: Settings = Settings()):
        self.ocp = ocp
        self.extra_terms = tuple(extra_terms)
        self.settings = settings
        self.data = ocp.plant.create_data()
        T, nu = ocp.T, ocp.plant.nu
        nb, nc = ocp.Phi.shape[1], len(ocp.channels)
        # E Phi_t (T, nu, nw): basis k of channel c at w[k * nc + c]
        self.EPhi = np.zeros((T, nu, nb * nc))
        for c, channel in enumerate(ocp.channels):
            self.EPhi[:, channel, c::nc] = ocp.Phi

    # --- rollout and cost ----------------------------------------------------------------------
    def rollout(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States X (T+1, nx) and applied controls U (T, nu) of the control law with weights w."""
        ocp, plant, data = self.ocp, self.ocp.plant, self.data
        nv = plant.nv
        U = ocp.weights_to_controls(w)
        X = np.empty((ocp.T + 1, plant.nx))
        X[0] = ocp.x0
        mask = ocp.gravity_mask
        for t in range(ocp.T):
            q = X[t, :nv]
            if mask is not None:
                U[t, :nv] += mask * pin.computeGeneralizedGravity(plant.model, data, q)
            if ocp.compensate is not None:
                U[t, :nv] -= self._compensation_jacobian(q).T @ U[t, nv:]
            if ocp.tracking is not None:
                U[t, :nv] += self._tracking(X[t])
            X[t + 1] = step(plant, data, X[t], U[t])
        return X, U

    def _tracking(self, x: np.ndarray) -> np.ndarray:
        """Torque (nv,) of the Cartesian spring-damper of ``ocp.tracking`` at state x (its Jacobian is
        in ``control_law_jacobians``)."""
        model, data = self.ocp.plant.model, self.data
        follower, target, Kp, Kd, mask = self.ocp.tracking
        nv = model.nv
        q, v = x[:nv], x[nv:]
        LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        Jf = pin.getFrameJacobian(model, data, follower, LWA)[[0, 2]]
        Jt = pin.getFrameJacobian(model, data, target, LWA)[[0, 2]]
        gap = data.oMf[target].translation[[0, 2]] - data.oMf[follower].translation[[0, 2]]
        return mask * (Jf.T @ (Kp * gap + Kd * (Jt @ v - Jf @ v)))

    def _compensation_jacobian(self, q: np.ndarray) -> np.ndarray:
        """sign * (x, z) rows of the compensated force point's world-aligned Jacobian (2, nv)."""
        frame, sign = self.ocp.plant.force_points[self.ocp.compensate]
        J = pin.computeFrameJacobian(
            self.ocp.plant.model, self.data, q, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return sign * J[[0, 2]]

    def evaluate(self, w: np.ndarray) -> _Eval:
        X, U = self.rollout(w)
        if not np.all(np.isfinite(X)):
            return _Eval(w, X, U, np.inf, np.inf)
        r_emulation = [term(X, U, False).r.reshape(-1) for term in self.ocp.terms]
        r_extra = [term(X, U, False).r.reshape(-1) for term in self.extra_terms]
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged trial is simply rejected
            cost = float(sum(np.sum(r**2) for r in r_emulation))
            total = cost + float(sum(np.sum(r**2) for r in r_extra))
        if not np.isfinite(total):
            return _Eval(w, X, U, np.inf, np.inf)
        return _Eval(w, X, U, cost, total, np.concatenate(r_emulation + r_extra))

    def emulation_cost(self, w: np.ndarray) -> float:
        return self.evaluate(w).cost

    # --- linearisation ---------------------------------------------------------------------------
    def control_law_jacobians(self, X: np.ndarray, U: np.ndarray):
        """How the control law's bias moves the torques: Kx (T, nv, nx) = dtau/dx and KF (T, nv, 2) =
        dtau/dF (through the force compensation), for all steps at once (zeros without a bias)."""
        ocp, plant, data = self.ocp, self.ocp.plant, self.data
        model, nv, T = plant.model, plant.nv, ocp.T
        Kx = np.zeros((T, nv, plant.nx))
        KF = np.zeros((T, nv, 2))
        if ocp.gravity_mask is not None:  # g(q)
            for t in range(T):
                Kx[t, :, :nv] = ocp.gravity_mask[:, None] * pin.computeGeneralizedGravityDerivatives(
                    model, data, X[t, :nv]
                )
        frames = []
        if ocp.compensate is not None:
            frames.append(plant.force_points[ocp.compensate][0])
        if ocp.tracking is not None:
            frames += [ocp.tracking[0], ocp.tracking[1]]
        if not frames:
            return Kx, KF
        J = np.empty((len(frames), T, 6, nv))
        P = np.empty((len(frames), T, 2))
        for t in range(T):
            pin.computeJointJacobians(model, data, X[t, :nv])
            for i, f in enumerate(frames):
                P[i, t] = pin.updateFramePlacement(model, data, f).translation[[0, 2]]
                J[i, t] = pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        F = U[:, nv:]
        if ocp.compensate is not None:  # -sign J_c(q)^T F
            sign = plant.force_points[ocp.compensate][1]
            Kx[:, :, :nv] -= force_torque_derivative(J[0][:, None], sign * F[:, None])
            KF -= sign * np.swapaxes(J[0][:, [0, 2]], 1, 2)
        if ocp.tracking is not None:  # J_f^T (Kp gap + Kd gap_dot), masked
            _, _, Kp, Kd, mask = ocp.tracking
            Jf6, Jt6 = J[-2], J[-1]
            Jf, Jt = Jf6[:, [0, 2]], Jt6[:, [0, 2]]
            V = X[:T, nv:]
            force = Kp * (P[-1] - P[-2]) + Kd * np.einsum("tcj,tj->tc", Jt - Jf, V)
            dvf = point_velocity_derivative(Jf6, V)[:, [0, 2]]
            dvt = point_velocity_derivative(Jt6, V)[:, [0, 2]]
            JfT = np.swapaxes(Jf, 1, 2)
            dtau_dq = force_torque_derivative(Jf6[:, None], force[:, None]) + JfT @ (Kp * (Jt - Jf) + Kd * (dvt - dvf))
            dtau_dv = JfT @ (Kd * (Jt - Jf))
            Kx[:, :, :nv] += mask[:, None] * dtau_dq
            Kx[:, :, nv:] += mask[:, None] * dtau_dv
        return Kx, KF

    def sensitivities(self, X: np.ndarray, U: np.ndarray):
        """Su (T+1, nx, nw) = dx_t/dw and Uw (T, nu, nw) = du_t/dw by forward recursion (eqs. 2-3)."""
        ocp, plant = self.ocp, self.ocp.plant
        nv, T = plant.nv, ocp.T
        A, B = trajectory_derivatives(plant, self.data, X, U)
        Kx, KF = self.control_law_jacobians(X, U)
        has_bias = ocp.gravity_mask is not None or ocp.compensate is not None or ocp.tracking is not None
        Su = np.zeros((T + 1, plant.nx, self.ocp.nw))
        Uw = self.EPhi.copy()
        for t in range(T):
            if has_bias:  # du/dw through the control law's bias: K_t Su_t (+ its force dependence)
                Uw[t, :nv] += Kx[t] @ Su[t] + KF[t] @ Uw[t, nv:]
            Su[t + 1] = A[t] @ Su[t] + B[t] @ Uw[t]  # eq. (2), column block of S_u Psi
        return Su, Uw

    def gauss_newton(self, X, U, Su, Uw, terms):
        """Gradient gw (nw,) and Gauss-Newton Hessian Hw (nw, nw) of sum ||r||^2 / 2 (eq. 11), with the
        stacked residual Jacobian Jw (m, nw) and residuals r (m,)."""
        nw = self.ocp.nw
        blocks = []
        for term in terms:
            res = term(X, U, True)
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

    def _geodesic_acceleration(
        self, cur: _Eval, Jw: np.ndarray, v: np.ndarray, M: np.ndarray, h: float = 0.1
    ):
        """Second-order correction along the valley (Transtrum and Sethna's geodesic acceleration).

        r_vv ~ (2/h) ((r(w + h v) - r(w)) / h - Jw v) is the residuals' second directional derivative;
        a = -M^-1 Jw^T r_vv. Returned only when it is small beside v (2|a| <= 0.75 |v|), else None.
        """
        probe = self.evaluate(cur.w + h * v)
        if probe.r is None:
            return None
        r_vv = (2.0 / h) * ((probe.r - cur.r) / h - Jw @ v)
        a = _solve_spd(M, -(Jw.T @ r_vv))
        return a if 2.0 * np.linalg.norm(a) <= 0.75 * np.linalg.norm(v) else None

    # --- the iterations --------------------------------------------------------------------------
    def solve(self, w0: np.ndarray | None = None, callback: Callable | None = None) -> ILQRResult:
        """Iterate from ``w0`` (zeros by default) until the convergence rule, a stall or max_iter."""
        s = self.settings
        start = time.perf_counter()
        w = np.zeros(self.ocp.nw) if w0 is None else np.array(w0, dtype=float)
        if w.shape != (self.ocp.nw,):
            raise ValueError(f"initial weights must have shape ({self.ocp.nw},), got {w.shape}")
        cur = self.evaluate(w)
        costs = [cur.cost]
        terms = self.ocp.terms + self.extra_terms
        mu = s.mu0
        status, iterations = "max_iterations", 0
        if not np.isfinite(cur.total):
            status = "stalled"
        while iterations < s.max_iter and status == "max_iterations":
            Su, Uw = self.sensitivities(cur.X, cur.U)
            gw, Hw, Jw, _ = self.gauss_newton(cur.X, cur.U, Su, Uw, terms)
            D = np.diag(np.maximum(np.diag(Hw), 1e-12 * max(np.max(np.diag(Hw)), 1e-300)))
            # convergence rule: decrease predicted by the full, undamped Gauss-Newton step
            dw_gn = _solve_spd(Hw + 1e-12 * D, -gw)
            if -gw @ dw_gn <= s.tol * cur.total:
                status = "converged"
                break
            accepted = None
            for _ in range(s.max_damping_raises + 1):
                v = _solve_spd(Hw + mu * D, -gw)  # eq. (11), Levenberg-Marquardt damped
                a = self._geodesic_acceleration(cur, Jw, v, Hw + mu * D) if s.geodesic else None
                slope = 2.0 * gw @ v  # d c / d alpha at alpha = 0 (c = sum r^2)
                alpha = 1.0
                while alpha >= s.alpha_min:
                    step = alpha * v if a is None else alpha * v + 0.5 * alpha**2 * a
                    trial = self.evaluate(w + step)
                    if trial.total <= cur.total + s.armijo * alpha * slope:
                        accepted = trial
                        break
                    alpha *= 0.5
                if accepted is not None:
                    break
                mu = max(mu * 10.0, 1e-6)
            if accepted is None:
                status = "stalled"
                break
            mu = mu / 3.0 if alpha == 1.0 else mu * 2.0
            mu = min(max(mu, s.mu_min), 1e9)
            w, cur = accepted.w, accepted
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


def _solve_spd(H: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve H x = b for a symmetric positive (semi-)definite H: Cholesky, least squares as fallback."""
    try:
        L = np.linalg.cholesky(H)
        return np.linalg.solve(L.T, np.linalg.solve(L, b))
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(H, b, rcond=None)[0]


def solve(ocp: OCP, w0=None, extra_terms: Sequence = (), settings: Settings = Settings(), callback=None):
    """Solve ``ocp`` from ``w0`` with optional ``extra_terms`` (e.g. imitation); returns ILQRResult."""
    return Solver(ocp, extra_terms, settings).solve(w0, callback)
