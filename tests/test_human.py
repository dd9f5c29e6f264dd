"""The human assistance prediction (eq. 7, issue 3) from the cold start: the human stands, and the
disability weights shift effort from the weak joint to the robot's force."""

from __future__ import annotations

import numpy as np
import pytest
from sts_criteria import assert_stands, rms

from pinsts.models import human
from pinsts.tasks.human import Situation, solve_human


def _solve(mass, height, weights):
    situation = Situation(mass, height, weights)
    ocp, result = solve_human(situation)
    return human(mass, height), ocp, result


@pytest.fixture(scope="module")
def healthy():
    return _solve(80.0, 1.8, (1.0, 1.0, 1.0))


@pytest.fixture(scope="module")
def weak_knee():
    return _solve(80.0, 1.8, (1.0, 1e4, 1.0))


def _check(agent, result, label):
    assert result.converged, (
        f"{label}: {result.status} after {result.iterations} iterations, cost {result.cost:.4g}"
    )
    assert np.isfinite(result.costs).all() and np.all(np.diff(result.costs) <= 1e-9 * result.costs[:-1])
    assert_stands(agent, result.X[:, :5], result.X[:, 5:], label)


def test_standard_subject_stands_from_the_cold_start(healthy):
    agent, ocp, result = healthy
    assert result.costs.shape == (result.iterations + 1,)
    assert result.X.shape == (ocp.T + 1, 10) and result.U.shape == (ocp.T, 7)
    assert np.allclose(result.X[0], ocp.x0)
    _check(agent, result, "80 kg, 1.8 m, R = (1, 1, 1)")


def test_a_weak_knee_moves_effort_to_the_robot(healthy, weak_knee):
    """R_knee = 1e4 against 1: the knee's torque (RMS over the motion) drops and the force rises."""
    _, _, h = healthy
    _, _, w = weak_knee
    knee_h, knee_w = rms(h.U[:, 1]), rms(w.U[:, 1])
    force_h, force_w = rms(h.U[:, 5:]), rms(w.U[:, 5:])
    assert knee_w < knee_h, f"knee torque RMS {knee_w:.1f} N m (R_knee 1e4) vs {knee_h:.1f} N m (R_knee 1)"
    assert force_w > force_h, f"force RMS {force_w:.1f} N (R_knee 1e4) vs {force_h:.1f} N (R_knee 1)"


# --- the full issue-3 grid (slow) ------------------------------------------------------------------

R_SET = [(1.0, 1.0, 1.0), (1e4, 1.0, 1.0), (1.0, 1e4, 1.0), (1.0, 1.0, 1e4)]
CORNERS = [(60.0, 1.6), (60.0, 2.0), (100.0, 1.6), (100.0, 2.0), (80.0, 1.8)]
CORNER_R = [(1.0, 1.0, 1.0), (100.0, 1e4, 1000.0)]
GRID = [(80.0, 1.8, R) for R in R_SET] + [
    (m, h, R) for m, h in CORNERS for R in CORNER_R if (m, h, R) != (80.0, 1.8, R_SET[0])
]


@pytest.mark.slow
@pytest.mark.parametrize(
    "mass, height, weights",
    GRID,
    ids=[f"{m:g}kg-{h:g}m-R{'-'.join(f'{r:g}' for r in R)}" for m, h, R in GRID],
)
def test_grid_stands_from_the_cold_start(mass, height, weights):
    agent, _, result = _solve(mass, height, weights)
    _check(agent, result, f"{mass:g} kg, {height:g} m, R = {weights}")
