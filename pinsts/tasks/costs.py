"""The cost terms of the two problems, as unweighted residuals (``cost.Term``).

A problem's ``cost.Cost`` names each term and applies its weight where the terms are summed,
``c = sum ||sqrt(weight dt) r||^2`` for a running term (a time integral over knots 1..T, or the steps
0..T-1 for controls) and ``||sqrt(weight) r||^2`` for a term at some knots. Penalties for constraints
are hinge-squared, ``r = y - clip(y, lower, upper)`` (Section II-B: constraints as heavily weighted
costs), or their softplus smoothing. Every term is frozen; the frame terms read their frame's
position and Jacobian from the trajectory's ``kinematics.Kinematics`` (one pass shared by all).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cost import Residual, Term
from ..dynamics import center_of_mass, point_velocity_derivative
from ..kinematics import PLANAR


def _knots(knots, T: int) -> np.ndarray:
    return np.arange(T + 1)[knots] if isinstance(knots, slice) else np.asarray(knots, dtype=int)


def _running_knots(U: np.ndarray) -> np.ndarray:
    """Knots 1..T of a running state term, T = len(U)."""
    return np.arange(1, U.shape[0] + 1)


@dataclass(frozen=True, eq=False)
class StateTarget(Term):
    """``S x_t - target`` at the given knots; S (m, nx) selects or combines state entries, target (m,)
    or (K, m). At the final knot by default; ``running=True`` for a time integral (e.g. knots 1..T)."""

    S: np.ndarray
    target: np.ndarray
    knots: object = -1  # index, list of indices, or slice into 0..T
    running: bool = False

    def residual(self, kin, X, U, derivatives):
        T = U.shape[0]
        k = np.atleast_1d(_knots(self.knots, T) % (T + 1))
        r = X[k] @ self.S.T - self.target
        Jx = np.broadcast_to(self.S, (len(k),) + self.S.shape) if derivatives else None
        return Residual(k, r, Jx, None)

    def compiled_spec(self, T, nx, nu):
        k = np.atleast_1d(_knots(self.knots, T) % (T + 1))
        m = self.S.shape[0]
        return {"kind": "state", "rows": m, "knots": k, "S": _f(self.S), "target": _f(np.broadcast_to(self.target, (len(k), m)))}


@dataclass(frozen=True, eq=False)
class ControlRegularisation(Term):
    """``u_t - reference_t`` on all steps 0..T-1; reference (T, nu) or None (zero). Its weight, one per
    control channel (nu,), is the effort weight of each channel."""

    reference: np.ndarray | None = None

    def residual(self, kin, X, U, derivatives):
        T, nu = U.shape
        r = U if self.reference is None else U - self.reference
        Ju = np.broadcast_to(np.eye(nu), (T, nu, nu)) if derivatives else None
        return Residual(np.arange(T), r, None, Ju)

    def compiled_spec(self, T, nx, nu):
        reference = np.zeros((T, nu)) if self.reference is None else self.reference
        return {"kind": "control", "rows": nu, "knots": np.arange(T), "target": _f(np.broadcast_to(reference, (T, nu)))}


@dataclass(frozen=True, eq=False)
class BoxPenalty(Term):
    """Penalty keeping ``S x_t`` inside [lower, upper] at knots 1..T (a running term).

    Used for joint limits: S selects q. With ``smoothing = 0`` the residual is the hinge
    ``y - clip(y, lower, upper)``; with ``smoothing = eps > 0`` [units of y] it is the softplus hinge
    ``eps (softplus((y - upper) / eps) - softplus((lower - y) / eps))``, smooth everywhere (it tends to
    the hinge as eps -> 0, and inside the box decays like ``eps exp(-d / eps)`` at a distance d from a
    bound). The hinge's kink breaks the Gauss-Newton model where a joint slides along its limit: the
    robot controller of a 60 kg, 1.6 m person (R = 1, 1e4, 1), its hip, knee and elbow on their
    limits, crawled 666 iterations with the hinge and took 58 with eps = 0.01 rad, to a 2% lower cost.
    """

    S: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    smoothing: float = 0.0

    def residual(self, kin, X, U, derivatives):
        k = _running_knots(U)
        y = X[k] @ self.S.T
        if self.smoothing > 0:
            r, slope = _softplus_hinge(y, self.lower, self.upper, self.smoothing)
        else:
            r = y - np.clip(y, self.lower, self.upper)
            slope = (r != 0.0).astype(float)
        if not derivatives:
            return Residual(k, r)
        return Residual(k, r, slope[:, :, None] * self.S[None], None)

    def compiled_spec(self, T, nx, nu):
        m = self.S.shape[0]
        return {
            "kind": "box", "rows": m, "knots": np.arange(1, T + 1), "S": _f(self.S), "eps": float(self.smoothing),
            "lower": _f(np.broadcast_to(self.lower, (m,))), "upper": _f(np.broadcast_to(self.upper, (m,))),
        }


@dataclass(frozen=True, eq=False)
class EffortLimits(Term):
    """Penalty keeping the torques ``u_t[channels]`` within ``+-limit`` on all steps 0..T-1, as the
    fraction of the limit beyond it: the softplus hinge of ``BoxPenalty`` on ``y = u / limit`` with
    width ``smoothing`` (a fraction of the limit), so its weight [1/s] weighs every joint alike.
    ``channels`` (m,) control indices, ``limit`` (m,) [N m]."""

    channels: np.ndarray
    limit: np.ndarray
    smoothing: float = 0.01

    def residual(self, kin, X, U, derivatives):
        T, nu = U.shape
        r, slope = _softplus_hinge(U[:, self.channels] / self.limit, -1.0, 1.0, self.smoothing)
        if not derivatives:
            return Residual(np.arange(T), r)
        Ju = np.zeros((T, len(self.channels), nu))
        rows = np.arange(len(self.channels))
        Ju[:, rows, self.channels] = slope / self.limit
        return Residual(np.arange(T), r, None, Ju)

    def compiled_spec(self, T, nx, nu):
        channels = np.atleast_1d(np.asarray(self.channels, dtype=int))
        return {
            "kind": "effort", "rows": len(channels), "knots": np.arange(T), "channels": channels,
            "limit": _f(np.broadcast_to(self.limit, channels.shape)), "eps": float(self.smoothing),
        }


def _softplus_hinge(y: np.ndarray, lower, upper, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """The softplus hinge ``eps (softplus((y - upper) / eps) - softplus((lower - y) / eps))`` of y
    outside [lower, upper] (``BoxPenalty``) and its slope dr/dy, both shaped as y."""
    above, below = (y - upper) / eps, (lower - y) / eps
    return eps * (np.logaddexp(0.0, above) - np.logaddexp(0.0, below)), _sigmoid(above) + _sigmoid(below)


def _sigmoid(z: np.ndarray) -> np.ndarray:
    """1 / (1 + exp(-z)), the derivative of softplus, without overflow."""
    return 0.5 * (1.0 + np.tanh(0.5 * z))


@dataclass(frozen=True, eq=False)
class ComOverSupport(Term):
    """Hinge keeping the whole-body CoM's x inside the foot support [lower, upper] [m] at some knots.

    ``q_slice`` picks the agent's joint positions from the state; ``model`` is the agent's own model
    (its data comes from the trajectory's workspace, ``Kinematics.data_for``).
    """

    model: object
    q_slice: slice
    lower: float
    upper: float
    knots: object = -1
    running: bool = False

    def residual(self, kin, X, U, derivatives):
        T = U.shape[0]
        k = np.atleast_1d(_knots(self.knots, T) % (T + 1))
        data = kin.data_for(self.model)
        r = np.zeros((len(k), 1))
        Jx = np.zeros((len(k), 1, X.shape[1])) if derivatives else None
        for i, t in enumerate(k):
            com, Jc = center_of_mass(self.model, data, X[t, self.q_slice])
            r[i, 0] = com[0] - np.clip(com[0], self.lower, self.upper)
            if derivatives and r[i, 0] != 0.0:
                Jx[i, 0, self.q_slice] = Jc[0]
        return Residual(k, r, Jx, None)

    def compiled_spec(self, T, nx, nu):
        start, stop, step = self.q_slice.indices(nx)
        if step != 1 or stop - start != self.model.nv:
            return None
        return {
            "kind": "com", "rows": 1, "knots": np.atleast_1d(_knots(self.knots, T) % (T + 1)), "model": self.model,
            "q_start": start, "lower": _f([self.lower]), "upper": _f([self.upper]),
        }


@dataclass(frozen=True, eq=False)
class Imitation(Term):
    """The imitation term of eq. (9), ``||p - p_d||^2`` with p the joint angles ``q_index`` of the
    state at knots 1..T and ``q_desired`` (T+1, n) [rad]; its weight is the paper's lambda."""

    q_desired: np.ndarray
    q_index: np.ndarray

    def residual(self, kin, X, U, derivatives):
        k = _running_knots(U)
        r = X[k][:, self.q_index] - self.q_desired[k]
        if not derivatives:
            return Residual(k, r)
        S = np.zeros((len(self.q_index), X.shape[1]))
        S[np.arange(len(self.q_index)), self.q_index] = 1.0
        return Residual(k, r, np.broadcast_to(S, (len(k),) + S.shape), None)

    def compiled_spec(self, T, nx, nu):  # a state target at knots 1..T
        n = len(self.q_index)
        S = np.zeros((n, nx))
        S[np.arange(n), self.q_index] = 1.0
        return {"kind": "state", "rows": n, "knots": np.arange(1, T + 1), "S": S, "target": _f(self.q_desired[1 : T + 1])}


class FrameTerm(Term):
    """A running term on one frame's world (x, z) at knots 1..T: ``frame_residual`` gives the residual
    (T, m) and its Jacobian in q (T, m, nv) from the frame's positions P (T, 3) and Jacobians J (T, 6, nv)
    at those knots; the Jacobian in v (``velocity_jacobian``) where the residual reads v."""

    frame: int

    @property
    def frames(self) -> tuple[int, ...]:
        return (self.frame,)

    def residual(self, kin, X, U, derivatives):
        k = _running_knots(U)
        nv = X.shape[1] // 2
        r, Jq, Jv = self.frame_residual(kin, k, X[k, nv:], derivatives)
        if not derivatives:
            return Residual(k, r)
        Jx = np.zeros(r.shape + (X.shape[1],))
        Jx[:, :, :nv] = Jq
        if Jv is not None:
            Jx[:, :, nv:] = Jv
        return Residual(k, r, Jx, None)

    def frame_residual(self, kin, k, V, derivatives):
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class FrameTracking(FrameTerm):
    """``p_frame(q_t) - target_t`` [m]: ``target`` (T+1, 2), or ``other_frame``, another frame of the
    same plant to track (the target then ignored)."""

    frame: int
    target: np.ndarray | None = None
    other_frame: int | None = None

    @property
    def frames(self) -> tuple[int, ...]:
        return (self.frame,) if self.other_frame is None else (self.frame, self.other_frame)

    def frame_residual(self, kin, k, V, derivatives):
        P, J = kin.P[self.frame], kin.J[self.frame]
        if self.other_frame is None:
            r = P[k][:, PLANAR] - self.target[k]
        else:
            P2, J2 = kin.P[self.other_frame], kin.J[self.other_frame]
            r = (P[k] - P2[k])[:, PLANAR]
            J = J - J2
        return r, (J[k][:, PLANAR] if derivatives else None), None

    def compiled_spec(self, T, nx, nu):
        other = -1 if self.other_frame is None else int(self.other_frame)
        target = np.zeros((T + 1, 2)) if self.target is None else _f(self.target)
        return {"kind": "frame_track", "rows": 2, "knots": np.arange(1, T + 1), "frame": int(self.frame), "other": other,
                "target": target}


@dataclass(frozen=True, eq=False)
class FrameInAnnulus(FrameTerm):
    """Hinge keeping a frame's distance d to a world point ``centre`` (x, z) within [inner, outer] [m]:
    ``d - clip(d, inner, outer)``."""

    frame: int
    centre: np.ndarray
    inner: float
    outer: float

    def frame_residual(self, kin, k, V, derivatives):
        P, J = kin.P[self.frame], kin.J[self.frame]
        d = P[k][:, PLANAR] - self.centre
        dist = np.hypot(d[:, 0], d[:, 1])
        r = (dist - np.clip(dist, self.inner, self.outer))[:, None]
        if not derivatives:
            return r, None, None
        Jq = np.zeros(r.shape + (J.shape[-1],))
        active = r[:, 0] != 0.0
        unit = d[active] / dist[active, None]
        Jq[active, 0] = np.einsum("kc,kcj->kj", unit, J[k][active][:, PLANAR])
        return r, Jq, None

    def compiled_spec(self, T, nx, nu):
        return {
            "kind": "annulus", "rows": 1, "knots": np.arange(1, T + 1), "frame": int(self.frame),
            "centre": _f(self.centre), "lower": _f([self.inner]), "upper": _f([self.outer]),
        }


@dataclass(frozen=True, eq=False)
class FrameInBox(FrameTerm):
    """Hinge keeping a frame's world (x, z) inside [lower, upper] (2,) [m]."""

    frame: int
    lower: np.ndarray
    upper: np.ndarray

    def frame_residual(self, kin, k, V, derivatives):
        P, J = kin.P[self.frame], kin.J[self.frame]
        p = P[k][:, PLANAR]
        r = p - np.clip(p, self.lower, self.upper)
        return r, ((r != 0.0)[:, :, None] * J[k][:, PLANAR] if derivatives else None), None

    def compiled_spec(self, T, nx, nu):
        return {
            "kind": "frame_box", "rows": 2, "knots": np.arange(1, T + 1), "frame": int(self.frame),
            "lower": _f(np.broadcast_to(self.lower, (2,))), "upper": _f(np.broadcast_to(self.upper, (2,))),
        }


@dataclass(frozen=True, eq=False)
class FrameSpeed(FrameTerm):
    """The frame's world (x, z) velocity ``J(q) v`` [m/s]."""

    frame: int

    def frame_residual(self, kin, k, V, derivatives):
        J = kin.J[self.frame][k]
        r = np.einsum("kcj,kj->kc", J[:, PLANAR], V)
        if not derivatives:
            return r, None, None
        return r, point_velocity_derivative(J, V)[:, PLANAR], J[:, PLANAR]

    def compiled_spec(self, T, nx, nu):
        return {"kind": "frame_speed", "rows": 2, "knots": np.arange(1, T + 1), "frame": int(self.frame)}


def _f(a) -> np.ndarray:
    """A float64, C-ordered copy (what the compiled core's specs hold)."""
    return np.array(a, dtype=float, order="C")


@dataclass(frozen=True, eq=False)
class ChainForce(Term):
    """``F_t - reference_t`` [N] on all steps 0..T-1: the force the closed chain applies on the human's
    hand at each step (``contact.ChainPlant.force``; world x, z) beside a reference (T, 2), with its
    Jacobians in x and u (``ChainPlant.force_derivatives``: Pinocchio's constraint-force derivatives).
    ``plant``: the problem's ``contact.ChainPlant``. Its compiled twin reads the force from the core's
    chain of that plant (``backend.compiled.CompiledChainProblem``)."""

    plant: object
    reference: np.ndarray

    def compiled_spec(self, T, nx, nu):  # the backend adds the chain ("chain") the force is read from
        return {"kind": "chain_force", "rows": 2, "knots": np.arange(T), "target": _f(np.broadcast_to(self.reference, (T, 2))), "plant": self.plant}

    def residual(self, kin, X, U, derivatives):
        T = U.shape[0]
        data = self.plant.create_data()
        if not derivatives:
            return Residual(np.arange(T), self.plant.force(data, X[:T], U) - self.reference)
        F, F_x, F_u = self.plant.force_derivatives(data, X[:T], U)
        return Residual(np.arange(T), F - self.reference, F_x, F_u)
