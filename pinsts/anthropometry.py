"""Anthropometric segment parameters (paper Section III-A, Table I).

Both agents are planar five-link chains in the sagittal x-z plane: foot (fixed base) -> shank -> thigh
-> trunk -> upper arm -> forearm, every joint revolute about y. A segment's

- length      = L_ratio * h                                       [m]
- mass        = M_ratio * m          (doubled but for the trunk)  [kg]
- CoM offset  = CoM_ratio * length from its proximal joint        [m]
- inertia     = I * (m / 80) * (h / 1.8)**2 (doubled but trunk)   [kg m^2], about the CoM, axis y

Table I's ``I`` fits the paper's reference subject (80 kg, 1.8 m), hence the scaling. Mass and inertia
are doubled for the paired segments (two legs, two arms), feet included (docs/design.md, Conventions: models).

The printed forearm inertia (0.0760 kg m^2) gives a radius of gyration of 0.85 segment lengths, far
from the other segments (0.26-0.33). We keep the printed value by default, for fidelity to the paper,
and allow an override (``inertia_override``).

The foot is not in the dynamics (fixed base) but counts for the whole-body mass and CoM. Its length is
``FOOT_LENGTH_RATIO * h`` (0.152 h, Winter's anthropometric tables) with the ankle at
``ANKLE_ALONG_FOOT`` of it from the heel; that segment of the ground is the foot support.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

from .errors import PinstsError

# name: (L_ratio, M_ratio, I [kg m^2] at 80 kg / 1.8 m, CoM_ratio)  -- Table I
TABLE_I: dict[str, tuple[float, float, float, float | None]] = {
    "foot": (0.042, 0.0145, 0.0038, None),
    "shank": (0.250, 0.0465, 0.0505, 0.532),
    "thigh": (0.240, 0.0988, 0.1502, 0.500),
    "trunk": (0.300, 0.5080, 1.3080, 0.530),
    "upper_arm": (0.183, 0.0270, 0.0213, 0.430),
    "forearm": (0.160, 0.0160, 0.0760, 0.410),
}
SEGMENTS = ("foot", "shank", "thigh", "trunk", "upper_arm", "forearm")
MOVING_SEGMENTS = SEGMENTS[1:]
JOINTS = ("ankle", "knee", "hip", "shoulder", "elbow")
UNPAIRED = ("trunk",)

REFERENCE_MASS = 80.0  # kg, the subject Table I's inertias fit
REFERENCE_HEIGHT = 1.8  # m
FOOT_LENGTH_RATIO = 0.152  # foot length / h (Winter, Biomechanics and Motor Control of Human Movement)
ANKLE_ALONG_FOOT = 0.25  # ankle position from the heel, as a fraction of the foot length
FOOT_COM_HEIGHT = 0.5  # foot CoM height as a fraction of the ankle height

# Joint ranges [deg]. Angles are relative, 0 = the whole chain straight up; a positive angle tilts the
# distal segment towards the agent's front (+x of its own frame). Sitting: knee ~ -90, hip ~ +90.
HUMAN_LIMITS_DEG = {  # anatomical ranges of motion (AAOS), knee and elbow with 5 deg of hyperextension
    "ankle": (-45.0, 30.0),  # plantarflexion / dorsiflexion
    "knee": (-140.0, 5.0),  # flexion is negative here
    "hip": (-20.0, 125.0),  # extension / flexion
    "shoulder": (-50.0, 180.0),  # extension / flexion
    "elbow": (-150.0, 5.0),  # flexion is negative here
}
ROBOT_LIMITS_DEG = {  # mechanical ranges of the robot's actuators
    "ankle": (-60.0, 60.0),
    "knee": (-150.0, 10.0),
    "hip": (-30.0, 150.0),
    "shoulder": (-90.0, 200.0),
    "elbow": (-160.0, 10.0),
}
HUMAN_EFFORT = 400.0  # N m, URDF effort limit (informative; the OCPs regularise torques instead)
# N m, the robot's rated joint torques: what it is meant to do is carry out the assistance plans over the
# experiments' ranges (60 to 100 kg, 1.6 to 2.0 m, R from 1 to 1e4). Each limit is the peak |tau_R| of
# 71 such plans (benchmarks/robot_effort.py, results/robot_effort.txt), rounded up to 100 N m, and never
# lowered when the plans ask less (the shoulder's 600); the plans do not enforce them (torques are
# regularised, not bounded): `pinsts solve` reports the ratio.
ROBOT_EFFORT = {"ankle": 4600.0, "knee": 3000.0, "hip": 1500.0, "shoulder": 600.0, "elbow": 300.0}
HUMAN_DAMPING = 3.0  # N m s / rad, passive joint viscosity (URDF <dynamics damping>; see tasks.human)
ROBOT_DAMPING = 3.0  # N m s / rad
VELOCITY_LIMIT = 10.0  # rad/s


class SubjectError(PinstsError):
    """A subject's mass or height is not physically meaningful."""


