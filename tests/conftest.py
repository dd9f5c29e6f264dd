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
