"""The solution file (SPEC section 6): one ``.npz`` holding both agents' motion and how it was made.

Fields (T control steps, T+1 knots)::

    time        (T+1,)    [s]
    human_q     (T+1, 5)  [rad]     human_v   (T+1, 5) [rad/s]    human_tau (T, 5) [N m]
    force       (T, 2)    [N]       planned force F* on the human's hand, world frame (x, z)
    robot_q     (T+1, 5)  [rad]     robot_v   (T+1, 5) [rad/s]    robot_tau (T, 5) [N m]
    robot_force (T, 2)    [N]       the robot problem's F' on the human's hand, world frame
    robot_base  (4, 4)              placement of the robot's root link in the world
    mass ()  [kg]   height () [m]   weights (3,)  R = (ankle, knee, hip)
    meta        ()  str             JSON: method, iterations, costs, dt, integrator, versions, ...

    executed_human_q, executed_human_v (T+1, 5), executed_human_tau (T, 5)
                the human as simulated in the robot problem, driven by robot_force

``human_q, human_v, human_tau`` and ``force`` are the human assistance prediction (eq. 7): re-simulating
the human from ``human_tau`` and ``force`` reproduces ``human_q, human_v``. ``robot_*`` and
``executed_human_*`` come from the robot controller (eq. 8): the robot driven by ``robot_tau`` and
``-robot_force`` at its end-effector, the human by ``executed_human_tau`` and ``robot_force`` at its hand.
The robot fields are optional (a human-only solution); ``save`` writes atomically.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field

import numpy as np

from .atomic import write_atomic
from .errors import PinstsError

FORMAT = "pinsts-solution"
VERSION = 1
HUMAN_FIELDS = ("time", "human_q", "human_v", "human_tau", "force", "mass", "height", "weights")
ROBOT_FIELDS = (
    "robot_q",
    "robot_v",
    "robot_tau",
    "robot_force",
    "robot_base",
    "executed_human_q",
    "executed_human_v",
    "executed_human_tau",
)


@dataclass(frozen=True, eq=False)
class Solution:
    """Arrays of a solution file (see the module docstring for names, shapes and units)."""

    time: np.ndarray
    human_q: np.ndarray
    human_v: np.ndarray
    human_tau: np.ndarray
    force: np.ndarray
    mass: float
    height: float
    weights: np.ndarray
    meta: dict = field(default_factory=dict)
    robot_q: np.ndarray | None = None
    robot_v: np.ndarray | None = None
    robot_tau: np.ndarray | None = None
    robot_force: np.ndarray | None = None
    robot_base: np.ndarray | None = None
    executed_human_q: np.ndarray | None = None
    executed_human_v: np.ndarray | None = None
    executed_human_tau: np.ndarray | None = None

    @property
    def T(self) -> int:
        return self.human_tau.shape[0]

    @property
    def has_robot(self) -> bool:
        return self.robot_q is not None


def _shape_errors(s: Solution) -> list[str]:
    T = s.human_tau.shape[0] if s.human_tau.ndim == 2 else -1
    want = {
        "time": (T + 1,),
        "human_q": (T + 1, 5),
        "human_v": (T + 1, 5),
        "human_tau": (T, 5),
        "force": (T, 2),
        "weights": (3,),
    }
    if s.has_robot:
        want.update(
            robot_q=(T + 1, 5),
            robot_v=(T + 1, 5),
            robot_tau=(T, 5),
            robot_force=(T, 2),
            robot_base=(4, 4),
            executed_human_q=(T + 1, 5),
            executed_human_v=(T + 1, 5),
            executed_human_tau=(T, 5),
        )
    errors = []
    for name, shape in want.items():
        value = getattr(s, name)
        if value is None or value.shape != shape:
            errors.append(f"{name} has shape {None if value is None else value.shape}, expected {shape}")
        elif not np.all(np.isfinite(value)):
            errors.append(f"{name} holds NaN or infinite values")
    return errors


def save(path: str | os.PathLike, s: Solution) -> str:
    """Write ``s`` to ``path`` atomically (temporary file, then rename). Returns the path."""
    errors = _shape_errors(s)
    if errors:
        raise PinstsError(f"refusing to write an invalid solution: {errors[0]}")
    arrays = {name: np.asarray(getattr(s, name)) for name in HUMAN_FIELDS}
    if s.has_robot:
        arrays.update({name: np.asarray(getattr(s, name)) for name in ROBOT_FIELDS})
    meta = {"format": FORMAT, "version": VERSION, **s.meta}
    arrays["meta"] = np.array(json.dumps(meta))
    return write_atomic(path, lambda tmp: np.savez_compressed(tmp, **arrays), suffix=".npz")


def load(path: str | os.PathLike) -> Solution:
    """Read and check a solution file; raises ``PinstsError`` with a one-line reason if it is not one."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise PinstsError(f"no such solution file: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise PinstsError(f"{path} is not a readable .npz file ({type(e).__name__})") from None
    missing = [k for k in (*HUMAN_FIELDS, "meta") if k not in data]
    if missing:
        raise PinstsError(f"{path} is not a pinsts solution: missing {', '.join(missing)}")
    try:
        meta = json.loads(str(data.pop("meta")))
    except json.JSONDecodeError:
        raise PinstsError(f"{path}: the meta field is not valid JSON") from None
    if meta.get("format") != FORMAT:
        raise PinstsError(f"{path} is not a pinsts solution (format {meta.get('format')!r})")
    if meta.get("version", 0) > VERSION:
        raise PinstsError(
            f"{path} has solution format version {meta['version']}; this pinsts reads {VERSION}"
        )
    has_robot = all(k in data for k in ROBOT_FIELDS)
    try:
        s = Solution(
            **{
                k: np.asarray(data[k], dtype=float)
                for k in ("time", "human_q", "human_v", "human_tau", "force")
            },
            mass=float(data["mass"]),
            height=float(data["height"]),
            weights=np.asarray(data["weights"], dtype=float),
            meta=meta,
            **({k: np.asarray(data[k], dtype=float) for k in ROBOT_FIELDS} if has_robot else {}),
        )
    except (TypeError, ValueError) as e:
        raise PinstsError(f"{path}: a field has the wrong type ({e})") from None
    errors = _shape_errors(s)
    if errors:
        raise PinstsError(f"{path}: {errors[0]}")
    return s
