"""The compiled backend: the same problem as ``backend.python``'s with its loops in the compiled core
(``pinsts._core``, C++ on Pinocchio's own algorithms), and the tasks' kinematic loops there too.

``CompiledProblem`` is the reference problem with each of its steps replaced by the core's twin (the
rollout, the kinematics pass, the derivatives, the law's Jacobians, the sensitivity recursion, the
factor). Where every cost term has a twin in the core (``cost.Term.compiled_spec``), the costs run there
too, and the problem is bound once in the core (``_core.Problem``): an evaluation, the linearisation and
the whole damped step (its line search, geodesic probe and damping raises) are one call each. A term
without a twin (a user's own) is evaluated on the Python path beside the compiled rollouts.

``CompiledChainProblem`` is the same for the closed chain of the contact coupling (``contact.ChainPlant``):
its step (the Euler step, then the projection onto the loop), the derivatives (A, B and the force's
F, F_x, F_u), the law's Jacobians and the (dense) sensitivity recursion in the core's ``Chain``, the costs
in the cost program (``costs.ChainForce``'s twin reads the chain's force), the damped step the Python
path's.
"""

from __future__ import annotations

import numpy as np

from .. import core
from ..contact import ChainLaw, ChainPlant
from ..control import ControlLaw
from ..cost import Cost
from ..dynamics import Plant, finite_difference_motion
from ..errors import PinstsError
from .python import Evaluation, NumpyFactor, PythonProblem, Stacked, Step, Timer, scored, timed


def core_law(plant: Plant, law: ControlLaw) -> tuple:
    """The law as the compiled core's functions take it: (gravity mask or None, compensated frame or -1,
    its sign, (follower, target, Kp, Kd, mask) or None)."""
    frame, sign = (-1, 0.0) if law.compensate is None else plant.force_points[law.compensate]
    tr = law.tracking
    tracking = None if tr is None else (tr.follower, tr.target, float(tr.Kp), float(tr.Kd), tr.mask)
    return law.gravity, int(frame), float(sign), tracking


def core_step(plant: Plant, law: ControlLaw) -> tuple:
    """The plant's step and the law as the compiled core's rollout, evaluation and linearisation take
    them: (dt, damping, force frames, their signs, *core_law)."""
    return (plant.dt, plant.damping, [f for f, _ in plant.force_points], plant.signs, *core_law(plant, law))


def cost_program(costs, T: int, nx: int, nu: int, chain: tuple | None = None):
    """The compiled twin (``_core.CostProgram``) of the costs ``costs`` (``cost.Cost``, the emulation
    cost first), or None when a term has none (``Term.compiled_spec``): those costs then run on the
    Python path. The terms name their kind (one of the core's ``_core.TERM_KINDS``, its one table).
    ``chain``: (the problem's ``contact.ChainPlant``, its ``_core.Chain``), which a ``chain_force`` term
    of that plant reads its force from (a chain force term of another plant has no twin)."""
    specs = []
    for cost in costs:
        more = cost.compiled_specs(T, nx, nu)
        if more is None:
            return None
        for spec in more:
            if spec["kind"] == "chain_force":
                if chain is None or spec["plant"] is not chain[0]:
                    return None
                spec = {**spec, "chain": chain[1]}  # (the cost keeps its specs: not written into)
            specs.append(spec)
    return core.module().CostProgram(specs, len(costs[0].items))


def core_chain(plant: ChainPlant):
    """The compiled core's twin of the closed chain (``_core.Chain``): its model, weld, proximal settings,
    projection metric and sub-steps, as ``contact.ClosedChain`` holds them."""
    c = plant.chain
    return core.module().Chain(
        c.model, c.constraint, float(c.dt), np.asarray(c.damping, dtype=float),
        None if c.metric is None else np.asarray(c.metric, dtype=float), float(c.accuracy), float(c.mu),
        int(c.max_iter), int(c.gripper), int(c.hand), int(c.substeps),
    )


class CoreFactor(NumpyFactor):
    """H (n, n) factored once by Eigen's Cholesky in the core, least squares where it fails (the same
    fallback as ``NumpyFactor``'s)."""

    def __init__(self, H: np.ndarray):
        self.H = H
        factor = core.module().Cholesky(H)
        self._solve = factor.solve if factor.ok else None


