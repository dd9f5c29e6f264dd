"""The human assistance prediction problem (eq. 7) assembled in Crocoddyl: the refinement's problem
(``pinsts.refine``) and the FDDP benchmark's (``benchmarks/bench_vs_crocoddyl.py``).

Crocoddyl is an optional dependency (``pinsts[refine]``): only ``pinsts.refine`` imports this module,
when a refinement runs.

What is the same as pinsts
--------------------------
The problem is translated term by term from a pinsts ``OCP`` (``pinsts.tasks.human.human_problem``),
so that its parameters (weights, bounds, knots) can never drift from ours:

- plant: the same Pinocchio model (from our URDF), damping, ``dt``, ``T`` and semi-implicit Euler
  (``pinsts.refine.models``: the hand force through the custom actuation, loco-3d/crocoddyl issue 1416);
- control law: pinsts applies ``tau_t = g(q_t) + (Psi w)_t`` (``ControlLaw.gravity``). Crocoddyl's control is
  that CP part at full rate: ``u = [u_tau (nv), F (2)]`` with the gravity feed-forward inside the
  actuation, ``ActuationModelGravityForce``::

      tau_eff(x, u) = u_tau + mask g(q) - b v + J^T F,   dtau_dq += mask dg/dq   (computeGeneralizedGravityDerivatives)

  so pinsts' weights w map to Crocoddyl's controls as ``u = ocp.weights_to_controls(w)`` (the cold start
  w = 0 is u = 0 in both: hold the posture by g(q)), and pinsts' applied controls U to
  ``u = U - [mask g(q_t), 0]``;
- costs: every pinsts term gives, at each of its knots t, a cost ``c_t = ||r_t||^2`` (running ones with
  their ``dt`` inside). Crocoddyl's node t computes ``dt_t * weight * a(r)`` with ``a`` the activation
  (which carries a factor 1/2: ``0.5 r^T W r``, or the quadratic barrier
  ``0.5 ||max(r - ub, 0)||^2 + 0.5 ||min(r - lb, 0)||^2``), ``dt_t = dt`` on the running nodes
  0..T-1 and 1 on the terminal node T. Each term is therefore added with ``weight = 2 s / dt_t``,
  ``s`` the pinsts term's scalar factor, on exactly the nodes of its knots (pinsts' state penalties
  start at knot 1: node 0 gets the effort only; knot T is the terminal node, where the running
  penalties keep their ``dt`` through the weight).

Term by term (pinsts ``tasks.costs`` -> Crocoddyl)::

    ControlRegularisation  effort on the APPLIED torque   ResidualModelAppliedControl (Python: r = u + [mask g(q), 0],
                                                          Rx = [mask dg/dq, 0], Ru = I) + ActivationModelWeightedQuad(w dt)
    StateTarget (selection S, e.g. final speeds, arm speeds)  ResidualModelState + ActivationModelWeightedQuad
    StateTarget (general S, the absolute segment angles   ResidualModelLinearState (Python: r = S x - target,
                 phi = cumsum(q[:3]))                     Rx = S) + ActivationModelWeightedQuad(w)
    BoxPenalty (joint limits)                             ResidualModelState + ActivationModelQuadraticBarrier
    ComOverSupport (whole-body CoM x in the support)     ResidualModelCoMPosition + ActivationModelQuadraticBarrier,
                                                          bounds and weight mapped by com_bounds_for_crocoddyl
                                                          (Crocoddyl's CoM leaves out the fixed foot, ours has it)
    FrameInAnnulus (hand's distance to a point)          ResidualModelFrameDistance (Python: r = |p - c|,
                                                          Rx = (p - c)^T J / |p - c|) + QuadraticBarrier([inner, outer])
    FrameInBox (hand x, z in a box)                      ResidualModelFramePlanar (Python: r = p(q), Rx = J)
                                                          + QuadraticBarrier

The hinge-squared penalties are exactly the quadratic barrier (beta = 1, infinite bounds kept
infinite).

Crocoddyl's own frame residuals cannot be used: with crocoddyl 3.2.1 and pin 4.1.0 (cmeel wheels),
``ResidualModelFrameTranslation`` reads ``oMf`` as zeros after the node's calc and may crash the
interpreter (the same mismatch between the Pinocchio compiled into libcrocoddyl and the pin wheel as
the ABA path's missing gravity, ``models.free_fwd_dynamics``). The hand's kinematics therefore go
through small Python residuals with their own ``pin.Data``. ``ResidualModelState`` and
``ResidualModelCoMPosition`` are right (checked by the cost test and by finite differences).

``tests/test_crocoddyl_cost.py`` checks that ``problem.calc`` of a control sequence equals
pinsts' cost of the same sequence to 1e-8 relative, and the Python residuals' derivatives against
finite differences.

What differs
------------
Crocoddyl optimises the full-rate controls (T (nv + 2) numbers) where pinsts optimises the CP weights
(n_basis (nv + 2)); its optimum can be lower than pinsts' CP-restricted one.
"""

