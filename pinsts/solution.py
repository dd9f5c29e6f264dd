"""The solution file (docs/file-formats.md): one ``.npz`` holding both agents' motion and how it was made.

Fields (T control steps, T+1 knots)::

    time        (T+1,)    [s]
    human_q     (T+1, 5)  [rad]     human_v   (T+1, 5) [rad/s]    human_tau (T, 5) [N m]
    force       (T, 2)    [N]       planned force F* on the human's hand, world frame (x, z)
    robot_q     (T+1, nr) [rad]     robot_v   (T+1, nr) [rad/s]   robot_tau (T, nr) [N m]
    robot_force (T, 2)    [N]       the robot problem's F' on the human's hand, world frame
    robot_base  (4, 4)              placement of the robot's root link in the world
    mass ()  [kg]   height () [m]   weights (3,)  R = (ankle, knee, hip)
    meta        ()  str             JSON: method, iterations, costs, dt, integrator, versions, ...

``nr`` is the robot's number of joints: 5 for the paper's robot, the length of the meta
``assistant``'s ``chain`` for a robot of the registry (``pinsts.robots``; ``assistant`` also holds the
package, URDF, kept joints and locked configuration that rebuild its model, ``robots.rebuild``).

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
from dataclasses import dataclass, field

import numpy as np

from .atomic import write_atomic
from .checks import check_array, check_fields, check_format, is_number, read_npz
from .errors import PinstsError
from .methods import COUPLINGS
from .situation import Situation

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


def _shapes(T: int, has_robot: bool, nr: int = 5) -> dict:
    """The shape of every array of a solution of T steps and a robot of ``nr`` joints (see the module
    docstring)."""
    want = {
        "time": (T + 1,),
        "human_q": (T + 1, 5),
        "human_v": (T + 1, 5),
        "human_tau": (T, 5),
        "force": (T, 2),
        "mass": (),
        "height": (),
        "weights": (3,),
    }
    if has_robot:
        want.update(
            robot_q=(T + 1, nr),
            robot_v=(T + 1, nr),
            robot_tau=(T, nr),
            robot_force=(T, 2),
            robot_base=(4, 4),
            executed_human_q=(T + 1, 5),
            executed_human_v=(T + 1, 5),
            executed_human_tau=(T, 5),
        )
    return want


def _shape_errors(s: Solution) -> list[str]:
    T = s.human_tau.shape[0] if s.human_tau.ndim == 2 else -1
    errors = []
    for name, shape in _shapes(T, s.has_robot, robot_joints(s.meta)).items():
        value = np.asarray(getattr(s, name))
        if value.shape != shape:
            errors.append(f"{name} has shape {value.shape}, expected {shape}")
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


def robot_joints(meta: dict) -> int:
    """The robot's number of joints, from the meta's ``assistant`` (5 without one: the paper's robot)."""
    assistant = meta.get("assistant") if isinstance(meta, dict) else None
    if isinstance(assistant, dict) and isinstance(assistant.get("chain"), list):
        return len(assistant["chain"])
    return 5


def _is_assistant(v) -> bool:
    """A meta ``assistant``: the paper's robot (name, mass, height) or a registry robot's source
    (``robots.talos_source``: name, package, urdf, chain, kept_joints, locked)."""
    if not isinstance(v, dict) or not isinstance(v.get("name"), str):
        return False
    if v["name"] == "anthropometric":
        return is_number(v.get("mass")) and is_number(v.get("height"))
    return (
        isinstance(v.get("urdf"), str)
        and isinstance(v.get("chain"), list)
        and all(isinstance(c, list) and len(c) == 2 and isinstance(c[0], str) for c in v["chain"])
        and isinstance(v.get("kept_joints"), list)
        and isinstance(v.get("locked"), dict)
        and all(is_number(x) for x in v["locked"].values())
    )


META_TYPES = {"dt": lambda v: is_number(v) and v > 0}  # what a reader needs: the knots' spacing [s]
OPTIONAL_META_TYPES = {  # what pinsts writes besides; checked when present
    "method": (str,),
    "human_damping": lambda v: (
        isinstance(v, list) and len(v) == 5 and all(is_number(b) and b >= 0 for b in v)
    ),
    "robot_damping": lambda v: is_number(v) and v >= 0,
    "base_distance": lambda v: is_number(v) and v > 0,
    "human": (dict, type(None)),
    "robot": (dict, type(None)),
    "human_costs": lambda v: isinstance(v, list) and all(is_number(c) for c in v),
    "robot_costs": lambda v: v is None or (isinstance(v, list) and all(is_number(c) for c in v)),
    "human_task": (dict,),
    "robot_task": (dict,),
    "coupling": lambda v: v in COUPLINGS,
    "assistant": _is_assistant,
    "range_violations": lambda v: isinstance(v, list) and all(isinstance(r, dict) for r in v),
    "versions": (dict,),
}


def load(path: str | os.PathLike) -> Solution:
    """Read and check a solution file in full; raises ``PinstsError`` with a one-line reason if it is
    not one: unreadable, foreign, a meta that is not a JSON object or lacks a field, a field of the
    wrong type or shape (against the file's own step count and ``meta['dt']``), NaN, no steps, or a
    subject outside the model's range."""
    path = os.fspath(path)
    data, meta = read_npz(path, "solution file")
    missing = [k for k in HUMAN_FIELDS if k not in data]
    if missing:
        raise PinstsError(f"{path} is not a pinsts solution: missing {', '.join(missing)}")
    check_format(path, meta, FORMAT, VERSION, "solution")
    check_fields(path, "meta", meta, META_TYPES)
    check_fields(path, "meta", meta, {k: v for k, v in OPTIONAL_META_TYPES.items() if k in meta})
    present = [k for k in ROBOT_FIELDS if k in data]
    if present and len(present) != len(ROBOT_FIELDS):
        raise PinstsError(
            f"{path} has only some robot fields: "
            f"missing {', '.join(sorted(set(ROBOT_FIELDS) - set(present)))}"
        )
    has_robot = bool(present)
    for name in ("human_tau", "mass", "height"):
        check_array(path, name, data[name], (None, 5) if name == "human_tau" else ())
    T = data["human_tau"].shape[0]
    if T < 1:
        raise PinstsError(f"{path} has no steps (human_tau has shape {data['human_tau'].shape})")
    for name, shape in _shapes(T, has_robot, robot_joints(meta)).items():
        check_array(path, name, data[name], shape)
    time = data["time"].astype(float)
    if not np.allclose(np.diff(time), meta["dt"], rtol=1e-9, atol=1e-12):
        raise PinstsError(f"{path}: time is not spaced by meta dt = {meta['dt']} s")
    fields = {k: data[k].astype(float) for k in (*HUMAN_FIELDS, *(ROBOT_FIELDS if has_robot else ()))}
    s = Solution(**{**fields, "mass": float(fields["mass"]), "height": float(fields["height"])}, meta=meta)
    try:
        Situation(s.mass, s.height, tuple(s.weights))
    except PinstsError as e:
        raise PinstsError(f"{path}: {e}") from None
    return s
