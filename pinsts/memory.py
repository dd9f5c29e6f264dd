"""Demonstrations and what they predict (paper Sections III-C, III-D, IV; docs/design.md).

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
from dataclasses import asdict, dataclass

import numpy as np

from .atomic import write_atomic
from .checks import check_array, check_fields, check_format, first_difference, is_int, read_npz
from .errors import PinstsError
from .robots import DEFAULT_ROBOT
from .scene import Scene
from .situation import Situation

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
    cost : c_d, the emulation cost of its human motion when known without a replay (a predicted
        demonstration: the predictor's estimate of the cost of a solved motion, ``pinsts.predictors``;
        not stored in library files); None: ``Neighbour.cost`` replays the weights
    """

    situation: Situation
    human_w: np.ndarray
    robot_w: np.ndarray
    human_qw: np.ndarray
    robot_qw: np.ndarray
    cost: float | None = None


DEMO_ARRAYS = ("human_w", "robot_w", "human_qw", "robot_qw")  # what a demonstration holds besides its situation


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

    def candidates(self, situation: Situation, k: int | None = None) -> list[Demonstration]:
        """The ``k`` nearest demonstrations, nearest first (all of them for ``k=None``)."""
        order = np.argsort(self.distances(situation), kind="stable")
        return [self.demos_[i] for i in order[:k]]

    def __getstate__(self) -> dict:
        """Pickled (e.g. to a Dask worker) without the neighbours it keeps: they are remade on use."""
        return {k: v for k, v in self.__dict__.items() if k != "_neighbours"}

    def neighbour(self, demo: Demonstration, task, scene):
        """``demo`` seen through the human ``task`` on ``scene`` (``neighbour.Neighbour``: its replay,
        c_d and its body's inertial torques, the same for every plan), kept by the predictor for its
        own demonstrations: a plan for a new situation does not replay the library again."""
        from .neighbour import Neighbour  # (it imports this module)

        if not any(demo is d for d in self.demos_):  # a prediction of the plan's own: not kept
            return Neighbour(demo, task, scene)
        kept = self.__dict__.setdefault("_neighbours", {})
        key = (id(demo), task, scene)
        if key not in kept:
            kept[key] = Neighbour(demo, task, scene)
        return kept[key]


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


def settings_signature(human_task, robot_task, settings, scene=None) -> dict:
    """The settings a library must share with a problem to be usable for it: the scene (``Scene()``
    for None), both tasks and the solver's."""
    scene = asdict(scene) if scene is not None else asdict(Scene())
    robot = asdict(robot_task)
    if scene["assistant"] == DEFAULT_ROBOT:  # the paper's robot: its problem reads neither (the
        del scene["assistant"]  # libraries made before the registry of robots lack both)
        del robot["weights"]["torque_limits"]
    return {"scene": scene, "human_task": asdict(human_task), "robot_task": robot, "solver": asdict(settings)}


def save_library(path, library: Library) -> str:
    """Write a library atomically (its meta's ``count`` is the number of demonstrations). Returns the
    path. A meta that ``load_library`` would refuse is refused here, before anything is written."""
    d = library.demos
    meta = {"format": FORMAT, "version": VERSION, **library.meta, "count": len(d)}
    check_fields("the library to write", "meta", meta, META_TYPES)
    arrays = {
        "situations": np.array([situation_vector(x.situation) for x in d]),
        **{name: np.array([getattr(x, name) for x in d]) for name in DEMO_ARRAYS},
        "meta": np.array(json.dumps(meta)),
    }
    return write_atomic(path, lambda tmp: np.savez_compressed(tmp, **arrays), suffix=".npz")


CHANNELS = 7  # decision channels of both problems: five joint torques and the two force components


def library_shapes(meta: dict) -> dict:
    """The shape (None: the demonstration count) of every array of a library made with ``meta``'s task
    settings: the CP weights and the projected joint angles of its problems."""
    nh, nr = meta["human_task"]["n_basis"], meta["robot_task"]["n_basis"]
    return {
        "situations": (None, 5),
        "human_w": (None, nh * CHANNELS),
        "robot_w": (None, nr * CHANNELS),
        "human_qw": (None, nh * 5),
        "robot_qw": (None, nr * 5),
    }


def _task_settings(value) -> bool:
    return isinstance(value, dict) and is_int(value.get("n_basis")) and value["n_basis"] >= 1


META_TYPES = {  # every meta field a library must hold, and what its value must be
    "experiment": lambda v: v is None or v in (1, 2),
    "seed": lambda v: v is None or (is_int(v) and v >= 0),
    "count": lambda v: is_int(v) and v >= 1,
    "failed_candidates": lambda v: is_int(v) and v >= 0,
    "metric": lambda v: v in ("log", "normalised"),
    "scene": (dict,),
    "human_task": _task_settings,
    "robot_task": _task_settings,
    "solver": (dict,),
    "versions": (dict,),
}


def check_settings(library: Library, expect: dict, path: str = "the library") -> None:
    """The one rule for libraries: made with the same task and solver settings as the problem it is
    used for (``expect`` from ``settings_signature``), else a one-line refusal naming the setting."""
    diff = first_difference({k: library.meta.get(k) for k in expect}, expect)
    if diff is not None:
        name, stored, wanted = diff
        raise PinstsError(
            f"{path} was made with {name} = {stored!r:.60}, this problem has {wanted!r:.60}; "
            "rebuild it with `pinsts demos` (or run without --library)"
        )


def load_library(path, expect: dict | None = None) -> Library:
    """Read and check a library in full: its meta's fields and types, every array's shape against the
    meta (count, bases) and the problems, finite values, valid situations; and ``expect`` (from
    ``settings_signature``) must match the stored settings (``check_settings``).

    Raises PinstsError with a one-line reason for a missing, corrupted, foreign or mismatched file.
    """
    path = os.fspath(path)
    data, meta = read_npz(path, "demonstration library")
    check_format(path, meta, FORMAT, VERSION, "demonstration library")
    check_fields(path, "meta", meta, META_TYPES)
    shapes = library_shapes(meta)
    missing = [k for k in shapes if k not in data]
    if missing:
        raise PinstsError(f"{path} is incomplete: missing {', '.join(missing)}")
    for name, shape in shapes.items():
        check_array(path, name, data[name], (meta["count"], *shape[1:]))
    library = Library((), meta)
    if expect is not None:
        check_settings(library, expect, path)
    try:
        demos = tuple(
            Demonstration(
                situation=Situation(float(s[0]), float(s[1]), tuple(float(r) for r in s[2:])),
                **{name: data[name][i].astype(float) for name in DEMO_ARRAYS},
            )
            for i, s in enumerate(data["situations"])
        )
    except PinstsError as e:
        raise PinstsError(f"{path}: a situation is invalid: {e}") from None
    return Library(demos, meta)