from __future__ import annotations

import crocoddyl
import numpy as np
import pinocchio as pin

from ..dynamics import frame_jacobian, frame_position, point_velocity_derivative, step
from ..ilqr import OCP, Solver
from ..tasks.costs import (
    BoxPenalty,
    ComOverSupport,
    ControlRegularisation,
    FrameInAnnulus,
    FrameInBox,
    FrameSpeed,
    StateTarget,
    _knots,
)
from .models import ActuationDataForce, ActuationModelForce, com_bounds_for_crocoddyl, free_fwd_dynamics

BIG = np.inf  # "unbounded" in ActivationBounds (kept as +-max double by Crocoddyl)


# --- the plant with the gravity feed-forward --------------------------------------------------------


class ActuationModelGravityForce(ActuationModelForce):
    """``tau_eff = u[:nv] + mask g(q) - b v + sum_p sign_p J_p^T u[nv:]`` (nv,) and its exact derivatives.

    The pinsts control law's feed-forward (``OCP.law.gravity``) inside the actuation: Crocoddyl's
    control ``u_tau`` is the part pinsts' primitives shape.
    """

    def __init__(self, state: crocoddyl.StateMultibody, plant, mask: np.ndarray):
        ActuationModelForce.__init__(self, state, plant)
        self.mask = np.asarray(mask, dtype=float)

    def calc(self, data: ActuationDataForce, x: np.ndarray, u: np.ndarray | None = None) -> None:
        if u is None:
            return
        ActuationModelForce.calc(self, data, x, u)
        q = x[: self.nv]
        data.tau[:] += self.mask * pin.computeGeneralizedGravity(self.plant.model, data.pinocchio, q)

    def calcDiff(self, data: ActuationDataForce, x: np.ndarray, u: np.ndarray | None = None) -> None:
        if u is None:
            return
        ActuationModelForce.calcDiff(self, data, x, u)
        q = x[: self.nv]
        dg = pin.computeGeneralizedGravityDerivatives(self.plant.model, data.pinocchio, q)
        data.dtau_dx[:, : self.nv] += self.mask[:, None] * dg

    def commands(self, data: ActuationDataForce, x: np.ndarray, tau: np.ndarray) -> None:
        """Controls producing ``tau`` with zero force: ``u = [tau + b v - mask g(q), 0]``."""
        nv = self.nv
        g = pin.computeGeneralizedGravity(self.plant.model, data.pinocchio, x[:nv])
        data.u[:nv] = tau + self.plant.damping * x[nv:] - self.mask * g
        data.u[nv:] = 0.0


# --- Python residuals for what Crocoddyl lacks --------------------------------------------------------


class _ResidualDataPin(crocoddyl.ResidualDataAbstract):
    """Residual data with its own Pinocchio data (the residual's kinematics, independent of the node's)."""

    def __init__(self, model, collector):
        crocoddyl.ResidualDataAbstract.__init__(self, model, collector)
        self.pinocchio = model.pin_model.createData()


