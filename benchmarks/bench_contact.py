"""The closed chain (``pinsts.contact``, issue 33 part 1): its derivatives, the proximal settings, its
cost beside the penalty coupling's plant, and the loop's drift along 2 s rollouts.

For the 73.5 kg, 1.72 m human sitting, the robot's end-effector on its hand:

- derivatives: relative errors against central differences (step 1e-6) at loaded states of the step
  Jacobians (da/dx, B, dF/dx, dF/du), of Pinocchio's raw ``ddq_dq`` for the 6D weld and for a
  CONTACT_3D point loop between the two chains (the trap);
- the proximal solver: error of a, lambda after k iterations against a converged solve, per mu;
- time per call (Python calls, median of ``--reps`` blocks of 200): ``contact.step`` against
  ``dynamics.step`` of the coupled plant, ``contact.step_derivatives`` against
  ``dynamics.step_derivatives``;
- drift: the largest hand-to-gripper gap [mm] and relative velocity [mm/s] over 100 steps (2 s) of
  gravity torques plus sines of a few N m, with the default Baumgarte gains and without.

Run single-threaded::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_contact.py [--reps 15]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from pinsts.contact import close_loop, closed_chain, step, step_derivatives
from pinsts.dynamics import step as plant_step
from pinsts.dynamics import step_derivatives as plant_step_derivatives
from pinsts.models import coupled_plant, human, robot
from pinsts.tasks.human import sitting_state
from pinsts.tasks.robot import initial_robot_posture

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def numdiff(fun, x, eps=1e-6):
    f0 = np.atleast_1d(fun(x))
    J = np.empty((f0.size, x.size))
    for i in range(x.size):
        h = eps * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        J[:, i] = (fun(xp) - fun(xm)) / (2 * h)
    return J


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def setting():
    h, r = human(73.5, 1.72), robot()
    plant = coupled_plant(h, r, 0.02)
    q_H = sitting_state()[:5]
    data = h.model.createData()
    pin.framesForwardKinematics(h.model, data, q_H)
    q0 = np.r_[q_H, initial_robot_posture(r, data.oMf[h.tip].translation[[0, 2]])]
    return plant, q0


def loaded_states(chain, q0, n, seed=7):
    rng, cd, out = np.random.default_rng(seed), chain.create_data(), []
    while len(out) < n:
        q, v = close_loop(chain, cd, np.r_[q0 + rng.uniform(-0.3, 0.3, 10), 0.0], rng.uniform(-1.5, 1.5, chain.nv))
        x, u = np.r_[q, v], rng.uniform(-60, 60, chain.nu)
        if np.linalg.norm(step(chain, cd, x, u)[1]) > 20.0:
            out.append((x, u))
    return out


def raw_ddq_dq_error(model, constraint, q, v, tau):
    models, datas = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
    models.append(constraint)
    datas.append(constraint.createData())
    data = model.createData()
    pin.initConstraintDynamics(model, data, models, datas)
    prox = pin.ProximalSettings(0.0, 0.0, 1e-8, 3)
    pin.constraintDynamics(model, data, q, v, tau, models, datas, prox)
    pin.computeConstraintDynamicsDerivatives(model, data, models, datas, prox)
    exact = data.ddq_dq.copy()
    fd = numdiff(lambda y: pin.constraintDynamics(model, data, y, v, tau, models, datas, prox).copy(), q)
    return rel(exact, fd)


def derivatives(plant, chain, q0):
    print("== derivatives against central differences (relative, Frobenius), loaded states")
    cd, fd, nv, dt = chain.create_data(), chain.create_data(), chain.nv, chain.dt
    (hand, _), (ee, _) = plant.force_points
    hf, ef = plant.model.frames[hand], plant.model.frames[ee]
    point = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_3D, plant.model, ef.parentJoint, ef.placement, hf.parentJoint, hf.placement,
        pin.ReferenceFrame.LOCAL,
    )
    g = chain.constraint.m_baumgarte_parameters
    point.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(g.Kp, g.Kd))
    I = np.hstack([np.zeros((nv, nv)), np.eye(nv)])
    for i, (x, u) in enumerate(loaded_states(chain, q0, 4)):
        _, F, A, B, F_x, F_u = step_derivatives(chain, cd, x, u)
        A_fd = numdiff(lambda y: step(chain, fd, y, u)[0], x)
        errs = {
            "da/dx": rel((A[nv:] - I) / dt, (A_fd[nv:] - I) / dt),
            "B": rel(B, numdiff(lambda w: step(chain, fd, x, w)[0], u)),
            "dF/dx": rel(F_x, numdiff(lambda y: step(chain, fd, y, u)[1], x)),
            "dF/du": rel(F_u, numdiff(lambda w: step(chain, fd, x, w)[1], u)),
        }
        q, v = x[:nv], x[nv:]
        tau = np.r_[u, 0.0] - chain.damping * v
        errs["weld ddq_dq"] = raw_ddq_dq_error(chain.model, chain.constraint, q, v, tau)
        errs["3D loop ddq_dq"] = raw_ddq_dq_error(plant.model, point, q[:-1], v[:-1], tau[:-1])
        line = "  ".join(f"{k} {e:.1e}" for k, e in errs.items())
        print(f"state {i} |F| {np.linalg.norm(F):5.0f} N |v| {np.abs(v).max():.2f} rad/s: {line}")


def proximal(chain, q0):
    print("== proximal solver: max relative error of (a, lambda) after k iterations, 5 loaded states")
    model = chain.model
    states = loaded_states(chain, q0, 5, seed=5)

    def solve(x, u, mu, k):
        cd = chain.create_data()
        prox = pin.ProximalSettings(0.0, 0.0, mu, k)
        nv = chain.nv
        tau = np.r_[u, 0.0] - chain.damping * x[nv:]
        a = pin.constraintDynamics(model, cd.data, x[:nv], x[nv:], tau, cd.models, cd.datas, prox).copy()
        return a, cd.data.lambda_c[[0, 2, 4]].copy(), prox.relative_residual

    for mu in (0.0, 1e-12, 1e-8, 1e-6, 1e-4, 1e-2):
        row = []
        for k in (1, 2, 3, 5):
            err, res = 0.0, 0.0
            for x, u in states:
                a_ref, l_ref, _ = solve(x, u, 1e-9, 30)
                a, lam, r = solve(x, u, mu, k)
                err = max(err, np.abs(a - a_ref).max() / np.abs(a_ref).max(), np.abs(lam - l_ref).max() / np.abs(l_ref).max())
                res = max(res, r)
            row.append(f"k={k}: {err:.0e} (residual {res:.0e})")
        print(f"mu {mu:.0e}: " + "  ".join(row))


def median_time(fun, reps, n=200):
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(n):
            fun()
        times.append((time.perf_counter() - t0) / n)
    return float(np.median(times))


def timing(plant, chain, q0, reps):
    print(f"== time per call [us], median of {reps} blocks of 200 Python calls, same process")
    (x, u), = loaded_states(chain, q0, 1, seed=2)
    nv = chain.nv
    xp = np.r_[x[: nv - 1], x[nv : 2 * nv - 1]]  # the same state without the grip
    cd, pd = chain.create_data(), plant.create_data()
    up = np.r_[u, step(chain, cd, x, u)[1]]  # the penalty plant given the chain's force
    rows = (
        ("step", lambda: plant_step(plant, pd, xp, up), lambda: step(chain, cd, x, u)),
        ("step derivatives", lambda: plant_step_derivatives(plant, pd, xp, up), lambda: step_derivatives(chain, cd, x, u)),
    )
    for name, penalty, contact in rows:
        tp, tc = median_time(penalty, reps), median_time(contact, reps)
        print(f"{name:17s} dynamics (penalty plant) {tp * 1e6:6.1f}  contact {tc * 1e6:6.1f}  ratio {tc / tp:.2f}")


def drift(plant, chain, q0):
    print("== drift over 100 steps (2 s) from rest: gravity torques + sines of A N m (periods 4 s / k)")
    (hand, _), (ee, _) = plant.force_points
    gains = chain.constraint.m_baumgarte_parameters
    for amp in (1.0, 2.0, 5.0):
        for label, c in (
            (f"Kp {gains.Kp:.0f} Kd {gains.Kd:.0f}", chain),
            ("no stabilisation", closed_chain(plant, q0, kp=0.0, kd=0.0)),
        ):
            cd, data, nv = c.create_data(), plant.create_data(), c.nv
            x, gap, slip, speed = np.r_[q0, 0.0, np.zeros(nv)], 0.0, 0.0, 0.0
            k = np.arange(1, c.nu + 1)
            for t in range(100):
                g = pin.computeGeneralizedGravity(c.model, cd.data, x[:nv])[: c.nu]
                x = step(c, cd, x, g + amp * np.sin(2 * np.pi * t * c.dt * k / 4.0 + k))[0]
                pin.forwardKinematics(plant.model, data, x[: nv - 1], x[nv:-1])
                pin.updateFramePlacements(plant.model, data)
                gap = max(gap, np.linalg.norm(data.oMf[hand].translation - data.oMf[ee].translation))
                dv = pin.getFrameVelocity(plant.model, data, hand, WORLD).linear - pin.getFrameVelocity(plant.model, data, ee, WORLD).linear
                slip, speed = max(slip, np.linalg.norm(dv)), max(speed, np.abs(x[nv:-1]).max())
            print(f"A = {amp:.0f} N m, {label:18s}: gap {gap * 1e3:7.3f} mm  relative velocity {slip * 1e3:7.2f} mm/s  (joints up to {speed:.1f} rad/s)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=15)
    args = parser.parse_args()
    plant, q0 = setting()
    chain = closed_chain(plant, q0)
    print(f"pinocchio {pin.__version__}; grip inertia {chain.grip_inertia} kg m^2; mu {chain.mu}, {chain.max_iter} iterations")
    derivatives(plant, chain, q0)
    proximal(chain, q0)
    timing(plant, chain, q0, args.reps)
    drift(plant, chain, q0)


if __name__ == "__main__":
    main()
