"""The assistants: a registry of robots the robot controller (eq. 8) can drive.

- ``anthropometric``: the paper's robot, the Table I chain of an 80 kg, 1.8 m person (``models.robot``),
  the default.
- ``talos``: PAL Robotics' Talos humanoid from ``example-robot-data`` (its ``talos_reduced.urdf``),
  reduced to its sagittal chain and re-rooted at its feet (``talos_chain``).

How the planar model treats Talos's two legs and two arms (docs/design.md, "Real assistants"): the
motion is sagittally symmetric, both legs and both arms move alike, so each planar joint stands for
the pair of URDF joints of both sides (the torso's one joint stands for itself). A planar body is the
sum of the two sides' bodies (``pin.Inertia`` added), so the planar model's mass matrix, gravity and
CoM are those of the whole robot moving symmetrically; the planar joint torque is the sum of the two
sides' equal torques, so its effort limit is twice the URDF's per-side ``effort`` (the torso's once);
and the interaction force on the human's hand is shared equally by both grippers, F/2 each. Locking
one side instead would leave its leg hanging rigid from the pelvis, which a standing robot's is not.

The sagittal chain is found with Pinocchio: the joints whose world axis at the neutral posture is
+-y (normal to the sagittal x-z plane); ``pin.buildReducedModel`` locks every other joint at the
neutral posture. Of those, the head's is locked as well (it moves nothing the problem sees) and the
grippers' fingers are not pitch joints. The reduced model is rooted at the pelvis; a standing robot is
rooted at its feet, so ``talos_chain`` rebuilds the chain from the soles up (ankle, knee, hip, torso,
elbow), each body's inertia carried over in the world frame at the neutral posture. A planar
angle is the URDF's with its sign for the arm and the torso, and negated for the legs (the chain runs
the other way): ``SIGNS``.
"""

from __future__ import annotations

import importlib.metadata
import os
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
import pinocchio as pin

from .errors import PinstsError
from .models import DEFAULT_BASE_DISTANCE, ROBOT_DAMPING, Agent, robot, robot_base

DEFAULT_ROBOT = "anthropometric"
PACKAGE = "example-robot-data"
TALOS_URDF = "talos_data/robots/talos_reduced.urdf"  # under the package's robots/ folder
TALOS_FOOT_BOX = "talos_data/robots/talos_reduced_box.urdf"  # the feet's collision boxes: the support
# the planar joints of Talos, base to tip: (planar name, URDF joints of the left and right side)
TALOS_CHAIN = (
    ("ankle", ("leg_left_5_joint", "leg_right_5_joint")),
    ("knee", ("leg_left_4_joint", "leg_right_4_joint")),
    ("hip", ("leg_left_3_joint", "leg_right_3_joint")),
    ("torso", ("torso_2_joint",)),
    ("elbow", ("arm_left_4_joint", "arm_right_4_joint")),
)
SIGNS = {"ankle": -1.0, "knee": -1.0, "hip": -1.0, "torso": 1.0, "elbow": 1.0}
# sagittal, but locked: the head moves nothing the problem sees; the wrists' hands (3.4 kg, 0.05 kg m^2
# about the wrist, both sides) are too light for the explicit step: dt = 0.02 s with the 4000 N/m
# hand spring and 3 N m s/rad of damping on them: the first rollout diverged to NaN at once
TALOS_LOCKED_PITCH = ("head_1_joint", "arm_left_7_joint", "arm_right_7_joint")
TALOS_HAND = ("gripper_left_fingertip_1_link", "gripper_left_fingertip_2_link", "gripper_left_fingertip_3_link")
TALOS_SHOULDER = "arm_left_1_joint"
TALOS_GUESS_DEG = (0.0, 0.0, 0.0, 20.0, -90.0)  # the IK's first guess: trunk leant, forearm forward


