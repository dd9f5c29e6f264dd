"""Predictors beyond the paper's 1-NN (its discussion: "other regressors"), scikit-learn style like
``nearest.NearestNeighbour``: ``fit(situations, demos)`` returns ``self``, learned attributes end in
``_``, ``predict(situation)`` returns a ``Demonstration``.

The situation's features are those of ``NearestNeighbour`` (``metric``: 'log' or 'normalised'). A
prediction that is not one of the library's demonstrations is a demonstration *of the queried
situation* (its mass, height and R): its CP weights are then a warm start for that body as they are
(``tasks.human.same_body``: no retargeting), and its projected joint angles the imitation target.
Its ``cost`` (c_d, which scales the human imitation weight, ``plan.Method``) is predicted too, from the
demonstrations' own c_d (their replays, ``Neighbour.cost``, or given to ``fit``): the replay of a
predicted demonstration's weights is not a solved motion (measured: 1,000 times the neighbours' c_d on
an Experiment 2 test, which made the imitation term overwhelm the emulation cost).

- ``NearestNeighbour`` with ``plan.Method.candidates = k > 1``: the best of the k nearest by one
  rollout each (``plan.choose_neighbour``; the predictor offers ``candidates``);
- ``BlendedNeighbours``: the inverse-distance weighted mean of the k nearest demonstrations' arrays;
- ``KernelRidge``: kernel ridge regression (Gaussian kernel) of every array (CP weights of both
  problems, projected joint angles of both agents) on the features, fitted on at most ``centres``
  demonstrations as the kernel's centres (subset of regressors: exact for smaller libraries); its
  ``candidates(situation, k)`` is the regression followed by the k-1 nearest demonstrations, so that
  ``Method.candidates = k`` picks the best of them by one rollout each.

``PREDICTORS`` names a factory for each, ``make(name, library)`` fits one on a library.
"""

from __future__ import annotations

import numpy as np

from .demonstration import DEMO_ARRAYS, Demonstration, situation_vector
from .errors import PinstsError
from .library import Library
from .nearest import NearestNeighbour
from .neighbour import Neighbour
from .scene import Scene
from .situation import Situation
from .tasks.human import HumanTask


def _stack(demos) -> tuple[np.ndarray, list[int]]:
    """(N, D) every demonstration's arrays side by side, and where each array ends in a row."""
    rows = [np.concatenate([getattr(d, k) for k in DEMO_ARRAYS]) for d in demos]
    ends = list(np.cumsum([getattr(demos[0], k).size for k in DEMO_ARRAYS]))
    return np.array(rows, dtype=float), ends


def _demonstration(situation: Situation, row: np.ndarray, ends: list[int], cost: float) -> Demonstration:
    """A demonstration of ``situation`` whose arrays are the pieces of ``row`` (``_stack``), of c_d ``cost``."""
    return Demonstration(situation, *np.split(np.asarray(row, dtype=float), ends[:-1]), cost=float(cost))


def demonstration_costs(
    demos, costs=None, task: HumanTask = HumanTask(), scene: Scene = Scene()
) -> np.ndarray:
    """(N,) c_d of each demonstration: ``costs`` checked, or each one's replay on ``task`` and ``scene``
    (``Neighbour.cost``: one problem and one rollout each, about 10 ms)."""
    if costs is None:
        costs = [Neighbour(d, task, scene).cost for d in demos]
    costs = np.asarray(costs, dtype=float)
    if costs.shape != (len(demos),) or not np.all(np.isfinite(costs)) or np.any(costs <= 0):
        raise PinstsError("demonstration costs must be one positive finite number per demonstration")
    return costs


class BlendedNeighbours(NearestNeighbour):
    """The ``k`` nearest demonstrations blended, each weighted by 1 / distance**``power`` (Shepard's
    interpolation on the features of ``metric``); a query at distance 0 of a demonstration returns it.

    Parameters
    ----------
    metric : 'log' or 'normalised' (``NearestNeighbour``)
    k : how many neighbours are blended (at least 1; 1 is the 1-NN)
    power : exponent of the inverse distance (0: the plain mean of the k)
    """

    def __init__(self, metric: str = "normalised", k: int = 5, power: float = 1.0):
        super().__init__(metric)
        if not isinstance(k, int) or k < 1:
            raise PinstsError(f"k must be a whole number of at least 1, got {k!r}")
        if not np.isfinite(power) or power < 0:
            raise PinstsError(f"power must be finite and non-negative, got {power!r}")
        self.k, self.power = k, power

    def fit(self, situations, demos, costs=None) -> BlendedNeighbours:
        """``costs``: (N,) the demonstrations' c_d, None to replay them (``demonstration_costs``)."""
        super().fit(situations, demos)
        self.arrays_, self.ends_ = _stack(self.demos_)
        self.log_costs_ = np.log(demonstration_costs(self.demos_, costs))
        return self

    def blend(self, situation: Situation) -> tuple[np.ndarray, np.ndarray]:
        """(indices (k,), weights (k,) summing to 1) of the blended demonstrations, nearest first."""
        d = self.distances(situation)
        order = np.argsort(d, kind="stable")[: self.k]
        if d[order[0]] == 0.0:
            return order[:1], np.ones(1)
        a = d[order] ** -self.power
        return order, a / a.sum()

    def predict(self, situation: Situation) -> Demonstration:
        """The blend of the k nearest, a demonstration of ``situation`` (or the demonstration at it)."""
        order, a = self.blend(situation)
        if len(order) == 1:
            return self.demos_[order[0]]
        return _demonstration(
            situation, a @ self.arrays_[order], self.ends_, np.exp(a @ self.log_costs_[order])
        )

    def candidates(self, situation: Situation, k: int | None = None) -> list[Demonstration]:
        """The one blend, whatever ``k`` (``plan.Method.candidates`` has no choice to make)."""
        return [self.predict(situation)]


