"""The replay's scene as numbers: colours, sizes, the chair, the force arrow and every knot's placements.

No meshcat here (``replay`` hands these numbers to meshcat): this module is importable and testable
without it.

World frame, z up, metres; a placement is a (4, 4) homogeneous transform. Scene paths are relative to
the viewer's root: ``pinsts/human/visuals/<geometry>``, ``pinsts/robot/visuals/<geometry>`` (pinocchio's
``MeshcatVisualizer`` names them so), ``pinsts/force`` and its parts ``pinsts/force/shaft`` and
``pinsts/force/head``, ``pinsts/chair/<part>``, ``pinsts/ground``.

- The chair's seat lies under the human's thighs in the first frame: seat top at the hip joint minus
  the segment radius, front edge ``CHAIR_FRONT`` of the way from the hip to the knee, a backrest behind
  the trunk.
- The interaction force on the human's hand is an arrow from the hand along the force, ``FORCE_SCALE``
  m per N long (1 m per 500 N). It is the robot problem's ``F'`` (``robot_force``) when the solution has
  it, else the planned ``F*`` (``force``); knot t shows step t's force, the last knot the last step's.
- A simulation's push (``pinsts simulate --perturb push=N``: the meta ``simulation``'s ``push``) is a
  second arrow, ``pinsts/push``, from the trunk's centre of mass along the push while it acts (length 0
  otherwise), at the same scale.
- A robot of the registry (``pinsts.robots``: the solution's meta ``assistant`` names it, e.g. Talos)
  is drawn with its URDF's own visual meshes (``ChainPoses``): its full model posed from the file's
  planar angles (``Chain.full_configuration``), its pelvis where the planar chain puts it
  (``Chain.pelvis_placement``), under the robot's root node at the file's ``robot_base``. The paper's
  robot (no ``assistant`` or ``anthropometric``) is drawn from its generated URDF (``AgentPoses``).
- The scene root is shifted by ``-centre``, so that the point between the agents at mid-height sits at
  meshcat's origin: meshcat 0.3.2's camera orbits the origin and cannot be retargeted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import PinstsError
from ..models import ROBOT_HEIGHT, ROBOT_MASS, human, make_agent
from ..robots import DEFAULT_ROBOT, TALOS_HAND, package_file, rebuild, share_folder
from ..solution import Solution, load

FORCE_SCALE = 1.0 / 500.0  # m per N
HEAD_LENGTH = 0.06  # m, arrow head
SHAFT_RADIUS = 0.012  # arrow shaft, fraction of the body height
HEAD_RADIUS = 0.025  # arrow head's base, fraction of the body height
FORCE_COLOR = 0xD62728  # red
GROUND_COLOR = 0xD9D9D9
GROUND_SIZE = (4.0, 1.5, 0.01)  # m, x y z
GROUND_CENTRE = (0.2, 0.0, -0.005)  # m: its top at z = 0
BACKGROUND_TOP = 0xFFFFFF  # meshcat's default background is blue: it would pass for the human's colour
BACKGROUND_BOTTOM = 0xE6E6E6
CHAIR_COLOR = 0x8C8C8C
CHAIR_FRONT = 0.75  # seat front edge, fraction of the way from the hip to the knee (first frame)
SEGMENT_RADIUS = 0.025  # the URDF's segment radius, fraction of the body height
HOLD_START = 0.5  # s
HOLD_END = 1.0  # s
ROOT = "pinsts"
FORCE = f"{ROOT}/force"
PUSH = f"{ROOT}/push"
PUSH_COLOR = 0x2CA02C  # green
ARROWS = (FORCE, PUSH)


def rgb(color: int) -> tuple[float, float, float]:
    """0xRRGGBB -> (r, g, b), each in [0, 1]."""
    return ((color >> 16 & 255) / 255, (color >> 8 & 255) / 255, (color & 255) / 255)


def translation(x: float, y: float, z: float) -> np.ndarray:
    """The (4, 4) placement that moves by (x, y, z) [m]."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def is_rigid(T: np.ndarray) -> bool:
    """Whether the (4, 4) placement ``T`` is a rotation and a translation (no scale, no mirror)."""
    R = T[:3, :3]
    return bool(np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0)