@dataclass(frozen=True)
class RobotInfo:
    """One entry of the registry: its name, what it is, where it comes from, and where it stands by
    default (``base_distance`` [m], its ankle in front of the human's: the distance at which it holds
    the sitting person's hand with its legs and trunk upright; Talos's forearm reaches 0.48 m from an
    elbow at its trunk's joint, and at 0.5 m it had to lean back 30 deg, its CoM behind its heels)."""

    name: str
    description: str
    source: str
    base_distance: float = DEFAULT_BASE_DISTANCE


REGISTRY = {
    "anthropometric": RobotInfo(
        "anthropometric",
        "the paper's robot: Table I chain of an 80 kg, 1.8 m person (ankle, knee, hip, shoulder, elbow)",
        "generated (pinsts.urdf)",
    ),
    "talos": RobotInfo(
        "talos",
        "PAL Talos humanoid reduced to its sagittal chain, both sides mirrored "
        "(ankle, knee, hip, torso, elbow)",
        f"{PACKAGE}: {TALOS_URDF}",
        0.7,
    ),
}


def check_robot(name: str) -> str:
    """The name if it is a registered robot, else a one-line PinstsError."""
    if name not in REGISTRY:
        raise PinstsError(f"unknown robot {name!r}; choose one of {', '.join(REGISTRY)}")
    return name


