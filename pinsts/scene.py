"""The scene both problems share: the horizon, the time step, where the robot stands and the agents'
passive joint damping.

The human assistance prediction (eq. 7) and the robot controller (eq. 8) are two problems on one
scene: the robot problem follows the human solution knot by knot, so both have the same ``T`` and
``dt``, the robot stands where the human problem placed its reach, and each agent's URDF carries the
scene's damping (``models.check_damping``). One ``Scene`` is given to both (``plan.plan``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import PinstsError
from .models import DEFAULT_BASE_DISTANCE, HUMAN_DAMPING, ROBOT_DAMPING, Agent, human
from .robots import DEFAULT_ROBOT, check_robot
from .robots import build as build_robot


@dataclass(frozen=True)
class Scene:
    """Attributes
    ----------
    T : number of control steps (T + 1 knots)
    dt : time step [s]
    base_distance : the robot's ankle in front of the human's [m]
    human_damping : passive viscosity of the human's ankle, knee and hip [N m s/rad]
    arm_damping : of the human's shoulder and elbow [N m s/rad]
    robot_damping : of every robot joint [N m s/rad]
    assistant : the robot's name in the registry (``robots``: 'anthropometric', the paper's robot, or
        'talos')
    """

    T: int = 100
    dt: float = 0.02
    base_distance: float = DEFAULT_BASE_DISTANCE
    human_damping: float = HUMAN_DAMPING
    arm_damping: float = HUMAN_DAMPING
    robot_damping: float = ROBOT_DAMPING
    assistant: str = DEFAULT_ROBOT

    def __post_init__(self):
        check_robot(self.assistant)
        if not (isinstance(self.T, int) and self.T >= 2):
            raise PinstsError(f"the horizon T must be a whole number of at least 2 steps, got {self.T!r}")
        for name in ("dt", "base_distance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise PinstsError(f"{name} must be a positive number, got {value!r}")

    @property
    def human_joint_damping(self) -> np.ndarray:
        """(5,) the human's joint damping [N m s/rad]: legs and trunk, then the arms."""
        return np.array([self.human_damping] * 3 + [self.arm_damping] * 2, dtype=float)

    def human(self, mass: float, height: float) -> Agent:
        """The human of ``mass`` [kg] and ``height`` [m] with this scene's damping (built once per body and
        damping, then shared: an agent's model is never modified)."""
        return _human(float(mass), float(height), tuple(self.human_joint_damping.tolist()))

    def robot(self) -> Agent:
        """The robot standing ``base_distance`` in front of the human, with this scene's damping (built
        once per scene, then shared)."""
        return _robot(self.assistant, self.base_distance, self.robot_damping)


@lru_cache(maxsize=1024)
def _human(mass: float, height: float, damping: tuple) -> Agent:
    """A human's agent, from its URDF (generated and parsed: a few ms), built once per body (a plan builds
    one per candidate demonstration, an experiment the same few bodies again and again)."""
    return human(mass, height, damping=np.array(damping))


@lru_cache(maxsize=64)
def _robot(assistant: str, base_distance: float, damping: float) -> Agent:
    return build_robot(assistant, base_distance, damping=damping)