def rotation_and_scale(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``T`` (4, 4) = ``R @ diag(scale, 1)``: the rigid placement R (4, 4) and the scale (3,) along the
    local axes; a mirror (det < 0) is put on the local y axis (the URDF's ``scale="1 -1 1"``; any axis
    gives the same T)."""
    scale = np.linalg.norm(T[:3, :3], axis=0)
    if np.linalg.det(T[:3, :3]) < 0:
        scale[1] = -scale[1]
    R = T.copy()
    R[:3, :3] = T[:3, :3] / scale
    return R, scale


def arrow_frame(hand: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, float]:
    """Placement (4, 4) of the arrow group (local +y along the force, origin at the hand) and its
    length [m]. ``hand`` (3,) world position [m]; ``force`` (2,) world (Fx, Fz) [N]. A zero force
    points up, with length 0."""
    f = np.array([force[0], 0.0, force[1]])
    norm = float(np.linalg.norm(f))
    d = f / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])
    M = np.eye(4)
    M[:3, 1] = d
    M[:3, 2] = (0.0, 1.0, 0.0)
    M[:3, 0] = np.cross(d, M[:3, 2])
    M[:3, 3] = hand
    return M, norm * FORCE_SCALE


def arrow_parts(length: float) -> dict[str, tuple[list, list]]:
    """Position [m] and scale of the shaft (unit-length cylinder) and head (``HEAD_LENGTH`` cone) in the
    arrow frame, for an arrow ``length`` [m] long: the shaft stretched to the rest of the length, the
    head shrunk uniformly only when the whole arrow is shorter than it."""
    head = min(HEAD_LENGTH, length)
    shaft = max(length - head, 1e-6)
    s = max(head / HEAD_LENGTH, 1e-6)
    return {
        "shaft": ([0.0, shaft / 2, 0.0], [1.0, shaft, 1.0]),
        "head": ([0.0, shaft + head / 2, 0.0], [s, s, s]),
    }


def arrow_placements(hand: np.ndarray, force: np.ndarray, path: str = FORCE) -> dict[str, np.ndarray]:
    """Scene path -> (4, 4) placement of the arrow group ``path`` and its parts (their scale in the
    matrix). ``hand`` (3,) [m], where the arrow starts; ``force`` (2,) world (Fx, Fz) [N]."""
    M, length = arrow_frame(hand, force)
    out = {path: M}
    for part, (pos, scale) in arrow_parts(length).items():
        T = np.diag([*scale, 1.0])
        T[:3, 3] = pos
        out[f"{path}/{part}"] = T
    return out


def push_forces(solution: Solution) -> np.ndarray | None:
    """(T, 2) [N] the push of a simulation file at each step, world (Fx, Fz) (positive ``force_N``
    backwards: world -x), or None for a file without one (meta ``simulation.push``)."""
    sim = solution.meta.get("simulation") if isinstance(solution.meta, dict) else None
    push = sim.get("push") if isinstance(sim, dict) else None
    if not isinstance(push, dict) or not push.get("force_N"):
        return None
    try:
        start, duration, force = float(push["start_s"]), float(push["duration_s"]), float(push["force_N"])
    except (KeyError, TypeError, ValueError):
        raise PinstsError("the simulation's push in the file's meta is not readable (start_s, duration_s, force_N)") from None
    t = np.asarray(solution.time[:-1], dtype=float) - float(solution.time[0])
    on = (t >= start - 1e-9) & (t < start + duration - 1e-9)
    return np.stack([np.where(on, -force, 0.0), np.zeros_like(t)], axis=1)


def trunk_com(agent, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
    """World (3,) [m] of the trunk's centre of mass (the hip joint's body) at the human posture q (5,)."""
    model = agent.model
    data = model.createData() if data is None else data
    pin.forwardKinematics(model, data, q)
    j = model.getJointId("hip")
    return data.oMi[j].act(model.inertias[j].lever)


@dataclass(frozen=True)
class Chair:
    """Boxes of the chair, world frame.

    parts : name -> (size (3,) [m], centre (3,) [m]) of the seat, front leg, back leg and backrest
    back : x [m] of the seat's back edge (the backrest's back)
    """

    parts: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]]
    back: float


def chair(hip: np.ndarray, knee: np.ndarray, height: float) -> Chair:
    """The chair under thighs from ``hip`` to ``knee`` (world positions (3,) [m]) of a person ``height``
    [m] tall: seat top at the hip minus the segment radius (at least 0.1 height), front edge
    ``CHAIR_FRONT`` of the way to the knee, 0.2 height deep at least; seat and legs 0.02 height thick,
    0.25 height wide, a backrest 0.25 height tall."""
    radius = SEGMENT_RADIUS * height
    top = max(hip[2] - radius, 0.1 * height)
    front = hip[0] + CHAIR_FRONT * (knee[0] - hip[0])
    back = min(hip[0] - 2 * radius, front - 0.2 * height)
    thick, width = 0.02 * height, 0.25 * height
    parts = {
        "seat": ((front - back, width, thick), (0.5 * (front + back), 0.0, top - thick / 2)),
        "front_leg": ((thick, width, top - thick), (front - thick / 2, 0.0, (top - thick) / 2)),
        "back_leg": ((thick, width, top - thick), (back + thick / 2, 0.0, (top - thick) / 2)),
        "backrest": ((thick, width, 0.25 * height), (back + thick / 2, 0.0, top + 0.125 * height)),
    }
    return Chair(parts, back)


def scene_centre(chair_back: float, robot_base: np.ndarray | None, height: float) -> np.ndarray:
    """The point (3,) [m] that the scene root's shift brings to meshcat's origin: midway in x between the
    chair's back and the robot's base (0.4 height without a robot), at 0.55 height.
    ``robot_base`` (4, 4) or None."""
    x_max = float(robot_base[0, 3]) if robot_base is not None else 0.4 * height
    return np.array([0.5 * (chair_back + x_max), 0.0, 0.55 * height])


def camera_position(height: float) -> list[float]:
    """The default camera's position in three.js coordinates under meshcat's rotated camera node,
    (x, z, -y) of the world [m]: a side view from -y, the human on the left, the robot on the right."""
    return [0.0, 0.1 * height, 1.05 * height]


class AgentPoses:
    """One agent's visual geometry and its placements at a configuration, on one reused pinocchio data.

    Parameters
    ----------
    agent : a ``pinsts.models.Agent`` (model, urdf, tip frame id)
    root : its scene path, e.g. ``pinsts/human``

    Attributes
    ----------
    model : pin.Model the visuals hang on (the agent's)
    geometry : pinocchio GeometryModel of the URDF's visuals; data, geometry_data : reused by every call
    nodes : scene paths of the visuals, in the geometry model's order
    """

    def __init__(self, agent, root: str):
        self.agent, self.root, self.model = agent, root, agent.model
        self.geometry = pin.buildGeomFromUrdfString(agent.model, agent.urdf, pin.GeometryType.VISUAL)
        self.data = agent.model.createData()
        self.geometry_data = self.geometry.createData()
        self.nodes = [f"{root}/visuals/{g.name}" for g in self.geometry.geometryObjects]

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Scene path -> (4, 4) placement of each visual at joint angles ``q`` (nq,) [rad]."""
        model = self.agent.model
        pin.forwardKinematics(model, self.data, q)
        pin.updateGeometryPlacements(model, self.data, self.geometry, self.geometry_data)
        return {node: self.geometry_data.oMg[k].homogeneous for k, node in enumerate(self.nodes)}

    def tip(self, q: np.ndarray) -> np.ndarray:
        """World position (3,) [m] of the tip frame (the hand, the end-effector) at ``q`` (nq,) [rad]."""
        pin.forwardKinematics(self.agent.model, self.data, q)
        return pin.updateFramePlacement(self.agent.model, self.data, self.agent.tip).translation.copy()

    def joints(self, q: np.ndarray, names: tuple[str, ...]) -> list[np.ndarray]:
        """World positions (3,) [m] of the named joints at ``q`` (nq,) [rad]."""
        model = self.agent.model
        pin.forwardKinematics(model, self.data, q)
        return [self.data.oMi[model.getJointId(name)].translation.copy() for name in names]


class ChainPoses:
    """A registry robot's own URDF visuals (its meshes), posed from its planar chain's angles.

    The visuals hang on the URDF's full model (``Chain.full``, rooted at the pelvis); a knot's planar
    angles q (nr,) [rad] give the full configuration (``Chain.full_configuration``: both sides alike,
    the locked joints at their locked values) and the pelvis's placement in the robot's root frame
    (``Chain.pelvis_placement`` with the root at the identity: the root node carries ``robot_base``).

    Parameters
    ----------
    agent : a ``pinsts.models.Agent`` of the registry (its ``chain`` and ``source`` set)
    root : its scene path, e.g. ``pinsts/robot``

    Attributes
    ----------
    chain : ``robots.Chain``; model : pin.Model, the URDF's full model (the chain's ``full``)
    geometry : pinocchio GeometryModel of the URDF's visuals (meshes resolved in the installed
        ``example-robot-data``); data, geometry_data : reused by every call
    nodes : scene paths of the visuals, in the geometry model's order
    hand_links : the URDF links whose mean position is the planar chain's end-effector
    """

    def __init__(self, agent, root: str):
        self.agent, self.root, self.chain = agent, root, agent.chain
        self.model = self.chain.full
        path = package_file(agent.source["urdf"])
        self.geometry = pin.buildGeomFromUrdf(
            self.model, path, pin.GeometryType.VISUAL, package_dirs=[share_folder()]
        )
        self.data = self.model.createData()
        self.geometry_data = self.geometry.createData()
        self.nodes = [f"{root}/visuals/{g.name}" for g in self.geometry.geometryObjects]
        self._scales = [np.diag([*g.meshScale, 1.0]) for g in self.geometry.geometryObjects]
        self.hand_links = TALOS_HAND

    def _pose(self, q: np.ndarray) -> pin.SE3:
        """Forward kinematics of the full model at the planar angles q (nr,) [rad]; the pelvis's
        placement in the robot's root frame."""
        pin.forwardKinematics(self.model, self.data, self.chain.full_configuration(q))
        return self.chain.pelvis_placement(pin.SE3.Identity(), q)

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Scene path -> (4, 4) placement of each visual in the robot's root frame at planar angles
        ``q`` (nr,) [rad]; a mirrored mesh's scale (the URDF's ``scale="1 -1 1"``) in the matrix, as
        pinocchio's ``MeshcatVisualizer`` does."""
        pelvis = self._pose(q)
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.geometry_data)
        return {
            node: (pelvis * self.geometry_data.oMg[k]).homogeneous @ self._scales[k]
            for k, node in enumerate(self.nodes)
        }

    def tip(self, q: np.ndarray) -> np.ndarray:
        """Position (3,) [m] in the robot's root frame of the gripper (the mean of ``hand_links``, the
        planar end-effector's point before it is projected on the sagittal plane) at ``q`` (nr,) [rad]."""
        pelvis = self._pose(q)
        pin.updateFramePlacements(self.model, self.data)
        points = [self.data.oMf[self.model.getFrameId(link)].translation for link in self.hand_links]
        return pelvis.act(np.mean(points, axis=0))