class ResidualModelAppliedControl(crocoddyl.ResidualModelAbstract):
    """``r = u + [mask g(q), 0]`` (nu,): the APPLIED torques and the force; ``Rx = [[mask dg/dq, 0], 0]``,
    ``Ru = I``."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, mask: np.ndarray):
        crocoddyl.ResidualModelAbstract.__init__(self, state, nu, nu, True, False, True)
        self.pin_model = state.pinocchio
        self.nv = state.nv
        self.mask = np.asarray(mask, dtype=float)

    def createData(self, collector):
        data = _ResidualDataPin(self, collector)
        data.Ru[:, :] = np.eye(self.nu)
        return data

    def calc(self, data, x, u=None):
        nv = self.nv
        data.r[:] = u
        data.r[:nv] += self.mask * pin.computeGeneralizedGravity(self.pin_model, data.pinocchio, x[:nv])

    def calcDiff(self, data, x, u=None):
        nv = self.nv
        dg = pin.computeGeneralizedGravityDerivatives(self.pin_model, data.pinocchio, x[:nv])
        data.Rx[:nv, :nv] = self.mask[:, None] * dg


class ResidualModelLinearState(crocoddyl.ResidualModelAbstract):
    """``r = S x - target`` (m,), ``Rx = S``: a linear map of the state (e.g. absolute segment angles)."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, S: np.ndarray, target: np.ndarray):
        S = np.asarray(S, dtype=float)
        v_dep = bool(np.any(S[:, state.nq :] != 0))
        crocoddyl.ResidualModelAbstract.__init__(self, state, S.shape[0], nu, True, v_dep, False)
        self.S, self.target = S, np.asarray(target, dtype=float)

    def calc(self, data, x, u=None):
        data.r[:] = self.S @ x - self.target

    def calcDiff(self, data, x, u=None):
        data.Rx[:, :] = self.S


class ResidualModelFramePlanar(crocoddyl.ResidualModelAbstract):
    """``r = p(q)`` (2,), the world (x, z) of a frame [m]; ``Rx = [J, 0]`` (its (x, z) Jacobian)."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, plant, frame: int):
        crocoddyl.ResidualModelAbstract.__init__(self, state, 2, nu, True, False, False)
        self.pin_model, self.plant, self.frame = state.pinocchio, plant, frame
        self.nv = state.nv

    def createData(self, collector):
        return _ResidualDataPin(self, collector)

    def calc(self, data, x, u=None):
        data.r[:] = frame_position(self.plant, data.pinocchio, x[: self.nv], self.frame)

    def calcDiff(self, data, x, u=None):
        data.Rx[:, : self.nv] = frame_jacobian(self.plant, data.pinocchio, x[: self.nv], self.frame)


class ResidualModelFrameDistance(crocoddyl.ResidualModelAbstract):
    """``r = |p(q) - c|`` (1,), p the world (x, z) of a frame, c a world point; ``Rx = (p - c)^T J / |p - c|``."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, plant, frame: int, centre: np.ndarray):
        crocoddyl.ResidualModelAbstract.__init__(self, state, 1, nu, True, False, False)
        self.pin_model, self.plant, self.frame = state.pinocchio, plant, frame
        self.centre = np.asarray(centre, dtype=float)
        self.nv = state.nv

    def createData(self, collector):
        return _ResidualDataPin(self, collector)

    def calc(self, data, x, u=None):
        d = frame_position(self.plant, data.pinocchio, x[: self.nv], self.frame) - self.centre
        data.r[0] = np.hypot(d[0], d[1])

    def calcDiff(self, data, x, u=None):
        q = x[: self.nv]
        d = frame_position(self.plant, data.pinocchio, q, self.frame) - self.centre
        J = frame_jacobian(self.plant, data.pinocchio, q, self.frame)
        Rx = data.Rx  # a (1, nx) Eigen matrix comes back as a 1-D view
        Rx.reshape(-1)[: self.nv] = (d / np.hypot(d[0], d[1])) @ J


