"""The paper's 1-nearest-neighbour predictor (Sections III-D, IV).

A predictor maps a situation to a demonstration, scikit-learn style: ``fit(situations, demos)``
returns ``self``, learned attributes end in ``_``, ``predict(situation)`` returns the demonstration.
``NearestNeighbour`` is the paper's 1-NN with its two distances:

- ``metric='log'`` (Experiment 1): Euclidean distance of ``log10 R``;
- ``metric='normalised'`` (Experiment 2): ``(log10 R, m, h)`` normalised by the demonstrations'
  mean and standard deviation, then Euclidean.

The predictors beyond it (``predictors``) are its subclasses. A predictor keeps no replay of its
demonstrations: the plans do (``neighbour.Neighbours``, ``plan.plan(..., neighbours=...)``).
"""

from __future__ import annotations

import numpy as np

from .demonstration import Demonstration, situation_vector
from .errors import PinstsError
from .situation import Situation


class NearestNeighbour:
    """The paper's 1-nearest-neighbour predictor (k = 1).

    Parameters
    ----------
    metric : 'log' (Experiment 1) or 'normalised' (Experiment 2)
    """

    def __init__(self, metric: str = "log"):
        if metric not in ("log", "normalised"):
            raise PinstsError(f"metric must be 'log' or 'normalised', got {metric!r}")
        self.metric = metric

    def _features(self, S: np.ndarray) -> np.ndarray:
        S = np.atleast_2d(S)
        logR = np.log10(S[:, 2:5])
        return logR if self.metric == "log" else np.hstack([logR, S[:, 0:2]])

    def fit(self, situations, demos) -> NearestNeighbour:
        """situations: sequence of Situation (or (N, 5) array); demos: matching Demonstrations."""
        S = np.array(
            [situation_vector(s) if isinstance(s, Situation) else s for s in situations], dtype=float
        )
        if len(S) == 0 or len(S) != len(demos):
            raise PinstsError("a predictor needs at least one demonstration, one per situation")
        F = self._features(S)
        self.mean_ = F.mean(axis=0) if self.metric == "normalised" else np.zeros(F.shape[1])
        std = F.std(axis=0) if self.metric == "normalised" else np.ones(F.shape[1])
        self.scale_ = np.where(std > 0, std, 1.0)
        self.features_ = (F - self.mean_) / self.scale_
        self.demos_ = list(demos)
        return self

    def distances(self, situation: Situation) -> np.ndarray:
        """(N,) distance of the situation to every demonstration."""
        f = (self._features(situation_vector(situation)) - self.mean_) / self.scale_
        return np.linalg.norm(self.features_ - f, axis=1)

    def predict_index(self, situation: Situation) -> int:
        return int(np.argmin(self.distances(situation)))

    def predict(self, situation: Situation) -> Demonstration:
        """The nearest demonstration."""
        return self.demos_[self.predict_index(situation)]

    def candidates(self, situation: Situation, k: int | None = None) -> list[Demonstration]:
        """The ``k`` nearest demonstrations, nearest first (all of them for ``k=None``)."""
        order = np.argsort(self.distances(situation), kind="stable")
        return [self.demos_[i] for i in order[:k]]