HUMAN_URDF = "human_description/robots/human.urdf"  # under the package's robots/ folder
# Table I segment -> (the human_description joints at its lower and upper end in pinsts's chain, the
# description's links whose meshes it carries); the foot and the hand hang on the shank's and the
# forearm's scale at the ankle and the wrist
HUMAN_SEGMENTS = {
    "shank": (("left_ankle_Z", "left_knee_Z"), ("left_lowerleg",)),
    "thigh": (("left_knee_Z", "left_hip_Z"), ("left_upperleg",)),
    "trunk": (
        ("left_hip_Z", "left_shoulder_Z"),
        ("middle_pelvis", "middle_abdomen", "middle_thorax", "middle_head"),
    ),
    "upper_arm": (("left_shoulder_Z", "left_elbow_Z"), ("left_upperarm",)),
    "forearm": (("left_elbow_Z", "left_wrist_Z"), ("left_lowerarm",)),
}
HUMAN_ENDS = {
    "foot": ("shank", "left_ankle_Z", "left_foot"),
    "hand": ("forearm", "left_wrist_Z", "left_hand"),
}
# the description's frame (x forward, y up, z to the right) in pinsts's (x forward, y to the left, z up)
DESCRIPTION_TO_PINSTS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


class HumanMeshPoses(AgentPoses):
    """The human drawn with ``example-robot-data``'s ``human_description`` segment meshes (its left side,
    in the sagittal plane) instead of the capsules, each segment's meshes scaled uniformly to its Table I
    length (``pinsts.anthropometry``) and hung on that segment's joint of the planar model.

    For a segment whose ends are the description's joints a (lower in pinsts's chain, e.g. the ankle for
    the shank) and b, at the description's neutral posture: the point a goes to the segment's joint, the
    direction a -> b (in the sagittal plane) to the segment's +z by a turn about y (the arms hang down in
    the description: about half a turn), and every length is scaled by k = L (Table I) / |b - a| (in the
    sagittal plane); the trunk's meshes are centred on the sagittal plane (a at the mid-line). The foot and the hand keep the shank's and
    the forearm's k, at the ankle and at the wrist. Placements carry the meshes' scale in the matrix, as
    ``ChainPoses``'s do. A missing package or mesh is a one-line PinstsError.

    Attributes (besides ``AgentPoses``'s)
    -------------------------------------
    scale : Table I segment -> k
    sources : scene path -> (the description's link, its mesh file)
    ends : scene path -> the mesh-local coordinates (3,) of the description's joints a and b of its
        segment (where the mesh's scaled placement puts the segment's two joints)
    """

    def __init__(self, agent, root: str):
        super().__init__(agent, root)
        path = package_file(HUMAN_URDF)
        hd = pin.buildModelFromUrdf(path)
        try:
            hd_geometry = pin.buildGeomFromUrdf(
                hd, path, pin.GeometryType.VISUAL, package_dirs=[share_folder()]
            )
        except (RuntimeError, ValueError, OSError) as exc:  # a mesh file that the package lacks
            raise PinstsError(f"cannot load {HUMAN_URDF}'s meshes: {str(exc).splitlines()[0]}") from None
        hd_data = hd.createData()
        pin.forwardKinematics(hd, hd_data, pin.neutral(hd))
        point = {name: hd_data.oMi[hd.getJointId(name)].translation for name in hd.names}
        anthro, model = agent.anthro, agent.model
        plan = {}  # description link -> (pinsts joint id, offset in its frame, anchor, rotation, k, ends)
        self.scale = {}
        for segment, ((a, b), links) in HUMAN_SEGMENTS.items():
            anchor = point[a].copy()
            if segment == "trunk":
                anchor[2] = 0.0
            ends = tuple(np.array([p[0], p[1], anchor[2]]) for p in (point[a], point[b]))
            dx, _, dz = DESCRIPTION_TO_PINSTS @ (ends[1] - ends[0])
            R = pin.utils.rotate("y", -np.arctan2(dx, dz)) @ DESCRIPTION_TO_PINSTS
            k = anthro.segment(segment).length / np.hypot(dx, dz)
            joint = model.frames[model.getFrameId(segment)].parentJoint
            self.scale[segment] = k
            for link in links:
                plan[link] = (joint, np.zeros(3), anchor, R, k, ends)
        for end, (segment, a, link) in HUMAN_ENDS.items():
            _, _, _, R, k, _ = plan[HUMAN_SEGMENTS[segment][1][0]]
            if end == "foot":
                joint, offset = 0, model.jointPlacements[model.getJointId("ankle")].translation.copy()
            else:
                joint, offset = (
                    model.getJointId("elbow"),
                    np.array([0.0, 0.0, anthro.segment("forearm").length]),
                )
            plan[link] = (joint, offset, point[a].copy(), R, k, (point[a], point[a]))
        color = np.array(self.geometry.geometryObjects[0].meshColor)  # the capsules' (the generated URDF's)
        self.geometry = pin.GeometryModel()
        self.sources, self.ends = {}, {}
        for g in hd_geometry.geometryObjects:
            link = hd.frames[g.parentFrame].name
            if link not in plan:
                continue
            if not os.path.isfile(g.meshPath):
                raise PinstsError(f"{HUMAN_URDF}'s mesh {os.path.basename(g.meshPath)} is missing")
            joint, offset, anchor, R, k, (pa, pb) = plan[link]
            world = hd_data.oMi[g.parentJoint] * g.placement  # the mesh at the description's neutral posture
            placement = pin.SE3(R @ world.rotation, offset + k * R @ (world.translation - anchor))
            obj = pin.GeometryObject(g)
            obj.parentJoint, obj.parentFrame = joint, 0
            obj.placement = placement
            obj.meshScale = k * np.asarray(g.meshScale)
            obj.meshColor = color
            obj.overrideMaterial = False
            self.geometry.addGeometryObject(obj)
            node = f"{root}/visuals/{obj.name}"
            self.sources[node] = (link, os.path.basename(g.meshPath))
            self.ends[node] = tuple(
                world.rotation.T @ (p - world.translation) / np.asarray(g.meshScale) for p in (pa, pb)
            )
        self.geometry_data = self.geometry.createData()
        self.nodes = [f"{root}/visuals/{g.name}" for g in self.geometry.geometryObjects]
        self._scales = [np.diag([*g.meshScale, 1.0]) for g in self.geometry.geometryObjects]

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Scene path -> (4, 4) placement of each mesh at joint angles ``q`` (nq,) [rad], its scale in the
        matrix."""
        T = super().placements(q)
        return {node: T[node] @ self._scales[k] for k, node in enumerate(self.nodes)}


def robot_poses(solution: Solution, root: str) -> AgentPoses | ChainPoses:
    """The robot's visuals for ``solution``: a registry robot's own meshes (``ChainPoses``) when the
    meta ``assistant`` names one, else the paper's robot from its generated URDF (``AgentPoses``)."""
    assistant = solution.meta.get("assistant") if isinstance(solution.meta, dict) else None
    if isinstance(assistant, dict) and assistant.get("name", DEFAULT_ROBOT) != DEFAULT_ROBOT:
        return ChainPoses(rebuild(assistant, solution.robot_base), root)
    return AgentPoses(make_agent("robot", ROBOT_MASS, ROBOT_HEIGHT), root)