def robots_folder() -> str:
    """The installed ``example-robot-data`` package's ``robots/`` folder (found through the package's
    metadata: its files lie under the cmeel prefix); a one-line PinstsError if it is not installed."""
    try:
        dist = importlib.metadata.distribution(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        raise PinstsError(f"the robot needs the {PACKAGE} package, which is not installed") from None
    for f in dist.files or ():
        parts = f.parts
        if "robots" in parts and parts[parts.index("robots") - 1] == PACKAGE:
            return os.fspath(dist.locate_file(os.path.join(*parts[: parts.index("robots") + 1])))
    raise PinstsError(f"the installed {PACKAGE} {dist.version} has no robots/ folder")


def share_folder() -> str:
    """The folder that holds ``example-robot-data/`` (what a URDF's ``package://`` paths resolve in)."""
    return os.path.dirname(os.path.dirname(robots_folder()))


def package_file(relative: str) -> str:
    """The path of a file under the package's ``robots/`` folder; a one-line PinstsError if absent."""
    path = os.path.join(robots_folder(), relative)
    if not os.path.isfile(path):
        raise PinstsError(f"{PACKAGE} has no {relative}")
    return path


def sagittal_joints(model: pin.Model, q: np.ndarray | None = None) -> list[str]:
    """Names of the 1-dof joints whose world axis at ``q`` (default: neutral) is +-y, in model order."""
    data = model.createData()
    q = pin.neutral(model) if q is None else q
    pin.computeJointJacobians(model, data, q)
    names = []
    for j in range(1, model.njoints):
        if model.joints[j].nv != 1:
            continue
        axis = pin.getJointJacobian(model, data, j, pin.LOCAL_WORLD_ALIGNED)[3:, model.joints[j].idx_v]
        if abs(abs(axis[1]) - 1.0) < 1e-9:
            names.append(model.names[j])
    return names


@lru_cache(maxsize=4)
def _source_model(urdf: str) -> pin.Model:
    return pin.buildModelFromUrdf(package_file(urdf))


def talos_source() -> dict:
    """What rebuilds the planar Talos (the solution file's meta ``assistant``): the package, the URDF,
    the planar chain (planar joint -> the URDF joints it stands for), the kept joints of the reduced
    model and the locked configuration (every other joint's angle [rad], the neutral posture)."""
    model = _source_model(TALOS_URDF)
    kept = [name for name in sagittal_joints(model) if name not in TALOS_LOCKED_PITCH]
    chain_joints = [j for _, joints in TALOS_CHAIN for j in joints]
    if sorted(chain_joints) != sorted(n for n in kept if "gripper" not in n):
        raise PinstsError(f"{TALOS_URDF}'s sagittal joints {kept} are not the expected chain {chain_joints}")
    q0 = pin.neutral(model)
    locked = {
        model.names[j]: float(q0[model.joints[j].idx_q])
        for j in range(1, model.njoints)
        if model.names[j] not in chain_joints
    }
    return {
        "name": "talos",
        "package": PACKAGE,
        "urdf": TALOS_URDF,
        "chain": [[name, list(joints)] for name, joints in TALOS_CHAIN],
        "kept_joints": chain_joints,
        "locked": locked,
    }


def reduced_model(source: dict) -> tuple[pin.Model, pin.Model]:
    """The URDF's full model and its reduction to ``source['kept_joints']`` (``pin.buildReducedModel``,
    the others locked at ``source['locked']``)."""
    model = _source_model(source["urdf"])
    q = pin.neutral(model)
    missing = [n for n in [*source["kept_joints"], *source["locked"]] if not model.existJointName(n)]
    if missing:
        raise PinstsError(f"{source['urdf']} has no joint {missing[0]!r}")
    for name, value in source["locked"].items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    lock = [model.getJointId(n) for n in source["locked"]]
    return model, pin.buildReducedModel(model, lock, q)


def _xz(p: np.ndarray) -> np.ndarray:
    return np.array([p[0], 0.0, p[2]])


def _foot_support(origin_x: float) -> tuple[float, float]:
    """(heel, toe) x [m] of the foot relative to ``origin_x`` (world x at the neutral posture): the
    left foot's collision box in ``talos_reduced_box.urdf`` (0.21 m long), read with Pinocchio."""
    path = package_file(TALOS_FOOT_BOX)
    model = pin.buildModelFromUrdf(path)
    geometry = pin.buildGeomFromUrdf(model, path, pin.GeometryType.COLLISION, package_dirs=[share_folder()])
    data, gdata = model.createData(), geometry.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateGeometryPlacements(model, data, geometry, gdata)
    foot = model.getJointId("leg_left_6_joint")
    for k, g in enumerate(geometry.geometryObjects):
        if g.parentJoint == foot and hasattr(g.geometry, "halfSide"):
            x, half = gdata.oMg[k].translation[0], g.geometry.halfSide[0]
            return (x - half - origin_x, x + half - origin_x)
    raise PinstsError(f"{TALOS_FOOT_BOX} has no box on the foot")


@dataclass(frozen=True, eq=False)
class Chain:
    """The planar Talos: its model rooted at the soles and how it maps onto the URDF.

    Attributes
    ----------
    model : pin.Model, 5 revolute joints about y (ankle, knee, hip, torso, elbow), root (both
        feet) fixed at the origin, which lies on the ground under the ankles; frames ``end_effector``
        (between the left gripper's fingertips) and ``shoulder`` (the left arm's first joint)
    source : ``talos_source()``'s dictionary, what rebuilt it
    full : pin.Model, the URDF's whole model (the replay draws it)
    pelvis : pin.SE3, placement of the URDF's root link (the pelvis) in the hip joint's frame
    support : (heel, toe) x [m] of the feet in the chain's frame
    """

    model: pin.Model
    source: dict
    full: pin.Model
    pelvis: pin.SE3
    support: tuple[float, float]

    def full_configuration(self, q: np.ndarray) -> np.ndarray:
        """The URDF model's configuration (full nq,) for planar joint angles q (5,) [rad]: the locked
        joints at their locked values, each planar joint's URDF joints at ``SIGNS`` times its angle."""
        qf = pin.neutral(self.full)
        for name, value in self.source["locked"].items():
            qf[self.full.joints[self.full.getJointId(name)].idx_q] = value
        for k, (name, joints) in enumerate(self.source["chain"]):
            for joint in joints:
                qf[self.full.joints[self.full.getJointId(joint)].idx_q] = SIGNS[name] * q[k]
        return qf

    def pelvis_placement(self, base: pin.SE3, q: np.ndarray) -> pin.SE3:
        """World placement of the URDF's root link at planar angles q (5,), the chain's root at
        ``base``."""
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, q)
        return base * data.oMi[self.model.getJointId("hip")] * self.pelvis


