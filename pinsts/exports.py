"""A solution's arrays as the plain-text files other tools read (``pinsts export``; docs/file-formats.md).

- ``export_csv(solution, folder)``: one CSV per sampling of the solution, a header row of
  ``name [unit]`` columns, every number written as Python's ``repr`` of the float (the shortest text
  that reads back to the same double: the CSV round-trips the arrays exactly):

  - ``knots.csv``, T + 1 rows at ``time``: the angles ``<field>_<joint> [rad]`` and velocities
    ``[rad/s]`` of ``human_q, human_v``, then (with a robot) ``executed_human_q, executed_human_v,
    robot_q, robot_v``;
  - ``steps.csv``, T rows, ``time`` the start of each step (a control is held over its step):
    ``human_tau_<joint> [N m]``, ``force_x, force_z [N]``, then ``executed_human_tau``, ``robot_tau``,
    ``robot_force_x, robot_force_z``;
  - ``constants.csv``, one row: ``mass [kg], height [m], weights_ankle, weights_knee, weights_hip [1]``
    and (with a robot) the 16 entries of ``robot_base`` row by row, ``robot_base_<row><col>`` (``[m]``
    for the translation, ``[1]`` for the rest);
  - ``meta.json``: the solution's meta as it is stored.

- ``export_opensim(solution, folder)``: OpenSim's Storage text format (no OpenSim needed), a header
  (the file's name, ``version=1``, ``nRows=``, ``nColumns=`` counting ``time``, ``inDegrees=``,
  ``endheader``), then a tab-separated row of column names starting with ``time`` and the rows:

  - ``human.mot``, ``executed_human.mot``, ``robot.mot``: joint angles [deg] at the knots, columns
    the joints' names (the human's URDF joints, the robot's chain), ``inDegrees=yes``;
  - ``human_torques.sto``, ``executed_human_torques.sto``, ``robot_torques.sto``: joint torques [N m]
    at each step's start, columns ``<joint>_moment`` (OpenSim's inverse-dynamics naming), ``inDegrees=no``;
  - ``hand_forces.sto``: the force on the person's hand [N] in OpenSim's axes (x forward, y up, z to
    the right: pinsts' (x, y, z) is OpenSim's (x, -z, y)), ``predicted_hand_force_vx, _vy, _vz`` (F*,
    ``force``) and ``robot_hand_force_vx, _vy, _vz`` (F', ``robot_force``), ``inDegrees=no``.

  The angles are pinsts' relative joint angles (docs/design.md, Conventions), not the coordinates of
  an OpenSim model: map them onto one by name.

Either folder is written all or nothing (``atomic.write_folder``: a temporary folder beside it, then
renamed); a folder an earlier export wrote is replaced, any other existing one refused.
"""

from __future__ import annotations

import json
import os

import numpy as np

from .atomic import check_replaceable, write_folder
from .errors import PinstsError
from .joints import human_joints, robot_joint_names
from .solution import Solution

FORMATS = ("csv", "opensim")
CSV_FILES = ("knots.csv", "steps.csv", "constants.csv", "meta.json")
OPENSIM_FILES = (
    "human.mot",
    "executed_human.mot",
    "robot.mot",
    "human_torques.sto",
    "executed_human_torques.sto",
    "robot_torques.sto",
    "hand_forces.sto",
)
WEIGHT_NAMES = ("weights_ankle", "weights_knee", "weights_hip")  # R = (ankle, knee, hip)
# what a folder may already hold to be replaced: an earlier export's files, of either format
REPLACEABLE = frozenset(CSV_FILES + OPENSIM_FILES)


def _number(x: float) -> str:
    """The shortest text that reads back to the same double."""
    return repr(float(x))


def _columns(fields: list[tuple[str, np.ndarray, list[str], str]]) -> tuple[list[str], np.ndarray]:
    """Headers ``<field>_<name> [unit]`` and the (rows, columns) table of ``fields``: (field, array
    (rows, n), n names, unit)."""
    headers, blocks = [], []
    for field, a, names, unit in fields:
        headers += [f"{field}_{n} [{unit}]" for n in names]
        blocks.append(np.asarray(a, dtype=float).reshape(len(a), -1))
    return headers, np.hstack(blocks)


def _csv(headers: list[str], table: np.ndarray) -> str:
    lines = [",".join(headers)]
    lines += [",".join(_number(x) for x in row) for row in table.tolist()]
    return "\n".join(lines) + "\n"


