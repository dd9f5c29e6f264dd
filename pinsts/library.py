"""Library files (paper Section IV; docs/file-formats.md): demonstrations with the settings they were
made with.

A library file is one ``.npz`` (format ``pinsts-demos``, versioned) holding the demonstrations and,
in a JSON ``meta``, the settings and library versions it was made with. ``Library.predictor()`` is
the paper's 1-NN (``nearest``) on its demonstrations with its metric.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass

import numpy as np

from .atomic import write_atomic
from .checks import check_array, check_fields, check_format, first_difference, is_int, read_npz
from .demonstration import DEMO_ARRAYS, REFINED_ARRAYS, Demonstration, situation_vector
from .errors import PinstsError
from .nearest import NearestNeighbour
from .robots import DEFAULT_ROBOT
from .scene import Scene
from .situation import Situation

FORMAT = "pinsts-demos"
VERSION = 2  # 2: the refined human solutions (``human_u``) where ``meta["refine"]`` says so; 1 reads too


@dataclass(frozen=True, eq=False)
class Library:
    """Demonstrations with the settings they were made with (``meta``: JSON-able dict)."""

    demos: tuple[Demonstration, ...]
    meta: dict

    @property
    def metric(self) -> str:
        return self.meta.get("metric", "log")

    @property
    def refined(self) -> bool:
        """Whether its demonstrations hold their refined human solutions (``Demonstration.human_u``)."""
        return self.meta.get("refine") is not None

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
    if robot.get("coupling") == "penalty":  # the paper's coupling: the libraries made before the contact one lack it
        del robot["coupling"]
    return {"scene": scene, "human_task": asdict(human_task), "robot_task": robot, "solver": asdict(settings)}


def save_library(path, library: Library) -> str:
    """Write a library atomically (its meta's ``count`` is the number of demonstrations). Returns the
    path. A meta that ``load_library`` would refuse is refused here, before anything is written."""
    d = library.demos
    meta = {**library.meta, "format": FORMAT, "version": VERSION, "count": len(d)}
    check_fields("the library to write", "meta", meta, META_TYPES)
    _check_refine(meta, "the library to write")
    names = DEMO_ARRAYS + (REFINED_ARRAYS if library.refined else ())
    if library.refined and any(x.human_u is None for x in d):
        raise PinstsError("the library to write says it is refined, but a demonstration has no refined solution")
    arrays = {
        "situations": np.array([situation_vector(x.situation) for x in d]),
        **{name: np.array([getattr(x, name) for x in d]) for name in names},
        "meta": np.array(json.dumps(meta)),
    }
    return write_atomic(path, lambda tmp: np.savez_compressed(tmp, **arrays), suffix=".npz")


CHANNELS = 7  # decision channels of both problems: five joint torques and the two force components


def library_shapes(meta: dict) -> dict:
    """The shape (None: the demonstration count) of every array of a library made with ``meta``'s task
    settings: the CP weights and the projected joint angles of its problems."""
    nh, nr = meta["human_task"]["n_basis"], meta["robot_task"]["n_basis"]
    shapes = {
        "situations": (None, 5),
        "human_w": (None, nh * CHANNELS),
        "robot_w": (None, nr * CHANNELS),
        "human_qw": (None, nh * 5),
        "robot_qw": (None, nr * 5),
    }
    if meta.get("refine") is not None:  # the refined solutions: full-rate controls of T steps (the scene's,
        shapes["human_u"] = (None, None, CHANNELS)  # which check_settings holds to the problem's)
    return shapes


def _check_refine(meta: dict, path) -> None:
    """``meta["refine"]`` (optional): None, or the refinement's settings (``refine.RefineSettings``)."""
    refine = meta.get("refine")
    if refine is not None and not isinstance(refine, dict):
        raise PinstsError(f"{path}: meta field refine must be null or the refinement's settings, got {refine!r:.60}")


def check_refined(library: Library, path: str = "the library") -> None:
    """A refinement that learns from ``library`` needs its refined solutions: a one-line refusal,
    naming what differs, for a library made without them."""
    if not library.refined:
        raise PinstsError(
            f"{path} holds no refined solutions (made without refinement, library format version "
            f"{library.meta.get('version', 1)}); rebuild it with `pinsts demos --refine`, or plan with --method std"
        )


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
    _check_refine(meta, path)
    library = Library((), meta)
    if expect is not None:  # first: a library of other settings has arrays of other shapes too
        check_settings(library, expect, path)
    shapes = library_shapes(meta)
    missing = [k for k in shapes if k not in data]
    if missing:
        raise PinstsError(f"{path} is incomplete: missing {', '.join(missing)}")
    for name, shape in shapes.items():
        check_array(path, name, data[name], (meta["count"], *shape[1:]))
    names = DEMO_ARRAYS + (REFINED_ARRAYS if library.refined else ())
    try:
        demos = tuple(
            Demonstration(
                situation=Situation(float(s[0]), float(s[1]), tuple(float(r) for r in s[2:])),
                **{name: data[name][i].astype(float) for name in names},
            )
            for i, s in enumerate(data["situations"])
        )
    except PinstsError as e:
        raise PinstsError(f"{path}: a situation is invalid: {e}") from None
    return Library(demos, meta)
