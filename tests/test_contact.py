"""The closed chain (issue 33, part 1; ``pinsts.contact``): the human's hand welded to a passive grip joint
at the robot's end-effector, in Pinocchio's constrained dynamics.

Each claim against an independent computation: the step's Jacobians against central differences at
loaded states (and the same check catching Pinocchio 4.1's CONTACT_3D trap), the constraint force
against the free-body relation, each agent's own forward dynamics and statics, the loop held along
a rollout, and bad input refused in one line."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import numdiff, relative_error

from pinsts.contact import (
    _loop_world, close_loop, closed_chain, hand_moment, project, project_derivatives, rollout, step, step_derivatives,
)
from pinsts.dynamics import acceleration
from pinsts.errors import PinstsError
from pinsts.tasks.human import sitting_state
from pinsts.tasks.robot import initial_robot_posture

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# Central differences (step 1e-6) of these maps agree with the analytical derivatives to 1e-10..6e-9
# (measured); 1e-6 leaves a margin of 150 and sits 1e5 below the CONTACT_3D loop's errors (0.18..0.5).
DERIVATIVE_RTOL = 1e-6
TRAP_MIN = 1e-2  # the CONTACT_3D loop's ddq_dq error is at least this at loaded states (measured 0.18..0.43)
GAP_MAX = 1e-4  # m, hand to gripper along a rollout
SLIP_MAX = 1e-3  # m/s, their relative velocity


@pytest.fixture(scope="module")
def q0(human_agent, robot_agent):
    """The coupled posture (10,) [rad]: the human sitting, the robot's end-effector on its hand."""
    q_H = sitting_state()[:5]
    data = human_agent.model.createData()
    pin.framesForwardKinematics(human_agent.model, data, q_H)
    return np.r_[q_H, initial_robot_posture(robot_agent, data.oMf[human_agent.tip].translation[[0, 2]])]


@pytest.fixture(scope="module")
def chain(coupled_plant, q0):
    return closed_chain(coupled_plant, q0)


def loaded_states(chain, q0, n, seed=7):
    """n states (x (nx,), u (nu,)) on the closed chain: postures within 0.3 rad of q0 with the loop closed,
    joint speeds up to 1.5 rad/s made consistent with it, torques up to 60 N m; each with a hand
    force above 20 N (a loaded state)."""
    rng, cd, out = np.random.default_rng(seed), chain.create_data(), []
    while len(out) < n:
        q, v = close_loop(chain, cd, np.r_[q0 + rng.uniform(-0.3, 0.3, q0.size), 0.0], rng.uniform(-1.5, 1.5, chain.nv))
        x, u = np.r_[q, v], rng.uniform(-60.0, 60.0, chain.nu)
        if np.linalg.norm(step(chain, cd, x, u)[1]) > 20.0 and np.abs(v).max() > 0.5:
            out.append((x, u))
    return out


def constraint_acceleration_errors(model, constraint, q, v, tau, mu=1e-8):
    """Relative errors of Pinocchio's ddq_dq, ddq_dv, ddq_dtau from ``computeConstraintDynamicsDerivatives``
    against central differences of ``constraintDynamics`` (one constraint, Baumgarte gains its own)."""
    models = pin.StdVec_RigidConstraintModel()
    models.append(constraint)
    datas = pin.StdVec_RigidConstraintData()
    datas.append(constraint.createData())
    data = model.createData()
    pin.initConstraintDynamics(model, data, models, datas)
    prox = pin.ProximalSettings(0.0, 0.0, mu, 3)

    def a(q_, v_, tau_):
        return pin.constraintDynamics(model, data, q_, v_, tau_, models, datas, prox).copy()

    a(q, v, tau)
    pin.computeConstraintDynamicsDerivatives(model, data, models, datas, prox)
    exact = data.ddq_dq.copy(), data.ddq_dv.copy(), data.ddq_dtau.copy()
    fd = (
        numdiff(lambda y: a(y, v, tau), q),
        numdiff(lambda y: a(q, y, tau), v),
        numdiff(lambda y: a(q, v, y), tau),
    )
    return [relative_error(e, f) for e, f in zip(exact, fd)]


# --- (i) exact Jacobians -------------------------------------------------------------------------


def step_jacobians_by_differences(chain, cd, x, u):
    """Central differences of ``step``: (A, B, dF/dx, dF/du) at (x, u)."""
    return (
        numdiff(lambda y: step(chain, cd, y, u)[0], x),
        numdiff(lambda w: step(chain, cd, x, w)[0], u),
        numdiff(lambda y: step(chain, cd, y, u)[1], x),
        numdiff(lambda w: step(chain, cd, x, w)[1], u),
    )