def csv_tables(s: Solution) -> dict[str, tuple[list[str], np.ndarray]]:
    """The CSV files' headers and tables (module docstring), by file name."""
    robot = list(robot_joint_names(s)) if s.has_robot else []
    human, xz = list(human_joints(s).names), ["x", "z"]
    knots = [("human_q", s.human_q, human, "rad"), ("human_v", s.human_v, human, "rad/s")]
    steps = [("human_tau", s.human_tau, human, "N m"), ("force", s.force, xz, "N")]
    if s.has_robot:
        knots += [
            ("executed_human_q", s.executed_human_q, human, "rad"),
            ("executed_human_v", s.executed_human_v, human, "rad/s"),
            ("robot_q", s.robot_q, robot, "rad"),
            ("robot_v", s.robot_v, robot, "rad/s"),
        ]
        steps += [
            ("executed_human_tau", s.executed_human_tau, human, "N m"),
            ("robot_tau", s.robot_tau, robot, "N m"),
            ("robot_force", s.robot_force, xz, "N"),
        ]
    out = {}
    for name, fields, time in (("knots.csv", knots, s.time), ("steps.csv", steps, s.time[:-1])):
        headers, table = _columns(fields)
        out[name] = (["time [s]", *headers], np.column_stack([time, table]))
    constants = [s.mass, s.height, *s.weights]
    headers = ["mass [kg]", "height [m]", *(f"{w} [1]" for w in WEIGHT_NAMES)]
    if s.has_robot:
        constants += list(np.asarray(s.robot_base, dtype=float).ravel())
        headers += [
            f"robot_base_{r}{c} [{'m' if c == 3 and r < 3 else '1'}]" for r in range(4) for c in range(4)
        ]
    out["constants.csv"] = (headers, np.array([constants], dtype=float))
    return out


def storage(name: str, columns: list[str], time: np.ndarray, table: np.ndarray, in_degrees: bool) -> str:
    """OpenSim's Storage text (.mot, .sto): header, ``time`` and ``columns`` names, tab-separated rows."""
    rows = np.column_stack([time, table])
    header = [
        name,
        "version=1",
        f"nRows={rows.shape[0]}",
        f"nColumns={rows.shape[1]}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        "endheader",
        "\t".join(["time", *columns]),
    ]
    lines = header + ["\t".join(_number(x) for x in row) for row in rows.tolist()]
    return "\n".join(lines) + "\n"


def opensim_texts(s: Solution) -> dict[str, str]:
    """The OpenSim files' texts (module docstring), by file name."""
    human = list(human_joints(s).names)
    agents = [("human", s.human_q, s.human_tau, human)]
    if s.has_robot:
        robot = list(robot_joint_names(s))
        agents += [
            ("executed_human", s.executed_human_q, s.executed_human_tau, human),
            ("robot", s.robot_q, s.robot_tau, robot),
        ]
    out = {}
    steps = s.time[:-1]
    for agent, q, _, names in agents:
        out[f"{agent}.mot"] = storage(agent, names, s.time, np.degrees(q), in_degrees=True)
    for agent, _, tau, names in agents:
        moments = [f"{n}_moment" for n in names]
        out[f"{agent}_torques.sto"] = storage(f"{agent}_torques", moments, steps, tau, in_degrees=False)
    forces, columns = [], []
    for prefix, F in (("predicted", s.force), ("robot", s.robot_force if s.has_robot else None)):
        if F is not None:
            # pinsts (x forward, z up, y = 0 in the plane) -> OpenSim (x forward, y up, z = -y)
            forces.append(np.column_stack([F[:, 0], F[:, 1], np.zeros(len(F))]))
            columns += [f"{prefix}_hand_force_v{a}" for a in "xyz"]
    out["hand_forces.sto"] = storage("hand_forces", columns, steps, np.hstack(forces), in_degrees=False)
    return out


def check_folder(folder: str | os.PathLike) -> str:
    """The output folder's path, refused in one line if it is empty, a file, in a missing or read-only
    folder, or an existing folder holding anything an export does not write. Called before any work."""
    folder = os.fspath(folder)
    if not folder.strip():
        raise PinstsError("the output folder is empty")
    parent = os.path.dirname(os.path.abspath(folder))
    if not os.path.isdir(parent):
        raise PinstsError(f"cannot write {folder}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise PinstsError(f"cannot write {folder}: folder {parent} is not writable")
    check_replaceable(folder, REPLACEABLE, "an export does not write")
    return folder


def export_csv(s: Solution, folder: str | os.PathLike) -> list[str]:
    """Write the CSV files of ``s`` (module docstring) as ``folder``. Returns the paths written."""
    folder = check_folder(folder)
    files = {name: _csv(*table) for name, table in csv_tables(s).items()}
    files["meta.json"] = json.dumps(s.meta, indent=1, sort_keys=True) + "\n"
    return write_folder(folder, files, REPLACEABLE)


def export_opensim(s: Solution, folder: str | os.PathLike) -> list[str]:
    """Write the OpenSim ``.mot`` and ``.sto`` files of ``s`` (module docstring) as ``folder``. Returns
    the paths written."""
    folder = check_folder(folder)
    return write_folder(folder, opensim_texts(s), REPLACEABLE)


def export(s: Solution, folder: str | os.PathLike, fmt: str) -> list[str]:
    """``export_csv`` or ``export_opensim`` by ``fmt`` (``FORMATS``)."""
    if fmt not in FORMATS:
        raise PinstsError(f"unknown export format {fmt!r}: choose {' or '.join(FORMATS)}")
    return (export_csv if fmt == "csv" else export_opensim)(s, folder)
