"""The dynamics layer (docs/design.md): forward dynamics with the world-frame hand force, the discrete
step and its exact Jacobians (eq. 1), frames and the whole-body CoM, each against an independent
computation (Pinocchio's other algorithms, finite differences, or a hand computation)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import assert_numdiff, numdiff, relative_error

from pinsts.anthropometry import FOOT_COM_HEIGHT
from pinsts.dynamics import (
    acceleration,
    center_of_mass,
    external_forces,
    force_torque_derivative,
    frame_jacobian,
    frame_position,
    rollout,
    step,
    step_derivatives,
    trajectory_derivatives,
)

N_SAMPLES = 24
GRAVITY = 9.81
WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(params=["human", "coupled"])
def plant(request, human_plant, coupled_plant):
    return {"human": human_plant, "coupled": coupled_plant}[request.param]


def random_state_control(plant, rng):
    """x (nx,) and u (nu,): angles within +-1.2 rad, speeds +-2 rad/s, torques +-60 N m, force ~100 N."""
    nv = plant.nv
    x = np.concatenate([rng.uniform(-1.2, 1.2, nv), rng.uniform(-2.0, 2.0, nv)])
    F = rng.uniform(-1.0, 1.0, 2)
    F *= rng.uniform(80.0, 150.0) / np.linalg.norm(F)
    u = np.concatenate([rng.uniform(-60.0, 60.0, nv), F])
    return x, u


def generalised_force_torque(plant, data, q, F):
    """sum_i sign_i J_i^T F (nv,), J_i the world (x, z) Jacobian of force point i, from Pinocchio."""
    tau = np.zeros(plant.nv)
    for frame_id, sign in plant.force_points:
        J = pin.computeFrameJacobian(plant.model, data, q, frame_id, WORLD_ALIGNED)
        tau += sign * J[[0, 2]].T @ F
    return tau


def mass_matrix(model, data, q):
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle


# --- forward dynamics ---------------------------------------------------------------------------


def test_aba_with_force_equals_inverse_mass_times_generalised_forces(plant, rng):
    model, data, nv = plant.model, plant.create_data(), plant.nv
    for _ in range(10):
        x, u = random_state_control(plant, rng)
        q, v, tau, F = x[:nv], x[nv:], u[:nv], u[nv:]
        ref_data = model.createData()
        M = mass_matrix(model, ref_data, q)
        nle = pin.nonLinearEffects(model, ref_data, q, v)
        rhs = tau - plant.damping * v + generalised_force_torque(plant, ref_data, q, F) - nle
        expected = np.linalg.solve(M, rhs)
        a = acceleration(plant, data, q, v, u)
        np.testing.assert_allclose(a, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_external_forces_give_the_same_acceleration_through_pin_aba(plant, rng):
    """The world force given to ``pin.aba`` as LOCAL joint wrenches equals its generalised torque J^T F."""
    model, data, nv = plant.model, plant.create_data(), plant.nv
    for _ in range(10):
        x, u = random_state_control(plant, rng)
        q, v = x[:nv], x[nv:]
        pin.forwardKinematics(model, data, q)
        fext = external_forces(plant, data, u[nv:])
        a_fext = pin.aba(model, data, q, v, u[:nv] - plant.damping * v, fext).copy()
        a = acceleration(plant, data, q, v, u)
        np.testing.assert_allclose(a_fext, a, rtol=1e-9, atol=1e-9 * np.abs(a).max())


def test_step_is_semi_implicit_euler(plant, rng):
    data, nv, dt = plant.create_data(), plant.nv, plant.dt
    x, u = random_state_control(plant, rng)
    a = acceleration(plant, data, x[:nv], x[nv:], u)
    v_next = x[nv:] + dt * a
    np.testing.assert_allclose(step(plant, data, x, u), np.concatenate([x[:nv] + dt * v_next, v_next]))


def test_rollout_chains_steps(plant, rng):
    data = plant.create_data()
    x0, _ = random_state_control(plant, rng)
    U = np.array([random_state_control(plant, rng)[1] for _ in range(6)])
    X = rollout(plant, data, x0, U)
    assert X.shape == (7, plant.nx)
    np.testing.assert_array_equal(X[0], x0)
    for t in range(6):
        np.testing.assert_allclose(X[t + 1], step(plant, data, X[t], U[t]), rtol=1e-12, atol=1e-12)


# --- Jacobians of the step ----------------------------------------------------------------------


def test_step_derivatives_agree_with_finite_differences(plant, rng):
    data, fd_data, nv = plant.create_data(), plant.create_data(), plant.nv
    for i in range(N_SAMPLES):
        x, u = random_state_control(plant, rng)
        x_next, A, B = step_derivatives(plant, data, x, u)
        np.testing.assert_allclose(x_next, step(plant, fd_data, x, u), rtol=1e-12, atol=1e-12)
        assert_numdiff(A, lambda y: step(plant, fd_data, y, u), x, rtol=1e-6, label=f"A, sample {i}")
        assert_numdiff(B, lambda w: step(plant, fd_data, x, w), u, rtol=1e-6, label=f"B, sample {i}")
        # the acceleration's own Jacobians, without the identity blocks of the integrator around them
        a_x = (A[nv:] - np.hstack([np.zeros((nv, nv)), np.eye(nv)])) / plant.dt
        a_u = B[nv:] / plant.dt
        acc = lambda y, w: acceleration(plant, fd_data, y[:nv], y[nv:], w)
        assert_numdiff(a_x, lambda y: acc(y, u), x, rtol=1e-6, label=f"da/dx, sample {i}")
        assert_numdiff(a_u, lambda w: acc(x, w), u, rtol=1e-6, label=f"da/du, sample {i}")


def test_trajectory_derivatives_agree_with_finite_differences(plant, rng):
    data, fd_data, T = plant.create_data(), plant.create_data(), N_SAMPLES
    pairs = [random_state_control(plant, rng) for _ in range(T)]
    X = np.array([x for x, _ in pairs] + [pairs[0][0]])  # (T+1, nx); the last state is not used
    U = np.array([u for _, u in pairs])
    A, B = trajectory_derivatives(plant, data, X, U)
    assert A.shape == (T, plant.nx, plant.nx) and B.shape == (T, plant.nx, plant.nu)
    for t in range(T):
        assert_numdiff(A[t], lambda y: step(plant, fd_data, y, U[t]), X[t], rtol=1e-6, label=f"A[{t}]")
        assert_numdiff(B[t], lambda w: step(plant, fd_data, X[t], w), U[t], rtol=1e-6, label=f"B[{t}]")


def test_trajectory_derivatives_equal_step_derivatives(plant, rng):
    data = plant.create_data()
    x0, _ = random_state_control(plant, rng)
    U = np.array([random_state_control(plant, rng)[1] for _ in range(5)])
    X = rollout(plant, data, x0, U)
    A, B = trajectory_derivatives(plant, data, X, U)
    for t in range(5):
        _, A_t, B_t = step_derivatives(plant, data, X[t], U[t])
        np.testing.assert_allclose(A[t], A_t, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(B[t], B_t, rtol=1e-12, atol=1e-12)


def test_world_force_term_matters(plant, rng):
    """Pinocchio's ddq_dq alone (force constant in the joint's local frame) is far from the truth when the
    force is about 100 N, so the derivative tests above would catch a missing world-force term."""
    model, data, fd_data, nv = plant.model, plant.create_data(), plant.create_data(), plant.nv
    errors = []
    for _ in range(5):
        x, u = random_state_control(plant, rng)
        q, v = x[:nv], x[nv:]
        tau_eff = u[:nv] - plant.damping * v + generalised_force_torque(plant, data, q, u[nv:])
        pin.computeABADerivatives(model, data, q, v, tau_eff)
        fd = numdiff(lambda y: acceleration(plant, fd_data, y, v, u), q)
        errors.append(relative_error(data.ddq_dq, fd))
    assert min(errors) > 1e-2, f"plain ddq_dq relative errors {errors}"


def test_force_torque_derivative_is_the_derivative_of_jt_f(plant, rng):
    data = plant.create_data()
    for _ in range(5):
        x, u = random_state_control(plant, rng)
        q, F = x[: plant.nv], u[plant.nv :]
        J = np.array(
            [pin.computeFrameJacobian(plant.model, data, q, f, WORLD_ALIGNED) for f, _ in plant.force_points]
        )
        signed_F = np.array([sign * F for _, sign in plant.force_points])
        dtau_dq = force_torque_derivative(J, signed_F)
        assert_numdiff(
            dtau_dq, lambda y: generalised_force_torque(plant, data, y, F), q, rtol=1e-7, label="d(J^T F)/dq"
        )


# --- physics --------------------------------------------------------------------------------------


def test_gravity_compensation_holds_any_posture_still(plant, rng):
    """With pin.rnea's gravity torques (minus the force's generalised torque) the agents stay still."""
    model, data, nv = plant.model, plant.create_data(), plant.nv
    for q in (np.zeros(nv), rng.uniform(-1.0, 1.0, nv)):
        F = np.array([40.0, -90.0])
        tau = pin.rnea(model, model.createData(), q, np.zeros(nv), np.zeros(nv))
        tau = tau - generalised_force_torque(plant, model.createData(), q, F)
        x0 = np.concatenate([q, np.zeros(nv)])
        X = rollout(plant, data, x0, np.tile(np.concatenate([tau, F]), (50, 1)))
        np.testing.assert_allclose(X, np.tile(x0, (51, 1)), atol=1e-9)


def test_upright_without_torques_stays_upright(human_plant):
    """q = 0 is the straight-up equilibrium: every CoM above its joint, zero gravity torque."""
    nv = human_plant.nv
    X = rollout(human_plant, human_plant.create_data(), np.zeros(2 * nv), np.zeros((50, nv + 2)))
    np.testing.assert_allclose(X, 0.0, atol=1e-12)


def test_gravity_torque_and_inertia_by_hand(human_agent, human_plant, rng):
    """Hand computations on the chain: the ankle's gravity torque is -g sum m_i x_i (x_i the CoM's lever
    from the ankle), the elbow's diagonal inertia is I + m c^2, the ankle's sum_i I_i + m_i d_i^2."""
    model, data, nv = human_plant.model, human_plant.create_data(), human_plant.nv
    segments = human_agent.anthro.segments[1:]
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, nv)
        coms, _ = chain_points(human_agent, q)
        ankle = np.array([0.0, human_agent.anthro.ankle_height])
        levers = coms - ankle
        g = pin.computeGeneralizedGravity(model, data, q)
        assert np.isclose(g[0], -GRAVITY * sum(s.mass * d[0] for s, d in zip(segments, levers)), rtol=1e-9)
        M = mass_matrix(model, data, q)
        forearm = segments[-1]
        assert np.isclose(M[-1, -1], forearm.inertia + forearm.mass * forearm.com**2, rtol=1e-9)
        expected = sum(s.inertia + s.mass * d @ d for s, d in zip(segments, levers))
        assert np.isclose(M[0, 0], expected, rtol=1e-9)


# --- frames and centre of mass --------------------------------------------------------------------


def chain_points(agent, q, base_x=0.0, facing=1.0):
    """World (x, z) of each moving segment's CoM (5, 2) and of the tip (2,), by hand: a segment at
    absolute angle theta (the sum of the joint angles below it) points along (sin theta, cos theta),
    mirrored in x when the agent faces -x."""
    joint = np.array([base_x, agent.anthro.ankle_height])
    theta, coms = 0.0, []
    for seg, q_j in zip(agent.anthro.segments[1:], q):
        theta += q_j
        axis = np.array([facing * np.sin(theta), np.cos(theta)])
        coms.append(joint + seg.com * axis)
        joint = joint + seg.length * axis
    return np.array(coms), joint


def test_hand_position_and_jacobian(human_agent, human_plant, rng):
    data = human_plant.create_data()
    hand = human_agent.tip
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, human_plant.nv)
        np.testing.assert_allclose(
            frame_position(human_plant, data, q, hand), chain_points(human_agent, q)[1]
        )
        J = frame_jacobian(human_plant, data, q, hand)
        assert_numdiff(J, lambda y: frame_position(human_plant, data, y, hand), q, rtol=1e-8, label="hand J")


def test_end_effector_position_and_jacobian_in_the_coupled_plant(robot_agent, coupled_plant, rng):
    data, nh = coupled_plant.create_data(), 5
    (hand, _), (ee, _) = coupled_plant.force_points
    base_x = robot_agent.base.translation[0]
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, coupled_plant.nv)
        _, tip = chain_points(robot_agent, q[nh:], base_x=base_x, facing=-1.0)
        np.testing.assert_allclose(frame_position(coupled_plant, data, q, ee), tip, atol=1e-12)
        for frame in (hand, ee):
            J = frame_jacobian(coupled_plant, data, q, frame)
            assert_numdiff(J, lambda y: frame_position(coupled_plant, data, y, frame), q, rtol=1e-8)
        # each point moves with its own agent's joints only
        assert not frame_jacobian(coupled_plant, data, q, hand)[:, nh:].any()
        assert not frame_jacobian(coupled_plant, data, q, ee)[:, :nh].any()


def test_whole_body_com_by_hand_and_its_jacobian(human_agent, human_plant, rng):
    model, data, anthro = human_plant.model, human_plant.create_data(), human_agent.anthro
    foot = anthro.segment("foot")
    foot_com = np.array([foot.com, FOOT_COM_HEIGHT * anthro.ankle_height])
    masses = np.array([s.mass for s in anthro.segments])
    assert np.isclose(masses.sum(), 0.9136 * anthro.mass)
    for q in (np.zeros(5), np.radians([0.0, -90.0, 90.0, 0.0, 0.0]), rng.uniform(-1.0, 1.0, 5)):
        coms, _ = chain_points(human_agent, q)
        expected = (masses[0] * foot_com + masses[1:] @ coms) / masses.sum()
        com, Jc = center_of_mass(model, data, q)
        np.testing.assert_allclose(com, expected, rtol=1e-12, atol=1e-12)
        assert_numdiff(Jc, lambda y: center_of_mass(model, data, y)[0], q, rtol=1e-8, label="CoM J")


def test_point_velocity_derivative_matches_finite_differences(rng):
    """d(J v)/dq of a frame origin, by the kinematic Hessian identity, against central FD."""
    import pinocchio as pin

    from pinsts.dynamics import point_velocity_derivative
    from pinsts.models import coupled_plant, human, robot

    plant = coupled_plant(human(80.0, 1.8), robot(), 0.02)
    model, data = plant.model, plant.create_data()
    for _ in range(5):
        q, v = rng.uniform(-1.5, 1.5, model.nv), rng.normal(0.0, 2.0, model.nv)
        for frame, _sign in plant.force_points:

            def pdot(qq, frame=frame):
                J = pin.computeFrameJacobian(model, data, qq, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                return J[:3] @ v

            J6 = pin.computeFrameJacobian(model, data, q, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            assert_numdiff(point_velocity_derivative(J6, v), pdot, q, rtol=1e-6, label="d(Jv)/dq")