@pytest.mark.parametrize("integrator", [{}, {"substeps": 2}, {"projection": True}], ids=["euler", "2 sub-steps", "projection"])
def test_step_jacobians_match_central_differences_at_loaded_states(chain, coupled_plant, q0, integrator):
    """The step's exact Jacobians, for one Euler step, two sub-steps (their chain rule) and a step ending
    with the loop's projection (its implicit-function derivatives)."""
    states = loaded_states(chain, q0, 4)
    chain = closed_chain(coupled_plant, q0, **integrator) if integrator else chain
    cd, fd = chain.create_data(), chain.create_data()
    nv, dt = chain.nv, chain.dt
    I = np.hstack([np.zeros((nv, nv)), np.eye(nv)])
    for i, (x, u) in enumerate(states):
        x_next, F, A, B, F_x, F_u = step_derivatives(chain, cd, x, u)
        np.testing.assert_allclose(np.r_[x_next, F], np.r_[step(chain, fd, x, u)], rtol=1e-12, atol=1e-12)
        A_fd, B_fd, F_x_fd, F_u_fd = step_jacobians_by_differences(chain, fd, x, u)
        # the accelerations' part of A (its identity blocks would hide an error of the dynamics)
        for name, exact, ref in (
            ("dv+/dx", (A[nv:] - I) / dt, (A_fd[nv:] - I) / dt),
            ("dq+/dx", A[:nv], A_fd[:nv]),
            ("B", B, B_fd),
            ("dF/dx", F_x, F_x_fd),
            ("dF/du", F_u, F_u_fd),
        ):
            err = relative_error(exact, ref)
            assert err < DERIVATIVE_RTOL, (
                f"state {i}: {name} differs from central differences by {err:.2e} (|F| = {np.linalg.norm(F):.0f} N)"
            )


def test_the_weld_derivatives_hold_where_pinocchios_point_loop_fails(chain, coupled_plant, q0):
    """The same check on Pinocchio's raw derivatives, at the same loaded states: the 6D weld passes, a
    CONTACT_3D point loop between the two chains' hand and end-effector (the obvious model) fails.

    This documents trap (b) of issue 33 (Pinocchio 4.1.0: ``ddq_dq`` of a 3D loop between two joints
    of fixed-base chains is wrong at loaded states) and proves the check strong enough to see it. If
    a future Pinocchio fixes it, this test fails with a message saying so: then the point loop could
    replace the weld and its grip joint (docs/design.md, "The closed chain")."""
    model = coupled_plant.model
    (hand, _), (ee, _) = coupled_plant.force_points
    hand_frame, ee_frame = model.frames[hand], model.frames[ee]
    point = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_3D, model, ee_frame.parentJoint, ee_frame.placement,
        hand_frame.parentJoint, hand_frame.placement, pin.ReferenceFrame.LOCAL,
    )
    gains = chain.constraint.m_baumgarte_parameters
    point.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(gains.Kp, gains.Kd))  # the weld's
    nv, nh = chain.nv, coupled_plant.nv
    trap = []
    for i, (x, u) in enumerate(loaded_states(chain, q0, 3, seed=11)):
        q, v = x[:nv], x[nv:]
        tau = np.r_[u - chain.damping[:-1] * v[:-1], 0.0]
        weld = constraint_acceleration_errors(chain.model, chain.constraint, q, v, tau)
        assert max(weld) < DERIVATIVE_RTOL, f"state {i}: the weld's (ddq_dq, ddq_dv, ddq_dtau) errors {weld}"
        # the same state without the grip: hand and end-effector coincide and move together
        trap.append(constraint_acceleration_errors(model, point, q[:nh], v[:nh], tau[:nh])[0])
    assert min(trap) > TRAP_MIN, (
        f"Pinocchio {pin.__version__}'s CONTACT_3D loop derivatives now agree with central differences "
        f"(ddq_dq relative errors {np.round(trap, 9).tolist()}, were 0.18..0.43 in 4.1.0): the trap is fixed; "
        "the point loop may replace the weld and grip joint (docs/design.md, 'The closed chain')"
    )


# --- (iii) physics -------------------------------------------------------------------------------


