"""URDF generation with yourdfpy: (agent, mass, height) -> a validated URDF that Pinocchio loads.

The URDF is a pure function of the subject. Conventions (docs/design.md, Conventions: models):

- the root link ``foot`` lies on the ground at its own origin, which for the human is the world origin;
- joints ``ankle, knee, hip, shoulder, elbow`` are revolute about y; at q = 0 the chain points straight
  up (+z), a positive angle tilts the distal segment towards +x (the agent's front);
- each segment's inertial origin is its CoM on the segment axis, its inertia is about that CoM;
- a massless link ``hand`` (human) or ``end_effector`` (robot) sits at the distal end of the forearm,
  where the interaction force acts;
- every joint has ``<dynamics damping="b">``, the passive viscous damping [N m s/rad] that the dynamics
  read back from the model (``pin.Model.damping``), so that the file and the plan cannot disagree;
- visuals: a cylinder per segment, a sphere at each CoM, a box for the foot.

The XML is indented (one element per line).
"""

from __future__ import annotations

import math
import os

import numpy as np
import yourdfpy

from .anthropometry import (
    FOOT_COM_HEIGHT,
    HUMAN_DAMPING,
    HUMAN_EFFORT,
    JOINTS,
    MOVING_SEGMENTS,
    ROBOT_DAMPING,
    ROBOT_EFFORT,
    VELOCITY_LIMIT,
    Anthropometry,
    anthropometry,
)
from .atomic import write_text
from .errors import PinstsError

TIP_FRAME = {"human": "hand", "robot": "end_effector"}
COLORS = {"human": (0.20, 0.40, 0.85, 1.0), "robot": (0.95, 0.55, 0.10, 1.0)}
COM_COLOR = (0.1, 0.1, 0.1, 1.0)


