"""Shared fixtures: the agents and plants are built per session in fixtures, never at import."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))  # tests/helpers.py


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240607)


@pytest.fixture(scope="session")
def human_agent():
    from pinsts.models import human

    return human(73.5, 1.72)


@pytest.fixture(scope="session")
def robot_agent():
    from pinsts.models import robot

    return robot()


@pytest.fixture(scope="session")
def human_plant(human_agent):
    from pinsts.models import human_plant

    return human_plant(human_agent, 0.02)


@pytest.fixture(scope="session")
def coupled_plant(human_agent, robot_agent):
    from pinsts.models import coupled_plant

    return coupled_plant(human_agent, robot_agent, 0.02)


@pytest.fixture(scope="session")
def contact_setting():
    """(human agent, human OCP, its std solution, the contact robot OCP, the penalty robot OCP) for
    80 kg, 1.8 m, R = (1, 1, 1): the robot problem of both couplings on one prediction."""
    from pinsts.ilqr import solve
    from pinsts.scene import Scene
    from pinsts.situation import Situation
    from pinsts.tasks.human import cold_start, human_problem
    from pinsts.tasks.robot import RobotTask, robot_motion_along, robot_problem

    scene = Scene()
    s = Situation(80.0, 1.8, (1.0, 1.0, 1.0))
    h, r = scene.human(s.mass, s.height), scene.robot()
    hocp = human_problem(s, scene=scene, agent=h)
    hres = solve(hocp, cold_start(hocp))
    Q = robot_motion_along(r, h, hres.X[:, :5])
    contact = robot_problem(h, hocp, hres, RobotTask(coupling="contact"), scene, r=r, robot_motion=Q)
    penalty = robot_problem(h, hocp, hres, RobotTask(), scene, r=r, robot_motion=Q)
    return h, hocp, hres, contact, penalty
