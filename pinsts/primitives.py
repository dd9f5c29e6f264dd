"""Control primitives (paper Section III-E): ``u = Psi w`` (eq. 10) and the projection of eq. (12).

A basis is a matrix ``Phi`` (T, n_basis) of basis functions sampled at the T control steps, time
normalised to [0, 1]. For ``nu`` channels the paper's ``Psi`` is ``kron(Phi, I_nu)`` (T nu, n_basis nu),
so that, with ``W = w.reshape(n_basis, nu)``, the controls are ``U = Phi @ W`` (T, nu). We keep that
ordering everywhere (weights basis-major, channels minor) and never build ``Psi`` densely in the solver.
"""

from __future__ import annotations

from math import comb

import numpy as np

from .errors import PinstsError


def rbf(T: int, n_basis: int, width: float = 0.6) -> np.ndarray:
    """Gaussian radial basis functions, centres evenly spread on [0, 1].

    ``width`` is the standard deviation as a fraction of the centre spacing. Returns Phi (T, n_basis).
    """
    t = np.linspace(0.0, 1.0, T)
    centres = np.linspace(0.0, 1.0, n_basis)
    sigma = width / max(n_basis - 1, 1)
    return np.exp(-0.5 * ((t[:, None] - centres[None, :]) / sigma) ** 2)


def bernstein(T: int, n_basis: int) -> np.ndarray:
    """Bernstein polynomials of degree ``n_basis - 1`` on [0, 1]. Returns Phi (T, n_basis)."""
    t = np.linspace(0.0, 1.0, T)[:, None]
    k = np.arange(n_basis)[None, :]
    n = n_basis - 1
    binom = np.array([comb(n, i) for i in range(n_basis)], dtype=float)[None, :]
    return binom * t**k * (1.0 - t) ** (n - k)


def fourier(T: int, n_basis: int) -> np.ndarray:
    """Fourier series: a constant, then cos/sin pairs of increasing frequency over one period [0, 1].

    Returns Phi (T, n_basis).
    """
    t = np.linspace(0.0, 1.0, T, endpoint=False)
    columns = [np.ones(T)]
    k = 1
    while len(columns) < n_basis:
        columns.append(np.cos(2.0 * np.pi * k * t))
        if len(columns) < n_basis:
            columns.append(np.sin(2.0 * np.pi * k * t))
        k += 1
    return np.stack(columns, axis=1)


BASES = {"rbf": rbf, "bernstein": bernstein, "fourier": fourier}


def basis(kind: str, T: int, n_basis: int) -> np.ndarray:
    """Phi (T, n_basis) of the basis named ``kind`` ('rbf', 'bernstein' or 'fourier')."""
    if kind not in BASES:
        raise PinstsError(f"unknown basis {kind!r}; choose one of {', '.join(BASES)}")
    if T < 1 or n_basis < 1:
        raise PinstsError(f"a basis needs T >= 1 and n_basis >= 1, got T={T}, n_basis={n_basis}")
    return BASES[kind](T, n_basis)


def psi(Phi: np.ndarray, nu: int) -> np.ndarray:
    """The paper's dense Psi = kron(Phi, I_nu) (T nu, n_basis nu), for ``u = Psi w`` (eq. 10)."""
    return np.kron(Phi, np.eye(nu))


def controls(Phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """U = Phi W (T, nu) for weights w (n_basis nu,), i.e. u = Psi w reshaped per step (eq. 10)."""
    return Phi @ w.reshape(Phi.shape[1], -1)


def project(Phi: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Weights of the least-squares fit ``Y ~ Phi W`` via the pseudo-inverse (eq. 12).

    Y (T, n) trajectories sampled like Phi; returns w (n_basis n,) in the same ordering as ``controls``.
    """
    W, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
    return W.reshape(-1)