def talos_chain(source: dict | None = None) -> Chain:
    """The planar Talos from ``source`` (``talos_source()`` by default, or a solution file's meta
    ``assistant``)."""
    return _build_chain(source) if source is not None else _default_chain()


@lru_cache(maxsize=1)
def _default_chain() -> Chain:
    return _build_chain(talos_source())


def _build_chain(source: dict) -> Chain:
    """The planar Talos (module docstring) from ``source`` (``talos_source()`` by default, or a
    solution file's meta ``assistant``): the reduced model's bodies at the neutral posture, both sides'
    summed, re-rooted at the soles. Effort limits: the URDF's, twice for a mirrored pair."""
    full, red = reduced_model(source)
    data = red.createData()
    pin.forwardKinematics(red, data, pin.neutral(red))
    pin.updateFramePlacements(red, data)
    chain = [(name, [red.getJointId(j) for j in joints]) for name, joints in source["chain"]]
    names = [name for name, _ in chain]
    if names != [name for name, _ in TALOS_CHAIN]:
        raise PinstsError(f"the Talos chain must be {[n for n, _ in TALOS_CHAIN]}, got {names}")

    def world_inertia(joint_ids) -> pin.Inertia:
        total = pin.Inertia.Zero()
        for j in joint_ids:
            total += data.oMi[j].act(red.inertias[j])
        return total

    ankle = data.oMi[chain[0][1][0]].translation
    sole = data.oMf[red.getFrameId("left_sole_link")].translation
    origin = np.array([ankle[0], 0.0, sole[2]])  # the ground under the ankles
    # the body each planar joint moves, as the reduced model's bodies: the chain runs from the feet up
    # through the pelvis (the reduced model's root, inertias[0]) to the hand
    legs = [j for _, ids in chain[:3] for j in ids]
    bodies = {
        "root": world_inertia(chain[0][1]),  # both feet
        "ankle": world_inertia(chain[1][1]),  # both shanks
        "knee": world_inertia(chain[2][1]),  # both thighs
        "hip": red.inertias[0],  # the pelvis (with what is locked onto it), already in the world frame
        "torso": world_inertia(chain[3][1]),
        "elbow": world_inertia(chain[4][1]),
    }
    if len(legs) != 6:
        raise PinstsError("the Talos chain needs both legs' ankle, knee and hip")
    model = pin.Model()
    model.name = "talos_sagittal"
    placed = {}  # world (x, z) position of each planar joint, relative to origin
    parent, parent_pos = 0, np.zeros(3)
    model.appendBodyToJoint(0, pin.SE3(np.eye(3), -origin).act(bodies["root"]), pin.SE3.Identity())
    effort, lower, upper = [], [], []
    for name, ids in chain:
        pos = _xz(data.oMi[ids[0]].translation) - origin
        j = model.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), pos - parent_pos), name)
        placed[name] = pos
        model.appendBodyToJoint(j, pin.SE3(np.eye(3), -(pos + origin)).act(bodies[name]), pin.SE3.Identity())
        model.addJointFrame(j)
        jm = red.joints[ids[0]]
        lo, hi = red.lowerPositionLimit[jm.idx_q], red.upperPositionLimit[jm.idx_q]
        lo, hi = (lo, hi) if SIGNS[name] > 0 else (-hi, -lo)
        lower.append(lo)
        upper.append(hi)
        effort.append(sum(red.effortLimit[red.joints[i].idx_v] for i in ids))
        parent, parent_pos = j, pos
    hand = np.mean([data.oMf[red.getFrameId(f)].translation for f in TALOS_HAND], axis=0)
    elbow = model.getJointId("elbow")
    model.addFrame(
        pin.Frame("end_effector", elbow, 0, pin.SE3(np.eye(3), _xz(hand) - origin - placed["elbow"]), pin.FrameType.OP_FRAME)
    )
    shoulder = _xz(full_data_translation(full, TALOS_SHOULDER)) - origin
    model.addFrame(
        pin.Frame("shoulder", model.getJointId("torso"), 0, pin.SE3(np.eye(3), shoulder - placed["torso"]), pin.FrameType.OP_FRAME)
    )
    model.lowerPositionLimit = np.array(lower)
    model.upperPositionLimit = np.array(upper)
    model.effortLimit = np.array(effort)
    model.velocityLimit = np.full(model.nv, np.inf)
    pelvis = pin.SE3(np.eye(3), -(placed["hip"] + origin))  # the reduced model's root sits at its origin
    return Chain(model, source, full, pelvis, _foot_support(origin[0]))