@dataclass(frozen=True)
class Segment:
    """One rigid segment of a planar chain.

    Attributes
    ----------
    name : segment name, one of ``SEGMENTS``
    length : float [m] distance from the proximal to the distal joint
    mass : float [kg]
    com : float [m] CoM distance from the proximal joint, along the segment
    inertia : float [kg m^2] moment of inertia about the CoM, axis y
    """

    name: str
    length: float
    mass: float
    com: float
    inertia: float


@dataclass(frozen=True)
class Anthropometry:
    """Segment parameters of one agent, from Table I.

    Attributes
    ----------
    mass, height : the agent's total mass [kg] and height [m]
    segments : the six segments, foot first
    foot_length : float [m] length of the foot support on the ground
    heel_x, toe_x : float [m] ends of the foot support along x, ankle at x = 0
    limits_deg : joint ranges in degrees, ``{joint: (lower, upper)}``
    """

    mass: float
    height: float
    segments: tuple[Segment, ...]
    foot_length: float
    heel_x: float
    toe_x: float
    limits_deg: dict = field(compare=False)

    def segment(self, name: str) -> Segment:
        return next(s for s in self.segments if s.name == name)

    @property
    def ankle_height(self) -> float:
        """Height of the ankle above the ground [m] (the foot's L_ratio * h)."""
        return self.segment("foot").length

    @property
    def total_mass(self) -> float:
        """Sum of the modelled segment masses [kg]: 0.9136 m (Table I has no head and no hands)."""
        return sum(s.mass for s in self.segments)


def check_subject(mass: float, height: float) -> None:
    """Raise ``SubjectError`` unless 20 <= mass <= 300 kg and 1.0 <= height <= 2.5 m."""
    for name, value, lo, hi, unit in (("mass", mass, 20.0, 300.0, "kg"), ("height", height, 1.0, 2.5, "m")):
        if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value):
            raise SubjectError(f"{name} must be a finite number, got {value!r}")
        if not lo <= value <= hi:
            raise SubjectError(f"{name} must be within [{lo:g}, {hi:g}] {unit}, got {value:g}")


def anthropometry(
    mass: float,
    height: float,
    agent: str = "human",
    inertia_override: dict[str, float] | None = None,
) -> Anthropometry:
    """Segment parameters of an agent of ``mass`` [kg] and ``height`` [m] (Table I; docs/design.md).

    ``inertia_override`` maps a segment name to its Table I ``I`` [kg m^2 at 80 kg / 1.8 m] to use
    instead of the printed one (for example ``{"forearm": 0.0113}``); it is scaled like the others.
    """
    check_subject(mass, height)
    if agent not in ("human", "robot"):
        raise SubjectError(f"agent must be 'human' or 'robot', got {agent!r}")
    override = dict(inertia_override or {})
    unknown = set(override) - set(SEGMENTS)
    if unknown:
        raise SubjectError(f"unknown segment(s) in inertia override: {sorted(unknown)}")
    scale_inertia = (mass / REFERENCE_MASS) * (height / REFERENCE_HEIGHT) ** 2
    segments = []
    for name in SEGMENTS:
        l_ratio, m_ratio, inertia, com_ratio = TABLE_I[name]
        inertia = override.get(name, inertia)
        pair = 1.0 if name in UNPAIRED else 2.0
        length = l_ratio * height
        foot_len = FOOT_LENGTH_RATIO * height
        com = (0.5 - ANKLE_ALONG_FOOT) * foot_len if com_ratio is None else com_ratio * length
        segments.append(Segment(name, length, pair * m_ratio * mass, com, pair * inertia * scale_inertia))
    foot_length = FOOT_LENGTH_RATIO * height
    return Anthropometry(
        mass=float(mass),
        height=float(height),
        segments=tuple(segments),
        foot_length=foot_length,
        heel_x=-ANKLE_ALONG_FOOT * foot_length,
        toe_x=(1.0 - ANKLE_ALONG_FOOT) * foot_length,
        limits_deg=dict(HUMAN_LIMITS_DEG if agent == "human" else ROBOT_LIMITS_DEG),
    )