class _CompiledCosts(PythonProblem):
    """What both compiled problems share: the costs' compiled twin (``self.program``, None where a term
    has none: the Python path's terms then run) on a known rollout, its Jacobian in w, and the core's
    factor. Subclasses set ``program`` (and ``_stack``) after ``PythonProblem.__init__``."""

    program = None

    def evaluate_rollout(self, w: np.ndarray, X: np.ndarray, U: np.ndarray) -> Evaluation:
        if self.program is None or not np.all(np.isfinite(X)):
            return super().evaluate_rollout(w, X, U)
        r, cost, total = self.program.evaluate(self.ocp.plant.model, self.data, X, U)
        return scored(w, X, U, cost, total, r)

    def linearisation_kinematics(self, X: np.ndarray):
        # each compiled step makes its own pass; only the Python path's cost terms read this one
        return None if self.program is not None else super().linearisation_kinematics(X)

    def residual_jacobians(self, kin, X, U, Su, Uw):
        if self.program is None:
            return super().residual_jacobians(kin, X, U, Su, Uw)
        return self.program_jacobian(X, U, Su, Uw)

    def program_jacobian(self, X: np.ndarray, U: np.ndarray, Su: np.ndarray, Uw: np.ndarray) -> Stacked:
        """The residuals at (X, U) and their Jacobian in w from Su, Uw, by the costs' compiled twin."""
        nw = self.ocp.nw
        Jw, r = self.program.jacobian(self.ocp.plant.model, self.data, X, U, Su.reshape(-1, nw), Uw.reshape(-1, nw))
        return Stacked(Jw, r)

    def factor(self, H: np.ndarray) -> CoreFactor:
        return CoreFactor(H)


class CompiledProblem(_CompiledCosts):
    """An ``OCP`` (and an optional ``extra`` cost) on the compiled core (module docstring)."""

    def __init__(self, ocp, extra: Cost | None = None, timer: Timer | None = None):
        if not isinstance(ocp.plant, Plant):
            raise PinstsError(
                f"CompiledProblem takes a Pinocchio Plant, not a {type(ocp.plant).__name__}; a closed chain's problem is "
                "CompiledChainProblem, another plant's the Python backend's"
            )
        super().__init__(ocp, extra, timer, kinematics_backend=COMPILED)
        plant = ocp.plant
        self.step = core_step(plant, ocp.law)
        # the costs' compiled twin (None: a term without one); it reads its own frames
        self.program = cost_program(self.costs, ocp.T, plant.nx, plant.nu)
        self.bound = None  # the problem bound once in the core: evaluations, linearisation, damped step
        if self.program is not None:
            self._stack = np.empty((self.program.rows, ocp.nw))
            self.bound = core.module().Problem(
                plant.model, self.data, ocp.x0, ocp.Phi, list(ocp.channels), ocp.u0,
                self.step, self.EPhi.reshape(-1, ocp.nw), self.program,
            )
        self._bound_settings = None

    # --- rollout and cost ----------------------------------------------------------------------
    def controls(self, w: np.ndarray) -> np.ndarray:
        if self.bound is None:
            return super().controls(w)
        return self.bound.controls(np.asarray(w, dtype=float))

    def _rollout(self, U0: np.ndarray):
        return core.module().rollout(self.ocp.plant.model, self.data, self.ocp.x0, U0, *self.step)

    def evaluate(self, w: np.ndarray) -> Evaluation:
        if self.bound is None:
            return super().evaluate(w)
        self.evaluations += 1  # the controls, the rollout, the same residuals and sums: one call
        X, U, r, cost, total = self.bound.evaluate(np.asarray(w, dtype=float))
        return scored(w, X, U, cost, total, r)  # (inf where a state is not finite: the core checks X)

    # --- linearisation ---------------------------------------------------------------------------
    def linearise(self, X: np.ndarray, U: np.ndarray, sensitivities: bool = True, out: np.ndarray | None = None):
        """As the Python path's; with every term compiled and ``sensitivities=False`` (the solver's own
        use: the model needs only Jw and r), one call of the core that returns only the rows of nonzero
        Jacobian (``Stacked.rows``), Su and Uw None; ``out`` (``(program.rows, nw)``): the array that
        Jacobian is written into (``Stacked.Jw`` is then a view of it, until the next call with it)."""
        if sensitivities or self.bound is None:
            return super().linearise(X, U, sensitivities, out)
        Jw = np.empty((self.program.rows, self.ocp.nw)) if out is None else out
        k, r, rows = self.bound.linearise(X, U, Jw)
        return None, None, Stacked(Jw[:k], r, rows)

    def derivatives(self, X, U, kin):
        plant, T, nv = self.ocp.plant, U.shape[0], self.ocp.plant.nv
        frames = [frame_id for frame_id, _ in plant.force_points]
        A, B = core.module().derivatives(plant.model, self.data, X[:T], U, plant.dt, plant.damping, frames, plant.signs)
        return A.reshape(T, 2 * nv, 2 * nv), B.reshape(T, 2 * nv, nv + 2)

    def law_jacobians(self, X, U, kin):
        plant, T = self.ocp.plant, U.shape[0]
        Kx, KF = core.module().law_jacobians(plant.model, self.data, X[:T], U, *core_law(plant, self.ocp.law))
        return Kx.reshape(T, plant.nv, plant.nx), KF.reshape(T, plant.nv, 2)

    def sensitivities(self, A, B, Kx, KF):
        ocp, plant = self.ocp, self.ocp.plant
        T, nv, nx, nu, nw = ocp.T, plant.nv, plant.nx, plant.nu, ocp.nw
        bias = (Kx.reshape(T * nv, nx), KF.reshape(T * nv, 2)) if ocp.law.biased else (None, None)
        Su, Uw = core.module().sensitivities(
            A.reshape(T * nx, nx), B.reshape(T * nx, nu), self.EPhi.reshape(T * nu, nw), *bias, nv, plant.dt
        )
        return Su.reshape(T + 1, nx, nw), Uw.reshape(T, nu, nw)

    # --- the damped step ---------------------------------------------------------------------------
    def damped_step(self, d, cur: Evaluation, mu: float, settings) -> Step:
        """The Python path's steps, in the core where the problem is bound there (its line search, geodesic
        probe and damping raises; the trials' rollouts counted in ``evaluations``)."""
        if self.bound is None or d.rows is None:  # (rows: the compiled linearisation's stacked Jacobian)
            return super().damped_step(d, cur, mu, settings)
        s = settings
        if s is not self._bound_settings:  # the settings the core reads, bound again when they change
            self.bound.set_settings(
                s.alpha_min, s.backtrack, s.armijo, s.mu_raise, s.mu_after_raise, s.max_damping_raises,
                s.geodesic, s.geodesic_h, s.geodesic_ratio,
            )
            self._bound_settings = s
        accepted, alpha, mu, n, w, X, U, r, cost, total = self.bound.damped_step(
            cur.w, cur.r, cur.total, d.gw, d.Hw, d.D, d.Jw, d.rows, mu
        )
        self.evaluations += n
        return Step(Evaluation(w, X, U, cost, total, r) if accepted else None, alpha, mu)