def test_the_weld_force_obeys_the_free_body_relation_and_each_agents_own_dynamics(chain, coupled_plant, human_agent, q0):
    """M a + nle = S^T u - b v + J_c^T lam (the chain), and each agent alone under the force: the
    human's own model under its torques, F and the gripper's small moment at its hand (``pin.aba``), the
    coupled plant of the penalty coupling under (u, F) for the robot (``dynamics.acceleration``)."""
    model, cd, nv, nh = chain.model, chain.create_data(), chain.nv, chain.human_nv
    h, data_h, data_c = human_agent.model, human_agent.model.createData(), coupled_plant.create_data()
    for x, u in loaded_states(chain, q0, 3, seed=3):
        q, v = x[:nv], x[nv:]
        x_next, F = step(chain, cd, x, u)
        a = (x_next[nv:] - v) / chain.dt
        lam, My = cd.data.lambda_c.copy(), hand_moment(cd, cd.data.lambda_c)
        ref = model.createData()
        M = pin.crba(model, ref, q)
        M = np.triu(M) + np.triu(M, 1).T
        pin.computeJointJacobians(model, ref, q)
        c = chain.constraint.createData()
        chain.constraint.calc(model, ref, c)
        J_c = chain.constraint.jacobian(model, ref, c)
        tau = np.r_[u, 0.0] - chain.damping * v
        residual = M @ a + pin.nonLinearEffects(model, ref, q, v) - tau - J_c.T @ lam
        assert np.abs(residual).max() < 1e-9 * np.abs(tau).max()
        # the human alone: its torques, F and My at the hand
        J_hand = pin.computeFrameJacobian(h, data_h, q[:nh], human_agent.tip, WORLD)
        tau_H = u[:nh] - h.damping * v[:nh] + J_hand[[0, 2]].T @ F + J_hand[4] * My
        a_H = pin.aba(h, data_h, q[:nh], v[:nh], tau_H)
        np.testing.assert_allclose(a_H, a[:nh], rtol=1e-9, atol=1e-9 * np.abs(a[:nh]).max())
        # the robot: the coupled plant's robot rows under -F at its end-effector, no moment (the grip turns freely)
        a_R = acceleration(coupled_plant, data_c, q[:-1], v[:-1], np.r_[u, F])[nh:]
        np.testing.assert_allclose(a_R, a[nh:-1], rtol=1e-9, atol=1e-9 * np.abs(a[nh:-1]).max())
        # the moment is the gripper's inertia's reaction: -I_g times the hand's angular acceleration (about y)
        assert My == pytest.approx(-chain.grip_inertia * a[:nh].sum(), rel=1e-6)


def test_at_rest_the_chain_holds_what_statics_gives(chain, human_agent, robot_agent, q0):
    """Each agent's gravity torques from ``pin.rnea`` on its own model, plus J^T F0 for a hand load F0
    the robot takes (the human leaning on it): at rest the chain does not move and carries exactly F0;
    with gravity alone it carries nothing."""
    h, r, nh = human_agent, robot_agent, chain.human_nv
    cd = chain.create_data()
    q = close_loop(chain, cd, np.r_[q0, 0.0])[0]  # the posture's own miss of the hand (~1e-10 m) closed
    q_H, q_R = q[:nh], q[nh:-1]
    zero_H, zero_R = np.zeros(nh), np.zeros(r.model.nv)
    g_H = pin.rnea(h.model, h.model.createData(), q_H, zero_H, zero_H)
    g_R = pin.rnea(r.model, r.model.createData(), q_R, zero_R, zero_R)
    J_H = pin.computeFrameJacobian(h.model, h.model.createData(), q_H, h.tip, WORLD)[[0, 2]]
    J_R = pin.computeFrameJacobian(r.model, r.model.createData(), q_R, r.tip, WORLD)[[0, 2]]
    R_base = r.base.rotation[np.ix_([0, 2], [0, 2])]  # the robot's own x-z axes in the world
    x = np.r_[q, np.zeros(chain.nv)]
    for F0 in (np.zeros(2), np.array([40.0, 150.0])):
        # the human needs F0 at its hand to hold still; the robot pushes F0 on it (-F0 on itself)
        u = np.r_[g_H - J_H.T @ F0, g_R + J_R.T @ (R_base.T @ F0)]
        x_next, F = step(chain, cd, x, u)
        a = (x_next[chain.nv :] - x[chain.nv :]) / chain.dt
        assert np.abs(a).max() < 1e-8, f"F0 = {F0}: the chain moves, |a| = {np.abs(a).max():.1e} rad/s^2"
        np.testing.assert_allclose(F, F0, atol=1e-7)


