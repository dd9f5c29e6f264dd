"""The two agents as Pinocchio models, placed in the world, and the plants the OCPs drive.

- The human's root link (its foot) sits at the world origin, facing +x.
- The robot (80 kg, 1.8 m; docs/design.md) stands on its own fixed base at ``x = base_distance``, facing
  the human: its root placement is a translation along x composed with a half turn about z, so its own
  +x (its front) points to world -x.
- The coupled plant joins both chains in one Pinocchio model (``pin.appendModel``): q = [q_H, q_R],
  and the interaction force acts at the human's hand (+F) and at the robot's end-effector (-F).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .anthropometry import (  # noqa: F401  (the damping constants: re-exported, their old home)
    HUMAN_DAMPING,
    REFERENCE_HEIGHT,
    REFERENCE_MASS,
    ROBOT_DAMPING,
    Anthropometry,
    anthropometry,
)
from .dynamics import Plant
from .errors import PinstsError
from .urdf import TIP_FRAME, anthropometry_xml

ROBOT_MASS = REFERENCE_MASS  # kg
ROBOT_HEIGHT = REFERENCE_HEIGHT  # m
DEFAULT_BASE_DISTANCE = 0.5  # m, robot ankle in front of the human's ankle


@dataclass(frozen=True, eq=False)
class Agent:
    """One agent: its anthropometry, its Pinocchio model (in its own base frame) and base placement.

    Attributes
    ----------
    kind : 'human' or 'robot'
    anthro : segment parameters (Table I), None for a robot of the registry's that is not Table I's
    model : pin.Model, revolute joints about y (5 for Table I's chains), root link fixed at the
        model's origin
    urdf : str, the URDF XML the model was built from ('' for a model built otherwise, ``robots``)
    tip : int, frame id of ``hand`` (human) or ``end_effector`` (robot)
    base : pin.SE3, placement of the root link in the world
    name : the robot's name in the registry (``robots``); the human's is 'human'
    foot : (heel, toe) x [m] of the foot support in the agent's own frame; None: the anthropometry's
    reach : how the IK moves the robot's end-effector (``robots.Reach``); None: Table I's (hip,
        shoulder, elbow, the hip pulled upright)
    shoulder : the joint (or frame) whose position is the robot's shoulder
    arm_length : shoulder to end-effector along the arm [m]; None: the anthropometry's
    source : what rebuilds the model (``robots.talos_source``), None for a generated URDF
    chain : the ``robots.Chain`` the model came from, None for a generated URDF
    """

    kind: str
    anthro: Anthropometry | None
    model: pin.Model
    urdf: str
    tip: int
    base: pin.SE3
    name: str = ""
    foot: tuple[float, float] | None = None
    reach: object = None
    shoulder: str = "shoulder"
    arm_length: float | None = None
    source: dict | None = None
    chain: object = None

    @property
    def foot_x(self) -> tuple[float, float]:
        """(heel, toe) x [m] of the foot support in the agent's own frame."""
        return self.foot if self.foot is not None else (self.anthro.heel_x, self.anthro.toe_x)

    @property
    def arm(self) -> float:
        """Shoulder to end-effector (or hand) along the arm [m]."""
        if self.arm_length is not None:
            return self.arm_length
        return self.anthro.segment("upper_arm").length + self.anthro.segment("forearm").length

    @property
    def support(self) -> tuple[float, float]:
        """World x-interval [m] of the foot support on the ground (heel, toe), sorted."""
        ends = [self.base.act(np.array([x, 0.0, 0.0]))[0] for x in self.foot_x]
        return (min(ends), max(ends))


def make_agent(
    kind: str, mass: float, height: float, base: pin.SE3 | None = None, damping=None, **kwargs
) -> Agent:
    """Build an agent from its URDF, generated from (kind, mass [kg], height [m]) and its passive joint
    ``damping`` [N m s/rad] (one value or one per joint; default ``HUMAN_DAMPING`` / ``ROBOT_DAMPING``),
    which Pinocchio loads into ``model.damping``."""
    anthro = anthropometry(mass, height, kind, **kwargs)  # once: the URDF and the agent share it
    xml = anthropometry_xml(anthro, kind, damping)
    model = pin.buildModelFromXML(xml)
    return Agent(
        kind=kind,
        anthro=anthro,
        model=model,
        urdf=xml,
        tip=model.getFrameId(TIP_FRAME[kind]),
        base=pin.SE3.Identity() if base is None else base,
        name="human" if kind == "human" else "anthropometric",
    )


def check_damping(agent: Agent, damping) -> None:
    """An agent's model (its URDF) must have the damping a task asks for: the plant reads it there."""
    if not np.array_equal(agent.model.damping, np.broadcast_to(damping, (agent.model.nv,))):
        raise PinstsError(
            f"the {agent.kind} model's joint damping {agent.model.damping.tolist()} differs from the "
            f"task's {np.broadcast_to(damping, (agent.model.nv,)).tolist()} N m s/rad; "
            "build the agent with it"
        )


def human(mass: float, height: float, damping=None, **kwargs) -> Agent:
    """The human of ``mass`` [kg] and ``height`` [m], root at the world origin."""
    return make_agent("human", mass, height, damping=damping, **kwargs)


def robot_base(base_distance: float = DEFAULT_BASE_DISTANCE) -> pin.SE3:
    """Placement (SE3) of the robot's root link: ``base_distance`` [m] along x, facing -x."""
    return pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, np.pi), np.array([base_distance, 0.0, 0.0]))


def robot(base_distance: float = DEFAULT_BASE_DISTANCE, damping=None) -> Agent:
    """The 80 kg, 1.8 m robot, ``base_distance`` [m] in front of the human and facing it."""
    return make_agent("robot", ROBOT_MASS, ROBOT_HEIGHT, base=robot_base(base_distance), damping=damping)


def human_plant(h: Agent, dt: float) -> Plant:
    """The human alone, driven by its torques and the hand force F (world frame); its joint damping is
    the model's (the URDF's ``<dynamics damping>``)."""
    return Plant(h.model, ((h.tip, 1.0),), dt)


def _prefixed(model: pin.Model, prefix: str) -> pin.Model:
    """A copy of ``model`` whose joint and frame names carry ``prefix`` (appendModel needs unique names)."""
    model = pin.Model(model)
    for i in range(len(model.frames)):
        frame = model.frames[i]
        frame.name = prefix + frame.name
        model.frames[i] = frame
    for j in range(len(model.names)):
        model.names[j] = prefix + model.names[j]
    return model


def coupled_plant(h: Agent, r: Agent, dt: float) -> Plant:
    """Both agents in one model: q = [q_H (5), q_R (nr)], u = [tau_H, tau_R, F'].

    F' acts on the human's hand, -F' on the robot's end-effector (world frame). The joint damping is
    the two models' (``pin.appendModel`` keeps each joint's ``damping``).
    """
    model = pin.appendModel(h.model, _prefixed(r.model, "robot/"), 0, r.base)
    nh = h.model.nv
    names = [model.names[j] for j in range(1, model.njoints)]
    if names[:nh] != [h.model.names[j] for j in range(1, h.model.njoints)]:
        raise RuntimeError("pin.appendModel did not keep the human's joints first")
    hand = model.getFrameId(h.model.frames[h.tip].name)
    ee = model.getFrameId("robot/" + r.model.frames[r.tip].name)
    return Plant(model, ((hand, 1.0), (ee, -1.0)), dt, human_nv=nh)