class ResidualModelFrameVelocityPlanar(crocoddyl.ResidualModelAbstract):
    """``r = (J(q) v)`` (2,), the world (x, z) velocity of a frame [m/s]; ``Rx = [d(Jv)/dq, J]``."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, frame: int):
        crocoddyl.ResidualModelAbstract.__init__(self, state, 2, nu, True, True, False)
        self.pin_model, self.frame, self.nv = state.pinocchio, frame, state.nv

    def createData(self, collector):
        return _ResidualDataPin(self, collector)

    def _jacobian(self, data, q):
        return pin.computeFrameJacobian(self.pin_model, data.pinocchio, q, self.frame, pin.LOCAL_WORLD_ALIGNED)

    def calc(self, data, x, u=None):
        q, v = x[: self.nv], x[self.nv :]
        data.r[:] = self._jacobian(data, q)[[0, 2]] @ v

    def calcDiff(self, data, x, u=None):
        q, v = x[: self.nv], x[self.nv :]
        J6 = self._jacobian(data, q)
        data.Rx[:, : self.nv] = point_velocity_derivative(J6, v)[[0, 2]]
        data.Rx[:, self.nv :] = J6[[0, 2]]


# --- translation of the pinsts terms -------------------------------------------------------------------


def _selection(S: np.ndarray):
    """Indices if every row of S picks one state entry with coefficient 1, else None."""
    S = np.asarray(S)
    if not np.all((S == 0) | (S == 1)) or not np.all(S.sum(axis=1) == 1):
        return None
    idx = np.argmax(S, axis=1)
    return idx if len(set(idx.tolist())) == len(idx) else None


def _term_knots(term, T: int) -> np.ndarray:
    """Knots (0..T) where a pinsts term has residuals."""
    if isinstance(term, ControlRegularisation):
        return np.arange(T)
    if isinstance(term, (BoxPenalty, FrameInAnnulus, FrameInBox, FrameSpeed)):
        return np.arange(1, T + 1)
    if isinstance(term, (StateTarget, ComOverSupport)):
        return np.unique(np.atleast_1d(_knots(term.knots, T) % (T + 1)))
    raise NotImplementedError(f"no Crocoddyl translation for the pinsts term {type(term).__name__}")


def _term_cost(term, weight, state, nu: int, ocp: OCP):
    """(crocoddyl.CostModelResidual, s): the term's cost model and pinsts' scalar factor s, such that
    pinsts' c_t = s * 2 * a(r_t) with a Crocoddyl's activation; ``weight`` the term's in ``ocp.cost``."""
    nx, dt = state.nx, ocp.cost.dt
    w_eff = np.asarray(weight, dtype=float) * (dt if term.running else 1.0)  # pinsts' s^2
    if isinstance(term, ControlRegularisation):
        if term.reference is not None:
            raise NotImplementedError("ControlRegularisation with a reference")
        act = crocoddyl.ActivationModelWeightedQuad(np.broadcast_to(w_eff, (nu,)).copy())
        if ocp.law.gravity is None:
            res = crocoddyl.ResidualModelControl(state, nu)
        else:
            res = ResidualModelAppliedControl(state, nu, ocp.law.gravity)
        return crocoddyl.CostModelResidual(state, act, res), 1.0
    if isinstance(term, StateTarget):
        target = np.asarray(term.target, dtype=float)
        if target.ndim != 1:
            raise NotImplementedError("StateTarget with a time-varying target")
        idx = _selection(term.S)
        if idx is not None:
            xref, w = np.zeros(nx), np.zeros(nx)
            xref[idx], w[idx] = target, w_eff
            res = crocoddyl.ResidualModelState(state, xref, nu)
        else:
            w = np.broadcast_to(w_eff, (len(target),)).copy()
            res = ResidualModelLinearState(state, nu, term.S, target)
        return crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelWeightedQuad(w), res), 1.0
    if isinstance(term, BoxPenalty):
        idx = _selection(term.S)
        if idx is None:
            raise NotImplementedError("BoxPenalty on a non-selection")
        lb, ub = np.full(nx, -BIG), np.full(nx, BIG)
        lb[idx], ub[idx] = term.lower, term.upper
        act = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb, ub, 1.0))
        res = crocoddyl.ResidualModelState(state, np.zeros(nx), nu)
        return crocoddyl.CostModelResidual(state, act, res), float(w_eff)
    if isinstance(term, ComOverSupport):
        if term.q_slice != slice(0, state.nq):
            raise NotImplementedError("ComOverSupport on part of the state")
        lb_m, ub_m, scale = com_bounds_for_crocoddyl(state.pinocchio, term.lower, term.upper)
        bounds = crocoddyl.ActivationBounds(np.array([lb_m, -BIG, -BIG]), np.array([ub_m, BIG, BIG]), 1.0)
        res = crocoddyl.ResidualModelCoMPosition(state, np.zeros(3), nu)
        return crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelQuadraticBarrier(bounds), res), (
            float(w_eff) * scale
        )
    if isinstance(term, FrameInAnnulus):
        bounds = crocoddyl.ActivationBounds(np.array([term.inner]), np.array([term.outer]), 1.0)
        res = ResidualModelFrameDistance(state, nu, ocp.plant, term.frame, term.centre)
        return crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelQuadraticBarrier(bounds), res), float(
            w_eff
        )
    if isinstance(term, FrameInBox):
        bounds = crocoddyl.ActivationBounds(np.asarray(term.lower, float), np.asarray(term.upper, float), 1.0)
        act = crocoddyl.ActivationModelQuadraticBarrier(bounds)
        res = ResidualModelFramePlanar(state, nu, ocp.plant, term.frame)
        return crocoddyl.CostModelResidual(state, act, res), float(w_eff)
    if isinstance(term, FrameSpeed):
        res = ResidualModelFrameVelocityPlanar(state, nu, term.frame)
        return crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelQuad(2), res), float(w_eff)
    raise NotImplementedError(f"no Crocoddyl translation for the pinsts term {type(term).__name__}")