# --- (iv) the loop held along a rollout ----------------------------------------------------------


def hand_and_end_effector(coupled_plant, X):
    """Gap (K,) [m] and relative velocity (K,) [m/s] of the human's hand and the robot's end-effector,
    by Pinocchio's frame kinematics of the coupled model (the grip's coordinate dropped)."""
    model, data = coupled_plant.model, coupled_plant.create_data()
    (hand, _), (ee, _) = coupled_plant.force_points
    nv, gap, slip = model.nv, [], []
    for x in X:
        q, v = x[:nv], x[nv + 1 : 2 * nv + 1]
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        gap.append(np.linalg.norm(data.oMf[hand].translation - data.oMf[ee].translation))
        slip.append(np.linalg.norm(pin.getFrameVelocity(model, data, hand, WORLD).linear - pin.getFrameVelocity(model, data, ee, WORLD).linear))
    return np.array(gap), np.array(slip)


def gravity_and_waves(chain, x, t, amplitude=1.0):
    """Torques (nu,) [N m]: each joint's gravity torque at x, plus a sine of ``amplitude`` per joint."""
    g = pin.computeGeneralizedGravity(chain.model, chain.model.createData(), x[: chain.nv])[: chain.nu]
    k = np.arange(1, chain.nu + 1)
    return g + amplitude * np.sin(2 * np.pi * t * chain.dt * k / 4.0 + k)


@pytest.mark.parametrize("stabilised", [True, False])
def test_a_rollout_keeps_hand_and_gripper_together(chain, coupled_plant, q0, stabilised):
    """100 steps (2 s) of gravity torques and 1 N m waves from rest (joints up to 0.4 rad/s): the hand
    and gripper within 0.1 mm and 1 mm/s (measured 0.022 mm, 0.33 mm/s). Without Baumgarte
    stabilisation the same motion drifts apart (measured 0.28 mm): the gains are what holds it.

    The semi-implicit Euler step cannot hold both at every knot in fast motions: a knot's gap minus dt
    times its relative velocity changes by dt^2/2 gamma per step, gamma the loop's relative centripetal
    acceleration (docs/design.md, "The closed chain")."""
    c = chain if stabilised else closed_chain(coupled_plant, q0, kp=0.0, kd=0.0)
    cd, x = c.create_data(), np.r_[q0, 0.0, np.zeros(c.nv)]
    X = [x]
    for t in range(100):
        x = step(c, cd, x, gravity_and_waves(c, x, t))[0]
        X.append(x)
    gap, slip = hand_and_end_effector(coupled_plant, np.array(X))
    if stabilised:
        assert gap.max() < GAP_MAX, f"hand and gripper {gap.max() * 1e3:.3f} mm apart at step {gap.argmax()}"
        assert slip.max() < SLIP_MAX, f"their relative velocity {slip.max() * 1e3:.2f} mm/s at step {slip.argmax()}"
    else:
        assert gap.max() > GAP_MAX, f"without stabilisation the loop drifts only {gap.max() * 1e3:.3f} mm"


def test_the_projection_is_the_nearest_closed_state_and_its_jacobian_exact(coupled_plant, q0):
    """``project`` from states 1 mm and 0.1 m/s off the loop: hand and gripper together to 1e-12 m and
    1e-12 m/s, the correction along W^-1 J^T (the metric's nearest point: W dq is J^T lam), the human's
    hand not dragged by the grip's turn; and its Jacobian against central differences."""
    chain = closed_chain(coupled_plant, q0, projection=True)
    cd, fd, nv = chain.create_data(), chain.create_data(), chain.nv
    rng = np.random.default_rng(5)
    for x, _ in loaded_states(chain, q0, 3, seed=5):
        x_off = x + np.r_[rng.uniform(-1e-3, 1e-3, nv), rng.uniform(-0.1, 0.1, nv)]
        x_p, P = project_derivatives(chain, cd, x_off)
        np.testing.assert_array_equal(x_p, project(chain, fd, x_off))
        gap, slip = hand_and_gripper(chain, x_p)
        assert gap < 1e-12 and slip < 1e-12, f"after the projection: gap {gap:.1e} m, relative velocity {slip:.1e} m/s"
        assert hand_and_gripper(chain, x_off)[0] > 1e-4  # it was off the loop
        phi, J, _ = _loop_world(chain, cd, x_p[:nv])
        dq = chain.metric * (x_p[:nv] - x_off[:nv])  # W dq = -J^T lam: in the row space of J
        np.testing.assert_allclose(J.T @ np.linalg.lstsq(J.T, dq, rcond=None)[0], dq, atol=1e-9 * np.abs(dq).max())
        err = relative_error(P, numdiff(lambda y: project(chain, fd, y), x_off))
        assert err < DERIVATIVE_RTOL, f"the projection's Jacobian differs from central differences by {err:.1e}"


