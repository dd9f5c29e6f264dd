"""Cost terms as residuals, ``c_term = sum ||r||^2`` (least squares, so Gauss-Newton applies).

Running terms are scaled by ``dt`` (a time integral); penalties for constraints are hinge-squared,
``r = sqrt(w) (y - clip(y, lower, upper))`` (Section II-B: constraints as heavily weighted costs).
Each term is a small callable object ``term(X, U, derivatives) -> Residual``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..dynamics import PLANAR_ROWS as PLANAR
from ..dynamics import WORLD_ALIGNED, center_of_mass, point_velocity_derivative
from ..ilqr import Residual


class FrameKinematics:
    """World-aligned positions (K, 3) and Jacobians (K, 6, nv) of some frames at every knot of a
    trajectory, computed in one Pinocchio pass per knot and shared by the terms that read them.

    The last trajectory is remembered by identity (``X is last``): the solver never changes a state
    array after its rollout, so the terms of one evaluation reuse a single pass.
    """

    def __init__(self, plant, frames):
        self.plant, self.frames = plant, tuple(frames)
        self._data = plant.create_data()
        self._X = None
        self._out = None

    def __call__(self, X: np.ndarray) -> dict:
        """{frame: (P (T+1, 3), J (T+1, 6, nv))} for the states X (T+1, nx)."""
        if X is self._X:
            return self._out
        model, data, nv = self.plant.model, self._data, self.plant.nv
        K = X.shape[0]
        out = {f: (np.empty((K, 3)), np.empty((K, 6, nv))) for f in self.frames}
        for t in range(K):
            pin.computeJointJacobians(model, data, X[t, :nv])
            for f in self.frames:
                P, J = out[f]
                P[t] = pin.updateFramePlacement(model, data, f).translation
                J[t] = pin.getFrameJacobian(model, data, f, WORLD_ALIGNED)
        self._X, self._out = X, out
        return out


def _knots(knots, T: int) -> np.ndarray:
    return np.arange(T + 1)[knots] if isinstance(knots, slice) else np.asarray(knots, dtype=int)


@dataclass(frozen=True, eq=False)
class StateTarget:
    """``sqrt(weights) * (S x_t - target)`` at the given knots.

    S (m, nx) selects/combines state entries; weights (m,); target (m,) or (K, m).
    """

    name: str
    S: np.ndarray
    target: np.ndarray
    weights: np.ndarray
    knots: object = -1  # index, list of indices, or slice into 0..T

    def __call__(self, X, U, derivatives):
        T = U.shape[0]
        k = np.atleast_1d(_knots(self.knots, T) % (T + 1))
        sw = np.sqrt(self.weights)
        r = sw * (X[k] @ self.S.T - self.target)
        Jx = np.broadcast_to(sw[:, None] * self.S, (len(k),) + self.S.shape) if derivatives else None
        return Residual(k, r, Jx, None)


@dataclass(frozen=True, eq=False)
class ControlRegularisation:
    """``sqrt(weights * dt) * (u_t - reference_t)`` on all steps; weights (nu,), reference (T, nu) or None."""

    name: str
    weights: np.ndarray
    dt: float
    reference: np.ndarray | None = None

    def __call__(self, X, U, derivatives):
        T = U.shape[0]
        sw = np.sqrt(self.weights * self.dt)
        d = U if self.reference is None else U - self.reference
        r = sw * d
        Ju = np.broadcast_to(np.diag(sw), (T,) + (len(sw), len(sw))) if derivatives else None
        return Residual(np.arange(T), r, None, Ju)


@dataclass(frozen=True, eq=False)
class BoxPenalty:
    """Penalty keeping ``S x_t`` inside [lower, upper] at knots 1..T, scaled by dt.

    Used for joint limits: S selects q. With ``smoothing = 0`` the residual is the hinge
    ``sqrt(w dt) (y - clip(y, lower, upper))``; with ``smoothing = eps > 0`` [units of y] it is the
    softplus hinge ``sqrt(w dt) eps (softplus((y - upper) / eps) - softplus((lower - y) / eps))``, smooth
    everywhere (it tends to the hinge as eps -> 0, and inside the box decays like ``eps exp(-d / eps)``
    at a distance d from a bound). The hinge's kink breaks the Gauss-Newton model where a joint slides
    along its limit: the robot controller of a 60 kg, 1.6 m person (R = 1, 1e4, 1), its hip, knee and
    elbow on their limits, crawled 666 iterations with the hinge and took 58 with eps = 0.01 rad, to a
    2% lower cost.
    """

    name: str
    S: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    weight: float
    dt: float
    smoothing: float = 0.0

    def __call__(self, X, U, derivatives):
        T = U.shape[0]
        k = np.arange(1, T + 1)
        y = X[k] @ self.S.T
        sw = np.sqrt(self.weight * self.dt)
        if self.smoothing > 0:
            eps = self.smoothing
            above, below = (y - self.upper) / eps, (self.lower - y) / eps
            r = sw * (eps * (np.logaddexp(0.0, above) - np.logaddexp(0.0, below)))
            slope = _sigmoid(above) + _sigmoid(below)  # d(r / sw) / dy
        else:
            r = sw * (y - np.clip(y, self.lower, self.upper))
            slope = (r != 0.0).astype(float)
        if not derivatives:
            return Residual(k, r)
        Jx = sw * slope[:, :, None] * self.S[None]
        return Residual(k, r, Jx, None)


def _sigmoid(z: np.ndarray) -> np.ndarray:
    """1 / (1 + exp(-z)), the derivative of softplus, without overflow."""
    return 0.5 * (1.0 + np.tanh(0.5 * z))


@dataclass(frozen=True, eq=False)
class ComOverSupport:
    """Hinge-squared penalty keeping the whole-body CoM's x inside the foot support at some knots.

    ``q_slice`` picks the agent's joint positions from the state; ``model`` is the agent's own model.
    """

    name: str
    model: pin.Model
    q_slice: slice
    nx: int
    lower: float
    upper: float
    weight: float
    knots: object = -1

    def __post_init__(self):
        object.__setattr__(self, "_data", self.model.createData())

    def __call__(self, X, U, derivatives):
        T = U.shape[0]
        k = np.atleast_1d(_knots(self.knots, T) % (T + 1))
        sw = np.sqrt(self.weight)
        r = np.zeros((len(k), 1))
        Jx = np.zeros((len(k), 1, self.nx)) if derivatives else None
        for i, t in enumerate(k):
            com, Jc = center_of_mass(self.model, self._data, X[t, self.q_slice])
            r[i, 0] = sw * (com[0] - np.clip(com[0], self.lower, self.upper))
            if derivatives and r[i, 0] != 0.0:
                Jx[i, 0, self.q_slice] = sw * Jc[0]
        return Residual(k, r, Jx, None)


@dataclass(frozen=True, eq=False)
class FrameTracking:
    """``sqrt(weight dt) (p_frame(q_t) - target_t)`` at knots 1..T, p the world (x, z) of a frame.

    ``target`` (T+1, 2) [m], or ``other_frame``: track another frame of the same plant (targets ignored).
    ``kin`` computes the frames' kinematics (shared between terms).
    """

    name: str
    kin: FrameKinematics
    frame: int
    weight: float
    dt: float
    target: np.ndarray | None = None
    other_frame: int | None = None

    def __call__(self, X, U, derivatives):
        T, nv = U.shape[0], self.kin.plant.nv
        k = np.arange(1, T + 1)
        sw = np.sqrt(self.weight * self.dt)
        kin = self.kin(X)
        P, J = kin[self.frame]
        if self.other_frame is None:
            r = sw * (P[k][:, PLANAR] - self.target[k])
        else:
            P2, J2 = kin[self.other_frame]
            r = sw * (P[k] - P2[k])[:, PLANAR]
            J = J - J2
        Jx = None
        if derivatives:
            Jx = np.zeros((T, 2, self.kin.plant.nx))
            Jx[:, :, :nv] = sw * J[k][:, PLANAR]
        return Residual(k, r, Jx, None)


@dataclass(frozen=True, eq=False)
class Imitation:
    """The imitation term of eq. (9): ``lambda ||p - p_d||^2`` with p the joint angles at knots 1..T.

    q_desired (T+1, n) [rad] for the joints ``q_index`` of the state; ``lam`` the constant lambda,
    scaled by dt like the running costs.
    """

    name: str
    q_desired: np.ndarray
    q_index: np.ndarray
    lam: float
    dt: float
    nx: int

    def __call__(self, X, U, derivatives):
        T = U.shape[0]
        k = np.arange(1, T + 1)
        s = np.sqrt(self.lam * self.dt)
        r = s * (X[k][:, self.q_index] - self.q_desired[k])
        if not derivatives:
            return Residual(k, r)
        S = np.zeros((len(self.q_index), self.nx))
        S[np.arange(len(self.q_index)), self.q_index] = s
        return Residual(k, r, np.broadcast_to(S, (T,) + S.shape), None)


@dataclass(frozen=True, eq=False)
class FrameInAnnulus:
    """Hinge-squared penalty keeping a frame's distance to a world point ``centre`` (x, z) within
    [inner, outer] [m] at knots 1..T, scaled by dt: ``sqrt(w dt) (d - clip(d, inner, outer))``."""

    name: str
    kin: FrameKinematics
    frame: int
    centre: np.ndarray
    inner: float
    outer: float
    weight: float
    dt: float

    def __call__(self, X, U, derivatives):
        T, nv = U.shape[0], self.kin.plant.nv
        k = np.arange(1, T + 1)
        sw = np.sqrt(self.weight * self.dt)
        P, J = self.kin(X)[self.frame]
        d = P[k][:, PLANAR] - self.centre
        dist = np.hypot(d[:, 0], d[:, 1])
        r = (sw * (dist - np.clip(dist, self.inner, self.outer)))[:, None]
        if not derivatives:
            return Residual(k, r)
        Jx = np.zeros((T, 1, self.kin.plant.nx))
        active = r[:, 0] != 0.0
        unit = d[active] / dist[active, None]
        Jx[active, 0, :nv] = sw * np.einsum("kc,kcj->kj", unit, J[k][active][:, PLANAR])
        return Residual(k, r, Jx, None)


@dataclass(frozen=True, eq=False)
class FrameInBox:
    """Hinge-squared penalty keeping a frame's world (x, z) inside [lower, upper] (2,) [m] at knots
    1..T, scaled by dt."""

    name: str
    kin: FrameKinematics
    frame: int
    lower: np.ndarray
    upper: np.ndarray
    weight: float
    dt: float

    def __call__(self, X, U, derivatives):
        T, nv = U.shape[0], self.kin.plant.nv
        k = np.arange(1, T + 1)
        sw = np.sqrt(self.weight * self.dt)
        P, J = self.kin(X)[self.frame]
        p = P[k][:, PLANAR]
        r = sw * (p - np.clip(p, self.lower, self.upper))
        if not derivatives:
            return Residual(k, r)
        Jx = np.zeros((T, 2, self.kin.plant.nx))
        Jx[:, :, :nv] = sw * (r != 0.0)[:, :, None] * J[k][:, PLANAR]
        return Residual(k, r, Jx, None)


@dataclass(frozen=True, eq=False)
class FrameSpeed:
    """``sqrt(weight dt) pdot`` at knots 1..T: the world (x, z) velocity ``J(q) v`` of a frame."""

    name: str
    kin: FrameKinematics
    frame: int
    weight: float
    dt: float

    def __call__(self, X, U, derivatives):
        T, nv = U.shape[0], self.kin.plant.nv
        k = np.arange(1, T + 1)
        sw = np.sqrt(self.weight * self.dt)
        _, J = self.kin(X)[self.frame]
        V = X[k, nv:]
        r = sw * np.einsum("kcj,kj->kc", J[k][:, PLANAR], V)
        if not derivatives:
            return Residual(k, r)
        Jx = np.zeros((T, 2, self.kin.plant.nx))
        Jx[:, :, :nv] = sw * point_velocity_derivative(J[k], V)[:, PLANAR]
        Jx[:, :, nv:] = sw * J[k][:, PLANAR]
        return Residual(k, r, Jx, None)