class CompiledChainProblem(_CompiledCosts):
    """An ``OCP`` on the closed chain (``contact.ChainPlant`` with a ``contact.ChainLaw``; and an optional
    ``extra`` cost) on the compiled core: the reference problem with the rollout, the derivatives, the
    law's Jacobians and the sensitivity recursion replaced by the core's ``Chain``, and the costs by their
    compiled twin where every term has one (module docstring)."""

    def __init__(self, ocp, extra: Cost | None = None, timer: Timer | None = None):
        if not isinstance(ocp.plant, ChainPlant) or not isinstance(ocp.law, ChainLaw):
            raise PinstsError("CompiledChainProblem takes a closed chain's problem (contact.ChainPlant, contact.ChainLaw)")
        super().__init__(ocp, extra, timer, kinematics_backend=COMPILED)
        plant = ocp.plant
        self.chain = core_chain(plant)
        self.gravity = np.asarray(ocp.law.gravity, dtype=float)
        K = getattr(ocp.law, "K", None)  # the law's state feedback (nu, nx), or None
        self.K = None if K is None else np.ascontiguousarray(K, dtype=float)
        self.program = cost_program(self.costs, ocp.T, plant.nx, plant.nu, chain=(plant, self.chain))
        self._EPhi = np.ascontiguousarray(self.EPhi.reshape(-1, ocp.nw))
        if self.program is not None:
            self._stack = np.empty((self.program.rows, ocp.nw))

    # --- rollout and cost ----------------------------------------------------------------------
    def _rollout(self, U0: np.ndarray):
        with timed(self.timer, "rollouts"):
            X, U, _ = self.chain.rollout(self.ocp.x0, U0, self.gravity, self.K)
        return X, U

    def evaluate(self, w: np.ndarray) -> Evaluation:
        if self.program is None:
            return super().evaluate(w)
        self.evaluations += 1
        X, U = self.rollout(w)
        return self.evaluate_rollout(w, X, U)

    # --- linearisation ---------------------------------------------------------------------------
    def linearise(self, X: np.ndarray, U: np.ndarray, sensitivities: bool = True, out: np.ndarray | None = None):
        """As the Python path's; with every term compiled and ``sensitivities=False`` (the solver's own use),
        the chain's derivatives, the law's Jacobians and the sensitivities in one call, then the cost
        program's rows of nonzero Jacobian (``Stacked.rows``; Su and Uw None), as ``CompiledProblem``'s."""
        if sensitivities or self.program is None:
            return super().linearise(X, U, sensitivities, out)
        Su, Uw = self.chain.linearise(X, U, self._EPhi, self.gravity, self.K)
        Jw = np.empty((self.program.rows, self.ocp.nw)) if out is None else out
        k, r, rows = self.program.nonzero_jacobian(self.ocp.plant.model, self.data, X, U, Su, Uw, Jw)
        return None, None, Stacked(Jw[:k], r, rows)

    def derivatives(self, X, U, kin):
        T, nx, nu = U.shape[0], self.ocp.plant.nx, self.ocp.plant.nu
        A, B = self.chain.derivatives(X, U)[:2]  # (X's knot t+1: where step t's projection starts)
        return A.reshape(T, nx, nx), B.reshape(T, nx, nu)

    def law_jacobians(self, X, U, kin):
        T, nx, nu = U.shape[0], self.ocp.plant.nx, self.ocp.plant.nu
        Kx = self.chain.law_jacobians(X[:T], U, self.gravity, self.K)
        return Kx.reshape(T, nu, nx), np.zeros((T, nu, 0))

    def sensitivities(self, A, B, Kx, KF):
        ocp, plant = self.ocp, self.ocp.plant
        T, nx, nu, nw = ocp.T, plant.nx, plant.nu, ocp.nw
        Su, Uw = self.chain.sensitivities(
            A.reshape(T * nx, nx), B.reshape(T * nx, nu), self.EPhi.reshape(T * nu, nw), Kx.reshape(T * nu, nx)
        )
        return Su.reshape(T + 1, nx, nw), Uw.reshape(T, nu, nw)