def croco_problem(ocp: OCP) -> crocoddyl.ShootingProblem:
    """The pinsts OCP as a ``crocoddyl.ShootingProblem`` over full-rate controls u = [u_tau, F] (T, nu).

    Nodes with the same set of terms share one action model (node 0, nodes 1..T-1 and node T for the
    human problem).
    """
    if ocp.u0 is not None or ocp.law.compensate is not None or ocp.law.tracking is not None:
        raise NotImplementedError(
            "u0 and force compensation are not translated (the human problem has neither)"
        )
    plant, T = ocp.plant, ocp.T
    state = crocoddyl.StateMultibody(plant.model)
    mask = np.zeros(plant.nv) if ocp.law.gravity is None else ocp.law.gravity
    actuation = ActuationModelGravityForce(state, plant, mask)
    nu = actuation.nu
    knots = [set(_term_knots(term, T).tolist()) for term in ocp.cost.terms]
    models: dict[tuple, crocoddyl.IntegratedActionModelEuler] = {}
    nodes = []
    for t in range(T + 1):
        active = tuple(i for i, k in enumerate(knots) if t in k)
        terminal = t == T
        key = (active, terminal)
        if key not in models:
            dt_node = 1.0 if terminal else plant.dt
            costs = crocoddyl.CostModelSum(state, nu)
            for i in active:
                name, term, weight = ocp.cost.items[i]
                cost, s = _term_cost(term, weight, state, nu, ocp)
                costs.addCost(name, cost, 2.0 * s / dt_node)
            models[key] = crocoddyl.IntegratedActionModelEuler(
                free_fwd_dynamics(state, actuation, costs), 0.0 if terminal else plant.dt
            )
        nodes.append(models[key])
    return crocoddyl.ShootingProblem(np.asarray(ocp.x0, dtype=float), nodes[:T], nodes[T])


# --- conversions and pinsts' cost of a full-rate control sequence ---------------------------------------