def full_data_translation(model: pin.Model, joint: str) -> np.ndarray:
    """World position (3,) [m] of a joint of ``model`` at the neutral posture."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    return data.oMi[model.getJointId(joint)].translation.copy()


@dataclass(frozen=True)
class Reach:
    """How the IK places a robot's end-effector: the joints it moves, those it pulls to 0 in the null
    space (indices into ``joints``) and its first guess [deg]."""

    joints: tuple[int, ...]
    pull: tuple[int, ...]
    guess_deg: tuple[float, ...]


def talos(base_distance: float = DEFAULT_BASE_DISTANCE, damping=ROBOT_DAMPING, source: dict | None = None) -> Agent:
    """The planar Talos standing ``base_distance`` [m] in front of the human, facing it, with joint
    ``damping`` [N m s/rad] (one value or one per joint)."""
    chain = talos_chain(source)
    model = pin.Model(chain.model)
    model.damping = np.broadcast_to(np.asarray(damping, dtype=float), (model.nv,)).copy()
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    p = {n: data.oMf[model.getFrameId(n)].translation for n in ("shoulder", "elbow", "end_effector")}
    arm = float(np.linalg.norm(p["elbow"] - p["shoulder"]) + np.linalg.norm(p["end_effector"] - p["elbow"]))
    return Agent(
        kind="robot",
        anthro=None,
        model=model,
        urdf="",
        tip=model.getFrameId("end_effector"),
        base=robot_base(base_distance),
        name="talos",
        foot=chain.support,
        reach=Reach(joints=(2, 3, 4), pull=(0, 1), guess_deg=TALOS_GUESS_DEG),
        shoulder="shoulder",
        arm_length=arm,
        source=chain.source,
        chain=chain,
    )


def build(name: str, base_distance: float = DEFAULT_BASE_DISTANCE, damping=ROBOT_DAMPING) -> Agent:
    """The registered robot ``name`` standing ``base_distance`` [m] in front of the human."""
    check_robot(name)
    if name == "anthropometric":
        return robot(base_distance, damping=damping)
    return talos(base_distance, damping)


def rebuild(source: dict, base: np.ndarray | None = None, damping=ROBOT_DAMPING) -> Agent:
    """The robot a solution file's meta ``assistant`` names, at its stored base (4, 4)."""
    if source.get("name") != "talos":
        raise PinstsError(f"cannot rebuild robot {source.get('name')!r} from its description")
    agent = talos(DEFAULT_BASE_DISTANCE, damping, source)
    if base is not None:
        agent = replace(agent, base=pin.SE3(np.asarray(base, dtype=float)))
    return agent


def listing() -> list[dict]:
    """Every registered robot: name, description, source, joints and effort limits [N m] (None where
    its package is missing, with the reason)."""
    out = []
    for info in REGISTRY.values():
        entry = {
            "name": info.name,
            "description": info.description,
            "source": info.source,
            "default": info.name == DEFAULT_ROBOT,
            "base_distance": info.base_distance,
        }
        try:
            agent = build(info.name)
            m = agent.model
            entry.update(
                joints=[m.names[j] for j in range(1, m.njoints)],
                effort_limit_N_m=np.round(m.effortLimit, 3).tolist(),
                mass_kg=round(float(sum(i.mass for i in m.inertias)), 3),
                available=True,
            )
        except PinstsError as e:
            entry.update(joints=None, effort_limit_N_m=None, mass_kg=None, available=False, reason=str(e))
        out.append(entry)
    return out
