"""The closed chain's integrator (issue 33): which step of dt = 0.02 s keeps the human's hand and the
gripper within 0.1 mm and 1 mm/s at every knot along the motions of shipped demonstrations.

For each demonstration (``pinsts/data/demos_exp1.npz``; its human motion from its joint-angle weights,
the robot placed along the hand path by ``tasks.robot.robot_motion_along``), the closed chain is driven
along that motion by computed torques with a PD correction (``u = rnea(q, v, a_ref + Kp (q_ref - q) +
Kd (v_ref - v))`` on the actuated joints; the loop's force takes the rest) and, per integrator:

- the largest hand-to-gripper gap [mm] and relative velocity [mm/s] over the knots (Pinocchio's frame
  kinematics of the chain), and the loop's largest relative centripetal acceleration gamma [m/s^2];
- time per ``contact.step`` and ``contact.step_derivatives`` [us] (median of ``--reps`` blocks of 50).

Integrators: n semi-implicit Euler sub-steps per knot (n = 1, 2, 4, 8; Baumgarte gains 0.4 / h^2,
1 / h of the sub-step h), and one Euler step followed by the loop's projection (``contact.project``).

Run single-threaded::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_chain_integrator.py [--demos 0 7 14] [--reps 7]
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin
from bench_contact import median_time  # a sibling script: benchmarks/ is on the path when run

from pinsts.contact import close_loop, closed_chain, step, step_derivatives
from pinsts.dynamics import finite_difference_motion
from pinsts.library import SHIPPED, load_library
from pinsts.models import coupled_plant
from pinsts.primitives import basis, controls
from pinsts.scene import Scene
from pinsts.tasks.human import HumanTask
from pinsts.tasks.robot import robot_motion_along

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
KP, KD = 100.0, 20.0  # the PD correction's gains [1/s^2, 1/s]
VARIANTS = (("euler", 1, False), ("2 sub-steps", 2, False), ("4 sub-steps", 4, False), ("8 sub-steps", 8, False),
            ("projection", 1, True))


def demo_motion(demo, scene: Scene):
    """The demonstration's plant (coupled, dt), q0 and the reference Q (T+1, 10) [rad]."""
    h, r = scene.human(demo.situation.mass, demo.situation.height), scene.robot()
    task = HumanTask()
    Q_H = controls(basis(task.basis, scene.T + 1, task.n_basis), demo.human_qw)
    Q_R = robot_motion_along(r, h, Q_H)
    return coupled_plant(h, r, scene.dt), np.hstack([Q_H, Q_R])


def loop_kinematics(chain, data, x):
    """Gap [m], relative velocity [m/s] and relative centripetal acceleration [m/s^2] of gripper and hand."""
    model, nv = chain.model, chain.nv
    q, v = x[:nv], x[nv:]
    pin.forwardKinematics(model, data, q, v, np.zeros(nv))
    pin.updateFramePlacements(model, data)
    g, h = chain.gripper, chain.hand
    gap = np.linalg.norm(data.oMf[g].translation - data.oMf[h].translation)
    slip = np.linalg.norm(pin.getFrameVelocity(model, data, g, WORLD).linear - pin.getFrameVelocity(model, data, h, WORLD).linear)
    ag = pin.getFrameClassicalAcceleration(model, data, g, WORLD).linear
    ah = pin.getFrameClassicalAcceleration(model, data, h, WORLD).linear
    return gap, slip, np.linalg.norm(ag - ah)


def drive(chain, Q):
    """Roll the chain along Q (T+1, 10) by computed torques plus PD; returns per-knot gap, slip, gamma
    and the (x, u) of the knot of largest gamma (for timing)."""
    cd, data, nv, nu = chain.create_data(), chain.model.createData(), chain.nv, chain.nu
    V, Acc = finite_difference_motion(Q, chain.dt)
    q, v = close_loop(chain, cd, np.r_[Q[0], 0.0])
    x = np.r_[q, v]
    rows, worst = [loop_kinematics(chain, data, x)], None
    for t in range(len(Acc)):
        q, v = x[:nv], x[nv:]
        a = np.r_[Acc[t] + KP * (Q[t] - q[:nu]) + KD * (V[t] - v[:nu]), 0.0]
        u = pin.rnea(chain.model, data, q, v, a)[:nu] + chain.damping[:nu] * v[:nu]
        x_next = step(chain, cd, x, u)[0]
        rows.append(loop_kinematics(chain, data, x_next))
        if worst is None or rows[-2][2] > worst[0]:
            worst = (rows[-2][2], x.copy(), u)
        x = x_next
    return np.array(rows), worst[1:]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, nargs="+", default=[0, 7, 14])
    parser.add_argument("--reps", type=int, default=7)
    args = parser.parse_args()
    scene, library = Scene(), load_library(SHIPPED[1])
    print(f"pinocchio {pin.__version__}; dt {scene.dt} s; PD correction Kp {KP:g} Kd {KD:g}")
    print(f"{'demo':>4} {'integrator':12s} {'gap max [mm]':>12s} {'slip max [mm/s]':>15s} {'gamma max':>9s} "
          f"{'knots > bound':>13s} {'step [us]':>9s} {'derivs [us]':>11s}")
    for i in args.demos:
        plant, Q = demo_motion(library.demos[i], scene)
        for name, n, proj in VARIANTS:
            chain = closed_chain(plant, Q[0], substeps=n, projection=proj)
            rows, (x, u) = drive(chain, Q)
            cd = chain.create_data()
            ts = median_time(lambda: step(chain, cd, x, u), args.reps, n=50)
            td = median_time(lambda: step_derivatives(chain, cd, x, u), args.reps, n=50)
            bad = int(np.sum((rows[:, 0] > 1e-4) | (rows[:, 1] > 1e-3)))
            print(f"{i:4d} {name:12s} {rows[:, 0].max() * 1e3:12.4f} {rows[:, 1].max() * 1e3:15.3f} "
                  f"{rows[:, 2].max():9.1f} {bad:13d} {ts * 1e6:9.0f} {td * 1e6:11.0f}", flush=True)


if __name__ == "__main__":
    main()