def hand_and_gripper(chain, x):
    """Gap [m] and relative velocity [m/s] of the chain's gripper and the human's hand at x (nx,)."""
    model, data, nv = chain.model, chain.model.createData(), chain.nv
    pin.forwardKinematics(model, data, x[:nv], x[nv:])
    pin.updateFramePlacements(model, data)
    g, h = chain.gripper, chain.hand
    gap = np.linalg.norm(data.oMf[g].translation - data.oMf[h].translation)
    slip = np.linalg.norm(pin.getFrameVelocity(model, data, g, WORLD).linear - pin.getFrameVelocity(model, data, h, WORLD).linear)
    return gap, slip


@pytest.mark.parametrize("projection", [True, False])
def test_a_fast_motion_holds_the_loop_only_with_the_projection(coupled_plant, q0, projection):
    """40 steps of gravity torques and 20 N m waves (joints beyond 2 rad/s): semi-implicit Euler alone
    leaves a relative velocity ~dt gamma / 2 at the knots (measured above 1 mm/s here), the projected
    step holds hand and gripper within 0.1 mm and 1 mm/s at every knot."""
    chain = closed_chain(coupled_plant, q0, projection=projection)
    cd, x = chain.create_data(), np.r_[q0, 0.0, np.zeros(chain.nv)]
    rows = []
    for t in range(40):
        x = step(chain, cd, x, gravity_and_waves(chain, x, t, 20.0))[0]
        rows.append(hand_and_gripper(chain, x))
    gap, slip = np.array(rows).T
    assert np.abs(x[chain.nv :]).max() > 2.0  # a fast motion
    if projection:
        assert gap.max() < GAP_MAX and slip.max() < SLIP_MAX, f"gap {gap.max():.1e} m, relative velocity {slip.max():.1e} m/s"
    else:
        assert slip.max() > SLIP_MAX, f"Euler alone held the relative velocity to {slip.max() * 1e3:.2f} mm/s"


def test_rollout_is_the_steps(chain, q0):
    cd = chain.create_data()
    x0 = np.r_[q0, 0.0, np.zeros(chain.nv)]
    U = np.array([gravity_and_waves(chain, x0, t, 5.0) for t in range(5)])
    X, F = rollout(chain, cd, x0, U)
    for t in range(5):
        x_next, F_t = step(chain, cd, X[t], U[t])
        np.testing.assert_array_equal(X[t + 1], x_next)
        np.testing.assert_array_equal(F[t], F_t)


# --- (v) bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "call",
    [
        lambda c, cd, x, u: step(c, cd, x[:-1], u),
        lambda c, cd, x, u: step(c, cd, x, np.r_[u, 0.0]),  # a torque on the grip
        lambda c, cd, x, u: step_derivatives(c, cd, x, u[:-1]),
        lambda c, cd, x, u: rollout(c, cd, x, u),  # one control, not (T, nu)
        lambda c, cd, x, u: rollout(c, cd, x, np.zeros((3, c.nu + 2))),
        lambda c, cd, x, u: closed_chain(c.coupled, x[:5]),
        lambda c, cd, x, u: closed_chain(c.coupled, x[: c.nu], grip_inertia=0.0),
        lambda c, cd, x, u: closed_chain(c.coupled, x[: c.nu], substeps=0),
    ],
    ids=["state", "grip torque", "derivatives", "rollout 1d", "rollout width", "posture", "inertia", "substeps"],
)
def test_bad_input_is_a_one_line_error(chain, q0, call):
    cd = chain.create_data()
    x, u = np.r_[q0, 0.0, np.zeros(chain.nv)], np.zeros(chain.nu)
    with pytest.raises(PinstsError) as info:
        call(chain, cd, x, u)
    assert "\n" not in str(info.value) and str(info.value)


def test_a_human_alone_is_not_a_coupled_plant(human_plant):
    with pytest.raises(PinstsError, match="coupled plant"):
        closed_chain(human_plant, np.zeros(5))