class ReplayScene:
    """What a replay of ``solution`` shows, knot by knot.

    Parameters
    ----------
    solution : a ``Solution`` or the path of a solution file
    human_meshes : draw the human with ``human_description``'s meshes (``HumanMeshPoses``) instead of the
        capsules

    Attributes
    ----------
    solution : Solution
    time : (T+1,) [s] from 0; n_frames : int, T + 1 knots
    dt : float [s], the knots' spacing (meta ``dt``, else the mean of ``time``'s steps)
    human_q : (T+1, 5) [rad], the human shown: as the robot moved it (``executed_human_q``) when the
        solution has a robot, else as planned (``human_q``)
    force : (T, 2) [N], the arrow's force, world (Fx, Fz)
    push : (T, 2) [N], a simulation's push on the trunk (``push_forces``), or None
    agents : ``"human"`` -> AgentPoses (HumanMeshPoses with ``human_meshes``) (and ``"robot"`` -> AgentPoses, or ChainPoses for a registry
        robot: ``robot_poses``)
    robot_base : (4, 4) placement of the robot's root node, or None
    chair : Chair, from the planned first frame (``human_q[0]``)
    centre : (3,) [m], brought to meshcat's origin (``scene_centre``)
    """

    def __init__(self, solution: Solution | str | os.PathLike, human_meshes: bool = False):
        s = self.solution = solution if isinstance(solution, Solution) else load(solution)
        self.time = np.asarray(s.time, dtype=float) - float(s.time[0])
        self.n_frames = len(self.time)
        dt = s.meta.get("dt") if isinstance(s.meta, dict) else None
        self.dt = float(dt) if isinstance(dt, (int, float)) and dt > 0 else float(np.mean(np.diff(self.time)))
        self.human_q = s.executed_human_q if s.has_robot else s.human_q
        self.force = s.robot_force if s.robot_force is not None else s.force
        poses = HumanMeshPoses if human_meshes else AgentPoses
        self.body = human(s.mass, s.height)
        self.agents = {"human": poses(self.body, f"{ROOT}/human")}
        self.push = push_forces(s)
        self.robot_base = None
        if s.has_robot:
            self.agents["robot"] = robot_poses(s, f"{ROOT}/robot")
            self.robot_base = np.asarray(s.robot_base, dtype=float)
        hip, knee = self.agents["human"].joints(s.human_q[0], ("hip", "knee"))
        self.chair = chair(hip, knee, s.height)
        self.centre = scene_centre(self.chair.back, self.robot_base, s.height)

    def placements(self, i: int) -> dict[str, np.ndarray]:
        """Scene path -> (4, 4) placement at knot ``i``: every visual of both agents, then the arrow
        group and its parts (their scale in the matrix)."""
        robot_q = self.solution.robot_q
        qs = {"human": self.human_q[i], "robot": None if robot_q is None else robot_q[i]}
        out = {}
        for name, poses in self.agents.items():
            out.update(poses.placements(qs[name]))
        hand = self.agents["human"].tip(self.human_q[i])
        out.update(arrow_placements(hand, self.force[min(i, self.solution.T - 1)]))
        if self.push is not None:
            push = self.push[min(i, self.solution.T - 1)]
            out.update(arrow_placements(trunk_com(self.body, self.human_q[i]), push, PUSH))
        return out