class CompiledBackend:
    """The compiled core (``pinsts.core``): the problem and the tasks' loops in C++."""

    name = "compiled"

    def problem(self, ocp, extra: Cost | None = None, timer: Timer | None = None):
        """The compiled problem of ``ocp``: a Pinocchio ``Plant``'s (``CompiledProblem``) or a closed chain's
        (``CompiledChainProblem``); another plant's runs on the Python path, which takes any plant with
        ``step`` and ``derivatives``."""
        if isinstance(ocp.plant, ChainPlant) and isinstance(ocp.law, ChainLaw):
            return CompiledChainProblem(ocp, extra, timer)
        if not isinstance(ocp.plant, Plant):
            return PythonProblem(ocp, extra, timer)
        return CompiledProblem(ocp, extra, timer)

    def kinematics(self, model, data, X: np.ndarray, frames: tuple[int, ...]):
        K, nv = X.shape[0], model.nv
        P, J = core.module().kinematics(model, data, X[:, :nv], [int(f) for f in frames])
        P, J = P.reshape(K, len(frames), 3), J.reshape(K, 6, len(frames), nv)
        return {f: P[:, i].copy() for i, f in enumerate(frames)}, {f: J[:, :, i].copy() for i, f in enumerate(frames)}

    def motion_torques(self, model, Q: np.ndarray, dt: float, data=None):
        data = model.createData() if data is None else data
        V, A = finite_difference_motion(Q, dt)
        return core.module().motion_torques(model, data, Q, V, A), V

    def ik(self, model, data, tip: int, target, q, joints, pull, iterations: int) -> np.ndarray:
        tx, tz = target
        return core.module().ik(model, data, int(tip), float(tx), float(tz), np.array(q, dtype=float),
                                list(joints), list(pull), iterations)

    def ik_path(self, model, data, tip: int, base, targets, q0, joints, pull, iterations: int):
        targets = np.asarray(targets, dtype=float).reshape(-1, 2)
        return core.module().ik_path(model, data, int(tip), base, targets, np.array(q0, dtype=float),
                                     list(joints), list(pull), iterations)


COMPILED = CompiledBackend()