class KernelRidge(NearestNeighbour):
    """Kernel ridge regression of the demonstrations' arrays (and log c_d) on the situation's features.

    ``y(f) = mean + sum_j a_j exp(-|f - c_j|^2 / (2 length^2))`` over the centres ``c_j`` (the first
    ``centres`` demonstrations), ``a`` minimising ``|K a - (Y - mean)|^2 + alpha a' K_cc a`` (the
    subset-of-regressors form; with every demonstration a centre it is the usual kernel ridge
    regression, ``a = (K + alpha I)^-1 (Y - mean)``).

    Parameters
    ----------
    metric : 'log' or 'normalised' (``NearestNeighbour``: the features and their scaling)
    length : the kernel's length scale, in feature units (normalised: standard deviations)
    alpha : the ridge, relative to the kernel's unit diagonal
    centres : the most demonstrations used as centres (the fit costs N centres^2, the query centres)
    """

    def __init__(
        self, metric: str = "normalised", length: float = 1.0, alpha: float = 1e-3, centres: int = 1000
    ):
        super().__init__(metric)
        if not (np.isfinite(length) and length > 0 and np.isfinite(alpha) and alpha > 0):
            raise PinstsError(f"length and alpha must be positive and finite, got {length!r}, {alpha!r}")
        if not isinstance(centres, int) or centres < 1:
            raise PinstsError(f"centres must be a whole number of at least 1, got {centres!r}")
        self.length, self.alpha, self.centres = length, alpha, centres

    def _kernel(self, F: np.ndarray) -> np.ndarray:
        """(n, m) kernel between the features F (n, nf) and the centres."""
        sq = ((F[:, None, :] - self.centres_[None, :, :]) ** 2).sum(axis=2)
        return np.exp(-0.5 * sq / self.length**2)

    def fit(self, situations, demos, costs=None) -> KernelRidge:
        """``costs``: (N,) the demonstrations' c_d, None to replay them (``demonstration_costs``)."""
        super().fit(situations, demos)
        Y, self.ends_ = _stack(self.demos_)
        Y = np.hstack(
            [Y, np.log(demonstration_costs(self.demos_, costs))[:, None]]
        )  # log c_d, the last column
        self.mean_y_ = Y.mean(axis=0)
        self.centres_ = self.features_[: self.centres]
        K = self._kernel(self.features_)  # (N, m)
        m = len(self.centres_)
        if m == len(K):  # every demonstration a centre: the usual normal equations
            self.coef_ = np.linalg.solve(K + self.alpha * np.eye(m), Y - self.mean_y_)
        else:
            Lc = np.linalg.cholesky(K[:m, :m] + 1e-10 * np.eye(m))
            A = np.vstack([K, np.sqrt(self.alpha) * Lc.T])
            rhs = np.vstack([Y - self.mean_y_, np.zeros((m, Y.shape[1]))])
            self.coef_ = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return self

    def regress(self, situation: Situation) -> np.ndarray:
        """(D + 1,) the regressed arrays of ``situation``, side by side (``DEMO_ARRAYS``), then log c_d."""
        f = (self._features(situation_vector(situation)) - self.mean_) / self.scale_
        return self.mean_y_ + self._kernel(f)[0] @ self.coef_

    def predict(self, situation: Situation) -> Demonstration:
        """The regression, a demonstration of ``situation``."""
        y = self.regress(situation)
        return _demonstration(situation, y[:-1], self.ends_, np.exp(y[-1]))

    def candidates(self, situation: Situation, k: int | None = None) -> list[Demonstration]:
        """The regression, then the ``k - 1`` nearest demonstrations (all of them for ``k=None``)."""
        nearest = super().candidates(situation, None if k is None else k - 1)
        return [self.predict(situation), *nearest]


PREDICTORS = {
    "1nn": lambda metric: NearestNeighbour(metric),
    "blend": lambda metric: BlendedNeighbours(metric),
    "krr": lambda metric: KernelRidge(metric),
}


def make(name: str, library: Library):
    """The predictor ``name`` (``PREDICTORS``) fitted on ``library`` with its metric."""
    if name not in PREDICTORS:
        raise PinstsError(f"unknown predictor {name!r}; choose one of {', '.join(PREDICTORS)}")
    return PREDICTORS[name](library.metric).fit([d.situation for d in library.demos], library.demos)
