"""A foreign check of the closed chain (issue 33): the contact plan's two agents rebuilt in MuJoCo, with
the hand held at the robot's end-effector by MuJoCo's own equality constraint (``connect``: a point
shared by two bodies, free to turn, as the grip), and pinsts' physics compared with MuJoCo's.

MuJoCo is a development dependency only (``pip install mujoco``; the dev extra has it). The model is
built with MuJoCo's ``MjSpec`` API from the Pinocchio model of the two chains (the coupled plant,
``models.coupled_plant``): one body per joint, at the joint's placement, with its hinge axis and the
Pinocchio body's mass, centre of mass and inertia; a site at the hand and one at the end-effector;
the ``connect`` between the two sites. No URDF or XML is written.

Three comparisons along a contact plan (by default 80 kg, 1.8 m, R = (10, 300, 30), ``combined``):

1. *The same instant* (also ``tests/test_mujoco.py``): at each knot of the plan, MuJoCo's joint
   accelerations (``mj_forward`` with the plan's torques as ``qfrc_applied``) and the constraint's force
   on the hand against Pinocchio's constrained dynamics of the chain (``contact.dynamics``). They differ
   by MuJoCo's constraint softness (impedance 0.9999: a relative 1e-4).
2. *One step*: from each knot, one MuJoCo step of the plan's dt (its Euler is semi-implicit, as pinsts')
   against the plan's next knot: they differ by pinsts' projection onto the loop (MuJoCo's constraint
   drifts and is pulled back by its reference acceleration instead).
3. *Open loop*: MuJoCo integrates the plan's torques from its start, at dt and at 1 ms. Nothing feeds
   back the person's state, so after seat-off the two motions part as two integrators' of an unstable
   system do; the first half second says how close they start.

    python benchmarks/mujoco_chain.py          (about a minute: the plan runs on the Python path)
"""

from __future__ import annotations

import argparse
import sys

import mujoco
import numpy as np
import pinocchio as pin

AXES = {"RX": (1.0, 0.0, 0.0), "RY": (0.0, 1.0, 0.0), "RZ": (0.0, 0.0, 1.0)}
HARD_SOLREF = (0.002, 1.0)  # [s, -]: the constraint's time constant and damping ratio (2 steps of 1 ms)
IMPEDANCE = 0.9999  # MuJoCo's largest: the constraint nearly rigid (its force leaves a relative 1 - d unmet)


def _hinge_axis(joint) -> tuple[float, float, float]:
    name = joint.shortname().removeprefix("JointModel")
    if name not in AXES:
        raise ValueError(f"a MuJoCo twin needs revolute joints about x, y or z, not {joint.shortname()}")
    return AXES[name]


def mujoco_model(plant, timestep: float = 1e-3, impedance: float = IMPEDANCE) -> mujoco.MjModel:
    """MuJoCo's twin of the coupled plant ``plant`` (``models.coupled_plant``: both agents' joints, the
    hand and end-effector frames ``plant.force_points``), the hand held at the end-effector by a
    ``connect`` constraint. Joint damping 0 (the callers pass ``-b v`` with the torques), no contacts, no
    joint limits; Euler integration at ``timestep`` [s]; the constraint's impedance ``impedance`` (MuJoCo's
    ``solimp``, constant over the gap)."""
    model = plant.model
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep
    spec.option.gravity = np.array(model.gravity.linear)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    bodies = {0: spec.worldbody}
    for j in range(1, model.njoints):
        M, I = model.jointPlacements[j], model.inertias[j]
        body = bodies[model.parents[j]].add_body(
            name=model.names[j], pos=M.translation, quat=pin.Quaternion(M.rotation).coeffs()[[3, 0, 1, 2]]
        )
        body.explicitinertial = True
        body.mass, body.ipos = I.mass, I.lever
        Ic = I.inertia
        body.fullinertia = [Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2], Ic[1, 2]]
        body.add_joint(name=model.names[j], type=mujoco.mjtJoint.mjJNT_HINGE, axis=_hinge_axis(model.joints[j]))
        bodies[j] = body
    sites = []
    for frame_id, _ in plant.force_points:
        f = model.frames[frame_id]
        bodies[f.parentJoint].add_site(name=f.name, pos=f.placement.translation)
        sites.append(f.name)
    spec.add_equality(
        type=mujoco.mjtEq.mjEQ_CONNECT, objtype=mujoco.mjtObj.mjOBJ_SITE, name1=sites[1], name2=sites[0],
        solref=HARD_SOLREF, solimp=(impedance, impedance, 0.001, 0.5, 2.0),
    )
    return spec.compile()


def instant(m: mujoco.MjModel, d: mujoco.MjData, q: np.ndarray, v: np.ndarray, tau: np.ndarray):
    """MuJoCo's joint accelerations (nv,) [rad/s^2] and the constraint's force on the hand, world (x, z)
    [N], at q, v (nv,) under the generalised torques tau (nv,) [N m] (damping included by the caller)."""
    d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q, v, tau
    mujoco.mj_forward(m, d)
    # efc_force of the connect: the force on body1 (the robot's end-effector) in world axes; the hand feels -f
    f_robot = np.array(d.efc_force[:3])
    return d.qacc.copy(), -f_robot[[0, 2]]


