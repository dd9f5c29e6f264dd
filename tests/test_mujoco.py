"""A foreign check of the closed chain (issue 33): MuJoCo's dynamics of the same two agents, the hand
held at the end-effector by MuJoCo's own ``connect`` constraint, against Pinocchio's constrained
dynamics of pinsts' chain, at the knots of a contact plan (``benchmarks/mujoco_chain.py`` builds the
MuJoCo model from the Pinocchio one and compares whole motions too). MuJoCo is a development
dependency (the dev extra)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import mujoco_chain  # noqa: E402

from pinsts.contact import dynamics, hand_force  # noqa: E402


@pytest.fixture(scope="module")
def contact_plan():
    return mujoco_chain.contact_plan(80.0, 1.8, (1.0, 1.0, 1.0), "std")


def worst_differences(p, impedance: float) -> tuple[float, float, float]:
    """The largest |a_MuJoCo - a_pinsts| [rad/s^2] and |F_MuJoCo - F_pinsts| [N] over every fifth knot of
    the plan, and the largest |a| there, with MuJoCo's constraint of impedance ``impedance``."""
    plant = p.robot_ocp.plant
    chain, X, U = plant.chain, p.robot.X, p.robot.U
    m = mujoco_chain.mujoco_model(chain.coupled, impedance=impedance)
    d, cd = mujoco.MjData(m), chain.create_data()
    nv, n = chain.nv, chain.nv - 1
    da, dF, a_max = 0.0, 0.0, 0.0
    for t in range(0, U.shape[0], 5):
        q, v = X[t, :nv], X[t, nv:]
        a, lam = dynamics(chain, cd, q, v, U[t])
        a_mj, F_mj = mujoco_chain.instant(m, d, q[:n], v[:n], U[t] - chain.damping[:n] * v[:n])
        da = max(da, np.abs(a_mj - a[:n]).max())
        dF = max(dF, np.linalg.norm(F_mj - hand_force(cd, lam)))
        a_max = max(a_max, np.abs(a[:n]).max())
    return da, dF, a_max


def test_mujoco_and_pinocchio_give_the_same_accelerations_and_hand_force(contact_plan):
    """To MuJoCo's constraint softness: with impedance d its force leaves a relative 1 - d of the
    constraint unmet, so the differences are ~1e-4 of the accelerations at d = 0.9999 and grow tenfold
    at d = 0.999. A difference of physics (a wrong inertia, axis, lever, base placement or force sign)
    would not scale with 1 - d."""
    assert contact_plan.robot.converged
    da, dF, a_max = worst_differences(contact_plan, 0.9999)
    da_soft, dF_soft, _ = worst_differences(contact_plan, 0.999)
    F = contact_plan.interaction_force()
    assert da < 1e-3 * a_max, f"accelerations {da:.2e} rad/s^2 apart (|a| up to {a_max:.1f})"
    assert dF < 1e-3 * np.linalg.norm(F, axis=1).max(), f"hand forces {dF:.2e} N apart"
    assert 8.0 < da_soft / da < 12.0 and 8.0 < dF_soft / dF < 12.0, (
        f"a tenth of the impedance's gap gives {da_soft / da:.1f}x the accelerations' difference and "
        f"{dF_soft / dF:.1f}x the force's, not 10x: more than MuJoCo's softness differs"
    )
