"""Demonstrations and what they predict (paper Sections III-C, III-D, IV; SPEC section 5).

A demonstration is a solved standard problem (no imitation term): the situation ``(m, h, R)``, the CP
weights of both problems, and each agent's joint-angle trajectory projected on that agent's basis
(eq. 12: ``w_x = Psi^+ x_theta``; the basis is sampled at the T+1 knots of the states).

A predictor maps a situation to a demonstration, scikit-learn style: ``fit(situations, demos)``
returns ``self``, learned attributes end in ``_``, ``predict(situation)`` returns the demonstration.
``NearestNeighbour`` is the paper's 1-NN with its two distances:

- ``metric='log'`` (Experiment 1): Euclidean distance of ``log10 R``;
- ``metric='normalised'`` (Experiment 2): ``(log10 R, m, h)`` normalised by the demonstrations'
  mean and standard deviation, then Euclidean.

A library file is one ``.npz`` (format ``pinsts-demos``, versioned) holding the demonstrations and,
in a JSON ``meta``, the settings and library versions it was made with.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import asdict, dataclass

import numpy as np

from .atomic import write_atomic
from .errors import PinstsError
from .tasks.human import Situation

FORMAT = "pinsts-demos"
VERSION = 1


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One solved situation.

    Attributes
    ----------
    situation : the subject and its disability weights
    human_w : (nw_H,) CP weights of the human assistance prediction
    robot_w : (nw_R,) CP weights of the robot controller
    human_qw : (n_basis_H * 5,) human joint angles projected on the human basis (eq. 12)
    robot_qw : (n_basis_R * 5,) robot joint angles projected on the robot basis (eq. 12)
    """

    situation: Situation
    human_w: np.ndarray
    robot_w: np.ndarray
    human_qw: np.ndarray
    robot_qw: np.ndarray


def situation_vector(s: Situation) -> np.ndarray:
    """(5,) [mass, height, R_ankle, R_knee, R_hip]."""
    return np.array([s.mass, s.height, *s.weights])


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


@dataclass(frozen=True, eq=False)
class Library:
    """Demonstrations with the settings they were made with (``meta``: JSON-able dict)."""

    demos: tuple[Demonstration, ...]
    meta: dict

    @property
    def metric(self) -> str:
        return self.meta.get("metric", "log")

    def predictor(self) -> NearestNeighbour:
        return NearestNeighbour(self.metric).fit([d.situation for d in self.demos], self.demos)


DATA = os.path.join(os.path.dirname(__file__), "data")
SHIPPED = {1: os.path.join(DATA, "demos_exp1.npz"), 2: os.path.join(DATA, "demos_exp2.npz")}


def default_library(situation: Situation) -> str:
    """The shipped library that matches a situation: Experiment 1's for the 80 kg, 1.8 m reference
    subject, Experiment 2's otherwise."""
    reference = abs(situation.mass - 80.0) < 1e-9 and abs(situation.height - 1.8) < 1e-9
    return SHIPPED[1 if reference else 2]


def settings_signature(human_task, robot_task, settings) -> dict:
    """The settings a library must share with a problem to be usable for it."""
    return {"human_task": asdict(human_task), "robot_task": asdict(robot_task), "solver": asdict(settings)}


def save_library(path, library: Library) -> str:
    """Write a library atomically. Returns the path."""
    d = library.demos
    arrays = {
        "situations": np.array([situation_vector(x.situation) for x in d]),
        "human_w": np.array([x.human_w for x in d]),
        "robot_w": np.array([x.robot_w for x in d]),
        "human_qw": np.array([x.human_qw for x in d]),
        "robot_qw": np.array([x.robot_qw for x in d]),
        "meta": np.array(json.dumps({"format": FORMAT, "version": VERSION, **library.meta})),
    }
    return write_atomic(path, lambda tmp: np.savez_compressed(tmp, **arrays), suffix=".npz")


def load_library(path, expect: dict | None = None) -> Library:
    """Read a library; ``expect`` (from ``settings_signature``) must match the stored settings.

    Raises PinstsError with a one-line reason for a missing, corrupted, foreign or mismatched file.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise PinstsError(f"no such demonstration library: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads(str(data.pop("meta")))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as e:
        raise PinstsError(f"{path} is not a readable demonstration library ({type(e).__name__})") from None
    if meta.get("format") != FORMAT:
        raise PinstsError(f"{path} is not a pinsts demonstration library")
    if meta.get("version") != VERSION:
        raise PinstsError(f"{path} has library version {meta.get('version')}; this pinsts reads {VERSION}")
    names = ("situations", "human_w", "robot_w", "human_qw", "robot_qw")
    if any(k not in data for k in names):
        raise PinstsError(f"{path} is incomplete: missing {[k for k in names if k not in data]}")
    n = len(data["situations"])
    if n == 0 or any(len(data[k]) != n for k in names) or data["situations"].shape[1:] != (5,):
        raise PinstsError(f"{path} is corrupted: its arrays disagree in size")
    if not all(np.all(np.isfinite(data[k])) for k in names):
        raise PinstsError(f"{path} is corrupted: it holds NaN or infinite values")
    if expect is not None:
        for key, value in expect.items():
            if meta.get(key) != json.loads(json.dumps(value)):
                raise PinstsError(
                    f"{path} was made with other {key.replace('_', ' ')} settings than this problem's; "
                    "rebuild it with `pinsts demos`"
                )
    try:
        demos = tuple(
            Demonstration(
                situation=Situation(float(s[0]), float(s[1]), tuple(float(r) for r in s[2:])),
                human_w=data["human_w"][i],
                robot_w=data["robot_w"][i],
                human_qw=data["human_qw"][i],
                robot_qw=data["robot_qw"][i],
            )
            for i, s in enumerate(data["situations"])
        )
    except PinstsError as e:
        raise PinstsError(f"{path} is corrupted: {e}") from None
    return Library(demos, meta)