def resimulate(m: mujoco.MjModel, q0: np.ndarray, v0: np.ndarray, TAU: np.ndarray, damping: np.ndarray, dt: float):
    """MuJoCo's motion under the torques TAU (T, nv) [N m], each held for dt [s], from q0, v0: the joint
    angles (T+1, nv) at the knots and the hand force (T, 2) [N], its mean over each step."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = q0, v0
    n = int(round(dt / m.opt.timestep))
    Q, F = [q0.copy()], []
    for tau in TAU:
        f = np.zeros(2)
        for _ in range(n):
            d.qfrc_applied[:] = tau - damping * d.qvel
            mujoco.mj_step(m, d)
            f += -np.array(d.efc_force[:3])[[0, 2]] / n
        Q.append(d.qpos.copy())
        F.append(f)
    return np.array(Q), np.array(F)


def contact_plan(mass: float, height: float, weights, method: str = "combined"):
    """A plan with the contact coupling (the shipped library for ``combined``)."""
    from pinsts.library import default_library, load_library
    from pinsts.plan import plan
    from pinsts.situation import Situation
    from pinsts.tasks.robot import RobotTask

    s = Situation(mass, height, tuple(weights))
    predictor = None if method == "std" else load_library(default_library(s)).predictor()
    return plan(s, method, predictor, robot_task=RobotTask(coupling="contact"))


def compare(p) -> dict:
    """Both comparisons (module docstring) along the contact plan ``p``."""
    from pinsts.contact import dynamics, hand_force

    plant = p.robot_ocp.plant  # the ChainPlant; its chain's coupled plant is MuJoCo's model
    chain, X, U = plant.chain, p.robot.X, p.robot.U
    m = mujoco_model(chain.coupled)
    d, cd = mujoco.MjData(m), chain.create_data()
    nv, n = chain.nv, chain.nv - 1  # n: the two agents' joints (MuJoCo has no grip joint)
    b = chain.damping[:n]
    acc_err, force_err, scale = [], [], []
    for t in range(U.shape[0]):
        q, v = X[t, :nv], X[t, nv:]
        a, lam = dynamics(chain, cd, q, v, U[t])
        a_mj, F_mj = instant(m, d, q[:n], v[:n], U[t] - b * v[:n])
        acc_err.append(np.abs(a_mj - a[:n]).max())
        scale.append(np.abs(a[:n]).max())
        force_err.append(np.linalg.norm(F_mj - hand_force(cd, lam)))
    one = mujoco_model(chain.coupled, plant.dt)
    d1 = mujoco.MjData(one)
    step_q, step_v = [], []
    for t in range(U.shape[0]):
        d1.qpos[:], d1.qvel[:] = X[t, :n], X[t, nv : nv + n]
        d1.qfrc_applied[:] = U[t] - b * X[t, nv : nv + n]
        mujoco.mj_step(one, d1)
        step_q.append(np.abs(d1.qpos - X[t + 1, :n]).max())
        step_v.append(np.abs(d1.qvel - X[t + 1, nv : nv + n]).max())
    nh, half = chain.human_nv, int(round(0.5 / plant.dt)) + 1
    F_plan = plant.force(plant.create_data(), X[:-1], U)
    out = {
        "instant_acc_err_max": float(np.max(acc_err)),
        "instant_acc_scale_max": float(np.max(scale)),
        "instant_force_err_max_N": float(np.max(force_err)),
        "force_peak_N": float(np.linalg.norm(F_plan, axis=1).max()),
        "step_q_err_max_rad": float(np.max(step_q)),
        "step_v_err_max": float(np.max(step_v)),
        "step_q_err_median_rad": float(np.median(step_q)),
    }
    for name, model in (("dt", one), ("1ms", m)):
        Q, F = resimulate(model, X[0, :n], X[0, nv : nv + n], U, b, plant.dt)
        out[f"open_loop_{name}_half_s_deg"] = float(np.degrees(np.abs(Q[:half, :nh] - X[:half, :nh]).max()))
        out[f"open_loop_{name}_2s_deg"] = float(np.degrees(np.abs(Q[:, :nh] - X[:, :nh]).max()))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mass", type=float, default=80.0)
    parser.add_argument("--height", type=float, default=1.8)
    parser.add_argument("--weights", default="10,300,30")
    parser.add_argument("--method", default="combined")
    args = parser.parse_args(argv)
    weights = tuple(float(w) for w in args.weights.split(","))
    p = contact_plan(args.mass, args.height, weights, args.method)
    print(f"contact plan {args.mass:g} kg {args.height:g} m R = {weights} ({args.method}): robot {p.robot.iterations} "
          f"iterations, {p.robot.status}; holds: {p.outcome.ok}")
    r = compare(p)
    print(f"1. same instant, every knot: |a_MuJoCo - a_pinsts| <= {r['instant_acc_err_max']:.2e} rad/s^2 "
          f"(|a| up to {r['instant_acc_scale_max']:.1f}); |F_MuJoCo - F_pinsts| <= {r['instant_force_err_max_N']:.2e} N "
          f"(|F| up to {r['force_peak_N']:.0f} N)")
    print(f"2. one step of {p.robot_ocp.plant.dt:g} s from every knot: joints apart by at most "
          f"{r['step_q_err_max_rad']:.2e} rad (median {r['step_q_err_median_rad']:.2e}), speeds {r['step_v_err_max']:.2e} rad/s")
    print(f"3. open loop from the start: the person's joints apart by at most {r['open_loop_dt_half_s_deg']:.2f} deg "
          f"over the first 0.5 s at dt ({r['open_loop_1ms_half_s_deg']:.2f} deg at 1 ms), "
          f"{r['open_loop_dt_2s_deg']:.0f} deg over 2 s ({r['open_loop_1ms_2s_deg']:.0f} at 1 ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