def _origin(xyz=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


def _inertia(mass: float, iyy: float, length: float) -> np.ndarray:
    """Planar inertia about the CoM: ``iyy`` about y as Table I gives it; the x axis gets the same
    value and z (along the segment) a small positive one, so the tensor is physically valid."""
    izz = max(1e-6, 0.1 * iyy)
    return np.diag([iyy, iyy, izz])


def joint_damping(agent: str, damping=None) -> np.ndarray:
    """(5,) passive joint damping [N m s/rad]: ``damping`` (one value or one per joint), else the
    agent's default (``HUMAN_DAMPING`` / ``ROBOT_DAMPING``)."""
    default = HUMAN_DAMPING if agent == "human" else ROBOT_DAMPING
    b = np.broadcast_to(np.asarray(default if damping is None else damping, dtype=float), (len(JOINTS),))
    if not np.all(np.isfinite(b)) or np.any(b < 0):
        raise PinstsError(f"joint damping must be finite and non-negative, got {damping}")
    return b.copy()


def effort_limit(agent: str, joint: str) -> float:
    """The URDF effort limit [N m] of a joint."""
    return HUMAN_EFFORT if agent == "human" else ROBOT_EFFORT[joint]


def build_urdf(anthro: Anthropometry, agent: str = "human", damping=None) -> yourdfpy.URDF:
    """Build the URDF of an agent from its segment parameters; ``damping`` as ``joint_damping``.

    Returns a ``yourdfpy.URDF`` (already validated; raises ``ValueError`` if yourdfpy rejects it).
    """
    rgba = COLORS[agent]
    material = yourdfpy.Material(name=f"{agent}_color", color=yourdfpy.Color(rgba=np.array(rgba)))
    com_material = yourdfpy.Material(name="com_color", color=yourdfpy.Color(rgba=np.array(COM_COLOR)))
    radius = 0.025 * anthro.height
    links, joints = [], []
    b = joint_damping(agent, damping)

    foot = anthro.segment("foot")
    ankle_h = foot.length
    foot_com = np.array([foot.com, 0.0, FOOT_COM_HEIGHT * ankle_h])
    box = yourdfpy.Box(size=np.array([anthro.foot_length, 2 * radius, ankle_h]))
    links.append(
        yourdfpy.Link(
            name="foot",
            inertial=yourdfpy.Inertial(
                origin=_origin(foot_com), mass=foot.mass, inertia=_inertia(foot.mass, foot.inertia, 0)
            ),
            visuals=[
                yourdfpy.Visual(
                    name="foot_box",
                    origin=_origin((0.5 * (anthro.heel_x + anthro.toe_x), 0.0, 0.5 * ankle_h)),
                    geometry=yourdfpy.Geometry(box=box),
                    material=material,
                )
            ],
        )
    )
    parent, joint_xyz = "foot", (0.0, 0.0, ankle_h)
    for j, (seg_name, joint_name) in enumerate(zip(MOVING_SEGMENTS, JOINTS)):
        seg = anthro.segment(seg_name)
        links.append(
            yourdfpy.Link(
                name=seg_name,
                inertial=yourdfpy.Inertial(
                    origin=_origin((0.0, 0.0, seg.com)),
                    mass=seg.mass,
                    inertia=_inertia(seg.mass, seg.inertia, seg.length),
                ),
                visuals=[
                    yourdfpy.Visual(
                        name=f"{seg_name}_body",
                        origin=_origin((0.0, 0.0, 0.5 * seg.length)),  # cylinders are centred
                        geometry=yourdfpy.Geometry(
                            cylinder=yourdfpy.Cylinder(radius=radius, length=seg.length)
                        ),
                        material=material,
                    ),
                    yourdfpy.Visual(
                        name=f"{seg_name}_com",
                        origin=_origin((0.0, 0.0, seg.com)),
                        geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=1.6 * radius)),
                        material=com_material,
                    ),
                ],
            )
        )
        lo, hi = anthro.limits_deg[joint_name]
        joints.append(
            yourdfpy.Joint(
                name=joint_name,
                type="revolute",
                parent=parent,
                child=seg_name,
                origin=_origin(joint_xyz),
                axis=np.array([0.0, 1.0, 0.0]),
                dynamics=yourdfpy.Dynamics(damping=float(b[j]), friction=0.0),
                limit=yourdfpy.Limit(
                    effort=effort_limit(agent, joint_name),
                    velocity=VELOCITY_LIMIT,
                    lower=math.radians(lo),
                    upper=math.radians(hi),
                ),
            )
        )
        parent, joint_xyz = seg_name, (0.0, 0.0, seg.length)
    tip = TIP_FRAME[agent]
    links.append(yourdfpy.Link(name=tip))
    joints.append(
        yourdfpy.Joint(
            name=f"{tip}_joint", type="fixed", parent="forearm", child=tip, origin=_origin(joint_xyz)
        )
    )
    robot = yourdfpy.Robot(
        name=f"pinsts_{agent}", links=links, joints=joints, materials=[material, com_material]
    )
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    if not urdf.validate():
        raise ValueError(f"yourdfpy rejected the generated URDF: {urdf.errors}")
    return urdf


def urdf_string(agent: str, mass: float, height: float, damping=None, **kwargs) -> str:
    """The URDF XML (indented) of an ``agent`` ('human' or 'robot') of ``mass`` [kg] and ``height`` [m],
    with passive joint ``damping`` [N m s/rad] (``joint_damping``)."""
    return anthropometry_xml(anthropometry(mass, height, agent, **kwargs), agent, damping)


def anthropometry_xml(anthro, agent: str, damping=None) -> str:
    """The URDF XML (indented) of an ``agent`` with the segments ``anthro`` (``anthropometry``)."""
    from lxml import etree

    urdf = build_urdf(anthro, agent, damping)
    return etree.tostring(
        urdf.write_xml(), xml_declaration=True, encoding="utf-8", pretty_print=True
    ).decode()


def write_urdf(
    path: str | os.PathLike, agent: str, mass: float, height: float, damping=None, **kwargs
) -> str:
    """Write the URDF atomically (temporary file in the same folder, then rename). Returns the path."""
    return write_text(path, urdf_string(agent, mass, height, damping, **kwargs))
