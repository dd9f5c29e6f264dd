"""A problem's cost: named residual terms, each with its weight (Crocoddyl's ``addCost(name, cost,
weight)``), summed as least squares so that Gauss-Newton applies.

A term computes an unweighted residual ``r`` and its Jacobians; the ``Cost`` applies the weight
where the term is summed::

    c = sum_terms ||s_term r_term||^2,     s = sqrt(weight dt)  (a running term: a time integral)
                                           s = sqrt(weight)     (a term at some knots)

``weight`` is a number, or one per residual row (m,) (Crocoddyl's weighted activation). Terms follow
Crocoddyl's names: ``calc`` gives the residuals, ``calcDiff`` the residuals and their Jacobians.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .kinematics import Kinematics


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


class Term:
    """A cost term, unweighted: ``residual(kin, X, U, derivatives) -> Residual``.

    X (T+1, nx) states, U (T, nu) controls, ``kin`` the trajectory's ``Kinematics`` (its ``frames``
    computed). ``running``: a time integral (its weight is scaled by dt). Subclasses set ``frames``
    (the frame ids they read from ``kin``) and ``running``.
    """

    frames: tuple[int, ...] = ()
    running: bool = True

    def residual(self, kin: Kinematics | None, X: np.ndarray, U: np.ndarray, derivatives: bool) -> Residual:
        raise NotImplementedError

    def compiled_spec(self, T: int, nx: int, nu: int) -> dict | None:
        """The term's twin in the compiled core (``pinsts.core``; its kind and parameters, a dict), or
        None: the term then runs on the Python path. A subclass has a twin only if it defines this
        method itself (one inherited is ignored: the subclass may compute something else)."""
        return None

    def calc(self, kin, X, U) -> Residual:
        """The residuals only."""
        return self.residual(kin, X, U, False)

    def calcDiff(self, kin, X, U) -> Residual:  # noqa: N802 (Crocoddyl's name)
        """The residuals and their Jacobians."""
        return self.residual(kin, X, U, True)


@dataclass(frozen=True, eq=False)
class Cost:
    """Named, weighted terms summed as least squares (module docstring).

    Attributes
    ----------
    items : ((name, term, weight), ...) in summing order; names unique
    dt : float, the step [s] that scales the running terms' weights
    """

    items: tuple[tuple[str, Term, object], ...]
    dt: float

    def __post_init__(self):
        names = [name for name, _, _ in self.items]
        if len(set(names)) != len(names):
            raise ValueError(f"cost term names must be unique, got {names}")

    @cached_property
    def scales(self) -> tuple:
        """Each term's s: sqrt(weight dt) for a running term, sqrt(weight) otherwise."""
        return tuple(
            np.sqrt(weight * self.dt) if term.running else np.sqrt(weight) for _, term, weight in self.items
        )

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _, _ in self.items)

    @property
    def terms(self) -> tuple[Term, ...]:
        return tuple(term for _, term, _ in self.items)

    @property
    def frames(self) -> tuple[int, ...]:
        """Every frame a term reads from the kinematics."""
        return tuple(dict.fromkeys(f for term in self.terms for f in term.frames))

    def residuals(self, kin, X, U, derivatives: bool = False) -> list[Residual]:
        """Each term's weighted residual (and Jacobians), in summing order."""
        out = []
        for (_, term, _), s in zip(self.items, self.scales):
            res = term.residual(kin, X, U, derivatives)
            Jx = None if res.Jx is None else _scale_rows(s, res.Jx)
            Ju = None if res.Ju is None else _scale_rows(s, res.Ju)
            out.append(Residual(res.knots, s * res.r, Jx, Ju))
        return out

    def __getstate__(self) -> dict:
        """Pickled without the compiled specs it keeps (``compiled_specs``): they are remade on use."""
        return {k: v for k, v in self.__dict__.items() if k != "_kept_specs"}

    def compiled_specs(self, T: int, nx: int, nu: int) -> list[dict] | None:
        """Each term's ``compiled_spec`` with its weight's scale per row (``scale``, (m,)), in summing
        order; None if a term has no twin in the compiled core (the cost then runs on the Python path).
        Made once per (T, nx, nu) and kept (the cost and its terms are frozen)."""
        kept = self.__dict__.setdefault("_kept_specs", {})
        if (T, nx, nu) not in kept:
            kept[T, nx, nu] = self._compiled_specs(T, nx, nu)
        return kept[T, nx, nu]

    def _compiled_specs(self, T: int, nx: int, nu: int) -> list[dict] | None:
        specs = []
        for (_, term, _), s in zip(self.items, self.scales):
            spec = term.compiled_spec(T, nx, nu) if "compiled_spec" in type(term).__dict__ else None
            if spec is None:
                return None
            ints = {key: [int(i) for i in spec[key]] for key in ("knots", "channels") if key in spec}
            specs.append({**spec, **ints, "scale": np.broadcast_to(np.asarray(s, dtype=float), (spec["rows"],)).copy()})
        return specs

    def by_name(self, kin, X, U) -> dict[str, float]:
        """{name: that term's weighted cost} at (X, U)."""
        return {name: float(np.sum(res.r**2)) for name, res in zip(self.names, self.residuals(kin, X, U))}


def _scale_rows(s, J: np.ndarray) -> np.ndarray:
    """s J with s a number or one per residual row (m,), J (K, m, n)."""
    return s * J if np.ndim(s) == 0 else s[:, None] * J
