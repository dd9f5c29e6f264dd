"""The neighbour a plan learns from (paper Sections III-C and III-D): one demonstration, seen through
the human task, with what the plan needs of it computed once.

A plan uses its neighbour three times: its warm start (``tasks.human.warm_start``: another body's
weights retargeted along the demonstration's own motion), the human's imitation weight (``plan.Method``:
``lambda_H = kappa_human * c_d``, with c_d the demonstration's emulation cost on its own problem) and
the robot's imitation target (``tasks.robot.imitation_target``: the demonstration's human motion). All
three come from one rollout of the demonstration's weights on its own body and problem (eq. 7), built
on first use and kept. ``Neighbours`` keeps one ``Neighbour`` per demonstration, task and scene, so
that many plans replay each demonstration once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .demonstration import Demonstration
from .ilqr import OCP, Solver
from .models import Agent
from .scene import Scene
from .tasks.human import HumanTask, human_problem, inertial_torques, retarget, same_body
from .tasks.robot import robot_motion_along


@dataclass(frozen=True, eq=False)
class Neighbour:
    """A demonstration on the human ``task``: its body, its own problem (eq. 7), its motion re-simulated
    from its weights and that motion's emulation cost c_d, each computed on first use, once.

    Attributes
    ----------
    demo : the demonstration
    task : the human task it is replayed on (the plan's)
    scene : the scene it is replayed on (the plan's)
    body : its human (``Scene.human`` of its mass and height: the scene's joint damping)
    problem : its own human problem (``tasks.human.human_problem``)
    X : (T+1, 10) its states [q, v] [rad, rad/s] under its weights
    U : (T, 7) its applied controls [tau, F] [N m, N]
    Q : (T+1, 5) its joint angles [rad];  F : (T, 2) its hand force [N], world frame
    cost : c_d, the emulation cost of X, U (``Solver.emulation_cost`` of its weights), or the
        demonstration's own ``cost`` when it has one (a predicted demonstration)
    """

    demo: Demonstration
    task: HumanTask
    scene: Scene = Scene()

    @cached_property
    def body(self) -> Agent:
        s = self.demo.situation
        return self.scene.human(s.mass, s.height)

    @cached_property
    def problem(self) -> OCP:
        return human_problem(self.demo.situation, self.task, self.scene, agent=self.body)

    @cached_property
    def _evaluation(self):
        """The one rollout of its weights on its problem, with its cost (``Solver.evaluate``)."""
        return Solver(self.problem).evaluate(self.demo.human_w)

    @property
    def X(self) -> np.ndarray:
        return self._evaluation.X

    @property
    def U(self) -> np.ndarray:
        return self._evaluation.U

    @property
    def Q(self) -> np.ndarray:
        return self.X[:, self.problem.plant.layout.human_q]

    @property
    def F(self) -> np.ndarray:
        return self.U[:, self.problem.plant.layout.force]

    @cached_property
    def torques(self) -> np.ndarray:
        """(T, 5) its body's inertial torques along its motion (``tasks.human.inertial_torques``) [N m]:
        what a warm start for another body is corrected from."""
        return inertial_torques(self.body, self.Q, self.problem.plant.dt, self.F)

    @cached_property
    def robot_motion(self) -> np.ndarray:
        """(T+1, nr) the scene's robot's planned motion along its human motion
        (``tasks.robot.robot_motion_along``) [rad]: what the robot's imitation target is measured from."""
        return robot_motion_along(self.scene.robot(), self.body, self.Q)

    @property
    def cost(self) -> float:
        """c_d: the demonstration's own (``Demonstration.cost``) if it has one, else its replay's."""
        return self._evaluation.cost if self.demo.cost is None else self.demo.cost

    def warm_start(self, ocp: OCP, agent: Agent) -> np.ndarray:
        """Its weights as a warm start (nw,) for ``ocp`` of body ``agent`` (``tasks.human.warm_start``):
        as they are for its own body, else retargeted along its motion (replayed only then)."""
        w = np.array(self.demo.human_w, dtype=float)
        if same_body(self.demo.situation, agent):
            return w
        return retarget(ocp, w, self.body, self.Q, self.F, agent, self.torques)


class Neighbours:
    """The ``Neighbour`` of each demonstration seen so far, one per (demonstration, human task,
    scene): what every plan learning from the same demonstrations shares (each one replayed once).

    A demonstration is keyed by its identity (demonstrations compare by identity, ``eq=False``); the
    kept ``Neighbour`` holds it, so that no other demonstration takes its ``id`` while it is kept.
    """

    def __init__(self):
        self._kept: dict = {}

    def get(self, demo: Demonstration, human_task: HumanTask, scene: Scene) -> Neighbour:
        """``demo`` on ``human_task`` and ``scene``: made on the first request, then the same one."""
        key = (id(demo), human_task, scene)
        if key not in self._kept:
            self._kept[key] = Neighbour(demo, human_task, scene)
        return self._kept[key]

    def __len__(self) -> int:
        return len(self._kept)