def applied_to_croco(ocp: OCP, X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Crocoddyl controls u (T, nu) of pinsts' applied controls U (T, nu) along states X (T+1, nx):
    ``u = U - [mask g(q_t), 0]``."""
    u = np.array(U, dtype=float)
    if ocp.law.gravity is not None:
        model, data, nv = ocp.plant.model, ocp.plant.create_data(), ocp.plant.nv
        for t in range(ocp.T):
            u[t, :nv] -= ocp.law.gravity * pin.computeGeneralizedGravity(model, data, X[t, :nv])
    return u


def pinsts_rollout(ocp: OCP, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pinsts' states X (T+1, nx) and applied controls U (T, nu) under Crocoddyl controls u (T, nu)."""
    plant, nv = ocp.plant, ocp.plant.nv
    data = plant.create_data()
    X = np.empty((ocp.T + 1, plant.nx))
    U = np.array(u, dtype=float)
    X[0] = ocp.x0
    for t in range(ocp.T):
        if ocp.law.gravity is not None:
            U[t, :nv] += ocp.law.gravity * pin.computeGeneralizedGravity(plant.model, data, X[t, :nv])
        X[t + 1] = step(plant, data, X[t], U[t])
    return X, U


def pinsts_cost(ocp: OCP, u: np.ndarray, names=None) -> float:
    """pinsts' emulation cost (its own terms, or those ``names``, on its own rollout) of Crocoddyl
    controls u (T, nu)."""
    X, U = pinsts_rollout(ocp, u)
    by_term = Solver(ocp).term_costs(X, U)
    return float(sum(c for name, c in by_term.items() if names is None or name in names))


def croco_cost(problem: crocoddyl.ShootingProblem, u: np.ndarray) -> tuple[float, np.ndarray]:
    """Crocoddyl's total cost of controls u (T, nu) on its own rollout, and that rollout X (T+1, nx)."""
    us = [np.asarray(ut, dtype=float) for ut in u]
    xs = problem.rollout(us)
    return float(problem.calc(xs, us)), np.array(xs)


def term_costs(problem: crocoddyl.ShootingProblem) -> dict[str, float]:
    """Per-term totals after ``problem.calc`` (each node's cost times its dt, the terminal's unscaled)."""
    out: dict[str, float] = {}
    for model, data in zip(problem.runningModels, problem.runningDatas):
        for name, cost in data.differential.costs.costs.todict().items():
            weight = model.differential.costs.costs[name].weight
            out[name] = out.get(name, 0.0) + model.dt * weight * cost.cost
    for name, cost in problem.terminalData.differential.costs.costs.todict().items():
        weight = problem.terminalModel.differential.costs.costs[name].weight
        out[name] = out.get(name, 0.0) + weight * cost.cost
    return out


# --- FDDP with a trace -----------------------------------------------------------------------------------


class CallbackTrace(crocoddyl.CallbackAbstract):
    """Records (wall time since ``start`` [s], cost, stop) after every FDDP iteration."""

    def __init__(self):
        crocoddyl.CallbackAbstract.__init__(self)
        self.start = None
        self.times: list[float] = []
        self.costs: list[float] = []
        self.stops: list[float] = []

    def __call__(self, solver):
        import time

        self.times.append(time.perf_counter() - self.start)
        self.costs.append(solver.cost)
        self.stops.append(solver.stop)


def solve_fddp(problem: crocoddyl.ShootingProblem, u0: np.ndarray, maxiter: int = 500, th_stop: float = 1e-9):
    """FDDP from the controls u0 (T, nu) and their rollout (a feasible start).

    Stopping rule (crocoddyl ``SolverFDDP::solve``, ``SolverDDP::stoppingCriteria``): stop when the
    current iterate is feasible and ``stop = |d1 + d2 / 2| < th_stop`` (default 1e-9), the absolute
    decrease of the cost the local quadratic model expects from a full step; else ``maxiter``.
    Returns (solver, trace, converged, wall time [s]); the trace starts with (0, initial cost).
    """
    import time

    us = [np.asarray(u, dtype=float) for u in u0]
    xs = problem.rollout(us)
    solver = crocoddyl.SolverFDDP(problem)
    solver.th_stop = th_stop
    trace = CallbackTrace()
    solver.setCallbacks([trace])
    c0 = float(problem.calc(xs, us))
    trace.start = time.perf_counter()
    converged = solver.solve(xs, us, maxiter, True)
    wall = time.perf_counter() - trace.start
    trace.times.insert(0, 0.0)
    trace.costs.insert(0, c0)
    trace.stops.insert(0, np.nan)
    return solver, trace, bool(converged), wall
