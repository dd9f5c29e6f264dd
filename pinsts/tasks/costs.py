"""Cost terms as residuals, ``c_term = sum ||r||^2`` (least squares, so Gauss-Newton applies).

Running terms are scaled by ``dt`` (a time integral); penalties for constraints are hinge-squared,
``r = sqrt(w) (y - clip(y, lower, upper))`` (Section II-B: constraints as heavily weighted costs).
Each term is a small callable object ``term(X, U, derivatives) -> Residual``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..dynamics import WORLD_ALIGNED, center_of_mass, frame_jacobian, frame_position, point_velocity_derivative
from ..ilqr import Residual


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
    """Hinge-squared penalty keeping ``S x_t`` inside [lower, upper] at knots 1..T, scaled by dt.

    Used for joint limits: S selects q.
    """

    name: str
    S: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    weight: float
    dt: float

    def __call__(self, X, U, derivatives):
        T = U.shape[0]
        k = np.arange(1, T + 1)
        y = X[k] @ self.S.T
        sw = np.sqrt(self.weight * self.dt)
        r = sw * (y - np.clip(y, self.lower, self.upper))
        if not derivatives:
            return Residual(k, r)
        active = (r != 0.0).astype(float)
        Jx = sw * active[:, :, None] * self.S[None]
        return Residual(k, r, Jx, None)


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
    """

    name: str
    plant: object
    frame: int
    weight: float
    dt: float
    target: np.ndarray | None = None
    other_frame: int | None = None

    def __post_init__(self):
        object.__setattr__(self, "_data", self.plant.create_data())

    def __call__(self, X, U, derivatives):
        T, nv = U.shape[0], self.plant.nv
        k = np.arange(1, T + 1)
        sw = np.sqrt(self.weight * self.dt)
        r = np.empty((T, 2))
        Jx = np.zeros((T, 2, self.plant.nx)) if derivatives else None
        for i, t in enumerate(k):
            q = X[t, :nv]
            p = frame_position(self.plant, self._data, q, self.frame)
            ref = self.target[t] if self.other_frame is None else frame_position(
                self.plant, self._data, q, self.other_frame
            )
            r[i] = sw * (p - ref)
            if derivatives:
                J = frame_jacobian(self.plant, self._data, q, self.frame)
                if self.other_frame is not None:
                    J = J - frame_jacobian(self.plant, self._data, q, self.other_frame)
                Jx[i, :, :nv] = sw * J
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
    plant: object
    frame: int
    centre: np.ndarray
    inner: float
    outer: float
    weight: float
    dt: float

    def __post_init__(self):
        object.__setattr__(self, "_data", self.plant.create_data())

    def __call__(self, X, U, derivatives):
        T, nv = U.shape[0], self.plant.nv
        k = np.arange(1, T + 1)
        sw = np.sqrt(self.weight * self.dt)
        r = np.zeros((T, 1))
        Jx = np.zeros((T, 1, self.plant.nx)) if derivatives else None
        for i, t in enumerate(k):
            q = X[t, :nv]
            d = frame_position(self.plant, self._data, q, self.frame) - self.centre
            dist = float(np.hypot(*d))
            if not self.inner <= dist <= self.outer:
                r[i, 0] = sw * (dist - np.clip(dist, self.inner, self.outer))
                if derivatives:
                    J = frame_jacobian(self.plant, self._data, q, self.frame)
                    Jx[i, 0, :nv] = sw * (d / dist) @ J
        return Residual(k, r, Jx, None)


@dataclass(frozen=True, eq=False)
class FrameInBox:
    """Hinge-squared penalty keeping a frame's world (x, z) inside [lower, upper] (2,) [m] at knots
    1..T, scaled by dt."""

    name: str
    plant: object
    frame: int
    lower: np.ndarray
    upper: np.ndarray
    weight: float
    dt: float

    def __post_init__(self):
        object.__setattr__(self, "_data", self.plant.create_data())

    def __call__(self, X, U, derivatives):
        T, nv = U.shape[0], self.plant.nv
        k = np.arange(1, T + 1)
        sw = np.sqrt(self.weight * self.dt)
        r = np.zeros((T, 2))
        Jx = np.zeros((T, 2, self.plant.nx)) if derivatives else None
        for i, t in enumerate(k):
            q = X[t, :nv]
            p = frame_position(self.plant, self._data, q, self.frame)
            r[i] = sw * (p - np.clip(p, self.lower, self.upper))
            if derivatives and np.any(r[i] != 0.0):
                J = frame_jacobian(self.plant, self._data, q, self.frame)
                Jx[i, :, :nv] = sw * (r[i] != 0.0)[:, None] * J
        return Residual(k, r, Jx, None)


@dataclass(frozen=True, eq=False)
class FrameSpeed:
    """``sqrt(weight dt) pdot`` at knots 1..T: the world (x, z) velocity ``J(q) v`` of a frame."""

    name: str
    plant: object
    frame: int
    weight: float
    dt: float

    def __post_init__(self):
        object.__setattr__(self, "_data", self.plant.create_data())

    def __call__(self, X, U, derivatives):
        T, nv = U.shape[0], self.plant.nv
        model, data = self.plant.model, self._data
        k = np.arange(1, T + 1)
        sw = np.sqrt(self.weight * self.dt)
        r = np.empty((T, 2))
        Jx = np.zeros((T, 2, self.plant.nx)) if derivatives else None
        for i, t in enumerate(k):
            q, v = X[t, :nv], X[t, nv:]
            J6 = pin.computeFrameJacobian(model, data, q, self.frame, WORLD_ALIGNED)
            r[i] = sw * (J6[[0, 2]] @ v)
            if derivatives:
                Jx[i, :, :nv] = sw * point_velocity_derivative(J6, v)[[0, 2]]
                Jx[i, :, nv:] = sw * J6[[0, 2]]
        return Residual(k, r, Jx, None)
