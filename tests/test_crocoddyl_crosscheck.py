"""Crocoddyl reproduces pinsts' dynamics: an independent check of the plant and its integrator (issue 7).

The pinsts plant is rebuilt in Crocoddyl (``pinsts/refine/models.py``: the hand force through a
custom actuation model ``tau - b v + J^T F``); Crocoddyl's rollout of pinsts controls must reproduce
pinsts' states, and its ``Fx, Fu`` pinsts' ``A, B``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

crocoddyl = pytest.importorskip("crocoddyl")

from pinsts.dynamics import (
    center_of_mass,
    rollout,
    trajectory_derivatives,
)
from pinsts.models import coupled_plant, human, human_plant, robot
from pinsts.refine.models import (
    ActuationModelForce,
    com_bounds_for_crocoddyl,
    croco_derivatives,
    croco_rollout,
    free_fwd_dynamics,
    shooting_problem,
)

T = 50
DT = 0.02


@pytest.fixture(scope="module")
def plants():
    h = human(80.0, 1.8)
    return {"human": human_plant(h, DT), "coupled": coupled_plant(h, robot(), DT)}


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def _controls(plant, x0: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Controls U (T, nu): gravity compensation, a PD hold of the initial posture scaled by the mass
    matrix (5 rad/s, critically damped) and random torques (std 5 N m), computed along pinsts' own
    closed-loop motion, with random forces (std 100 N).

    Replayed open loop, they keep the motion moderate (the feedback only shapes the sequence).
    """
    nv, data = plant.nv, plant.create_data()
    F = rng.normal(0.0, 100.0, (T, 2))
    noise = rng.normal(0.0, 5.0, (T, nv))
    U = np.empty((T, plant.nu))
    x = x0.copy()
    for t in range(T):
        q, v = x[:nv], x[nv:]
        M = pin.crba(plant.model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        tau = pin.computeGeneralizedGravity(plant.model, data, q) + M @ (25.0 * (x0[:nv] - q) - 10.0 * v)
        U[t] = np.concatenate([tau + noise[t], F[t]])
        x = rollout(plant, data, x, U[t : t + 1])[1]
    return U


def _start(plant, rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([rng.uniform(-0.5, 0.5, plant.nv), rng.uniform(-0.5, 0.5, plant.nv)])


@pytest.mark.parametrize("name", ["human", "coupled"])
def test_crocoddyl_rollout_reproduces_pinsts_states(plants, rng, name):
    plant = plants[name]
    x0 = _start(plant, rng)
    U = _controls(plant, x0, rng)
    X = rollout(plant, plant.create_data(), x0, U)
    assert np.abs(X[:, plant.nv :]).max() < 20.0, "motion should stay moderate"
    Xc = croco_rollout(shooting_problem(plant, x0, T), U)
    err = np.abs(Xc - X).max()
    assert err < 1e-8, f"{name}: max |X_croco - X_pinsts| = {err:.3e}"


@pytest.mark.parametrize("name", ["human", "coupled"])
def test_crocoddyl_Fx_Fu_equal_pinsts_A_B(plants, rng, name):
    plant = plants[name]
    x0 = _start(plant, rng)
    U = _controls(plant, x0, rng)
    X = rollout(plant, plant.create_data(), x0, U)
    A, B = trajectory_derivatives(plant, plant.create_data(), X[:-1], U)
    Fx, Fu = croco_derivatives(shooting_problem(plant, x0, T), X, U)
    assert np.abs(Fx - A).max() < 1e-8, f"{name}: max |Fx - A| = {np.abs(Fx - A).max():.3e}"
    assert np.abs(Fu - B).max() < 1e-8, f"{name}: max |Fu - B| = {np.abs(Fu - B).max():.3e}"


def test_crocoddyl_euler_is_semi_implicit(plants, rng):
    plant = plants["human"]
    nv = plant.nv
    model = shooting_problem(plant, np.zeros(plant.nx), 1).runningModels[0]
    data = model.createData()
    x, u = _start(plant, rng), np.concatenate([rng.normal(0, 20, nv), rng.normal(0, 100, 2)])
    model.calc(data, x, u)
    a = data.differential.xout
    v_next = x[nv:] + DT * a
    np.testing.assert_allclose(data.xnext, np.concatenate([x[:nv] + DT * v_next, v_next]), rtol=0, atol=1e-12)


def _central_diff(fn, z: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Jacobian of fn at z by central differences, step eps * max(1, |z_i|)."""
    cols = []
    for i in range(z.size):
        h = eps * max(1.0, abs(z[i]))
        dz = np.zeros_like(z)
        dz[i] = h
        cols.append((fn(z + dz) - fn(z - dz)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("name", ["human", "coupled"])
def test_force_actuation_derivatives_match_finite_differences(plants, rng, name):
    plant = plants[name]
    state = crocoddyl.StateMultibody(plant.model)
    act = ActuationModelForce(state, plant)
    data = act.createData()
    for _ in range(5):
        x = _start(plant, rng)
        u = np.concatenate([rng.normal(0, 20, plant.nv), rng.normal(0, 100, 2)])

        def tau_x(z, u=u):
            act.calc(data, z, u)
            return data.tau.copy()

        def tau_u(w, x=x):
            act.calc(data, x, w)
            return data.tau.copy()

        num_x, num_u = _central_diff(tau_x, x), _central_diff(tau_u, u)
        act.calc(data, x, u)
        act.calcDiff(data, x, u)
        res_x = np.abs(data.dtau_dx - num_x).max()
        res_u = np.abs(data.dtau_du - num_u).max()
        assert res_x < 1e-6 * max(1.0, np.abs(num_x).max()), f"dtau_dx residual {res_x:.3e}"
        assert res_u < 1e-6 * max(1.0, np.abs(num_u).max()), f"dtau_du residual {res_u:.3e}"
        assert np.abs(data.dtau_dx[:, : plant.nv]).max() > 1.0, "the world-force term should be exercised"


def test_crocoddyl_com_residual_maps_to_pinsts_whole_body_com(plants, rng):
    """Crocoddyl's CoM leaves out the fixed root link; ``com_bounds_for_crocoddyl`` maps a box on the
    whole-body CoM x (pinsts) to one on Crocoddyl's, the hinge rescaled by sqrt(weight_scale)."""
    plant = plants["human"]
    nv = plant.nv
    state = crocoddyl.StateMultibody(plant.model)
    act = ActuationModelForce(state, plant)
    residual = crocoddyl.ResidualModelCoMPosition(state, np.zeros(3), plant.nu)
    costs = crocoddyl.CostModelSum(state, plant.nu)
    costs.addCost("com", crocoddyl.CostModelResidual(state, residual), 1.0)
    dam = free_fwd_dynamics(state, act, costs)
    dd = dam.createData()
    lb, ub = -0.05, 0.15
    lb_m, ub_m, scale = com_bounds_for_crocoddyl(plant.model, lb, ub)
    for _ in range(3):
        x = _start(plant, rng)
        dam.calc(dd, x, np.zeros(plant.nu))
        c_croco = dd.costs.costs["com"].residual.r[[0, 2]]
        c_whole, _ = center_of_mass(plant.model, plant.create_data(), x[:nv])
        np.testing.assert_allclose(
            c_croco, pin.centerOfMass(plant.model, plant.create_data(), x[:nv])[[0, 2]]
        )
        for bound, bound_m in ((lb, lb_m), (ub, ub_m)):
            assert np.isclose(c_whole[0] - bound, np.sqrt(scale) * (c_croco[0] - bound_m), atol=1e-12)


@pytest.mark.xfail(
    strict=True,
    reason="crocoddyl 3.2.1 + pin 4.1.0: DifferentialActionModelFreeFwdDynamics' default (ABA) path "
    "drops gravity. When this passes, the armature workaround in pinsts.refine.models.free_fwd_dynamics can go.",
)
def test_canary_crocoddyl_default_aba_path_includes_gravity(plants, rng):
    model = plants["human"].model
    state = crocoddyl.StateMultibody(model)
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
        state, crocoddyl.ActuationModelFull(state), crocoddyl.CostModelSum(state, model.nv)
    )
    dd = dam.createData()
    q, v, tau = rng.uniform(-0.5, 0.5, model.nv), rng.uniform(-0.5, 0.5, model.nv), rng.normal(0, 5, model.nv)
    dam.calc(dd, np.concatenate([q, v]), tau)
    np.testing.assert_allclose(dd.xout, pin.aba(model, model.createData(), q, v, tau), rtol=0, atol=1e-9)
