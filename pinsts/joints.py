"""The joints of a solution's two agents: their names, URDF ranges and effort limits, read from the
models that made the solution (the curves and the exports label and bound their columns with them).

- the human: the URDF of its mass and height (``models.human``), joints ``ankle, knee, hip, shoulder,
  elbow`` (``anthropometry.JOINTS``), ranges ``HUMAN_LIMITS_DEG``, effort limit ``HUMAN_EFFORT`` each;
- the robot: the one the meta ``assistant`` names, rebuilt (``robots.rebuild``, a registry robot such
  as Talos: its planar chain's names, ranges and summed effort limits), else the paper's robot of
  Table I (``models.make_agent``: ``ROBOT_LIMITS_DEG``, ``ROBOT_EFFORT``). ``robot_joint_names`` reads
  the names alone from the meta, without the robot's package.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .anthropometry import JOINTS
from .models import ROBOT_HEIGHT, ROBOT_MASS, human, make_agent
from .robots import DEFAULT_ROBOT, rebuild
from .solution import Solution


@dataclass(frozen=True, eq=False)
class Joints:
    """One agent's joints, base to tip.

    Attributes
    ----------
    names : (n,) the URDF (or planar chain) joint names
    lower, upper : (n,) [rad] the joint ranges
    effort : (n,) [N m] the effort limits
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray


def model_joints(model: pin.Model) -> Joints:
    """The revolute joints of ``model`` (one coordinate each), in the model's order."""
    return Joints(
        names=tuple(model.names[j] for j in range(1, model.njoints)),
        lower=np.array(model.lowerPositionLimit, dtype=float),
        upper=np.array(model.upperPositionLimit, dtype=float),
        effort=np.array(model.effortLimit, dtype=float),
    )


def human_joints(solution: Solution) -> Joints:
    """The person's joints: its URDF's (mass and height of ``solution``)."""
    return model_joints(human(solution.mass, solution.height).model)


def _assistant(solution: Solution) -> dict | None:
    assistant = solution.meta.get("assistant") if isinstance(solution.meta, dict) else None
    return assistant if isinstance(assistant, dict) else None


def robot_joints(solution: Solution) -> Joints:
    """The robot's joints: a registry robot rebuilt from the meta ``assistant`` (its package must be
    installed: else a one-line ``PinstsError``), else the paper's Table I robot."""
    assistant = _assistant(solution)
    if assistant is not None and assistant.get("name", DEFAULT_ROBOT) != DEFAULT_ROBOT:
        return model_joints(rebuild(assistant, solution.robot_base).model)
    mass = assistant.get("mass", ROBOT_MASS) if assistant else ROBOT_MASS
    height = assistant.get("height", ROBOT_HEIGHT) if assistant else ROBOT_HEIGHT
    return model_joints(make_agent("robot", mass, height).model)


def robot_joint_names(solution: Solution) -> tuple[str, ...]:
    """The robot's joint names from the meta ``assistant``'s chain (a registry robot), else Table I's."""
    assistant = _assistant(solution)
    if assistant is not None and isinstance(assistant.get("chain"), list):
        return tuple(str(link[0]) for link in assistant["chain"])
    return JOINTS
