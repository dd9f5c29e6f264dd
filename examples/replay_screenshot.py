"""Screenshot of the replay, rendered by headless Chromium (docs/replay.png is one).

    python examples/replay_screenshot.py [SOLUTION.npz] [--output out/replay.png]

It writes ``out/replay.png`` unless told otherwise: the tracked ``docs/replay.png`` is replaced only
on purpose, with ``--output docs/replay.png``. ``docs/replay_talos.png`` is a Talos solution's
(``pinsts solve --mass 75 --height 1.75 --weights 10,300,30 --robot talos --output out/talos.npz``, then
``python examples/replay_screenshot.py out/talos.npz --output docs/replay_talos.png --wait-ms 650``):
a registry robot is drawn with its own URDF meshes.

With a solution file (e.g. ``out/solution.npz`` from ``make demo``) it shows that one. Without, it
shows a synthetic, kinematic sit-to-stand that no solver produced: the human's joint angles follow a
smooth step from sitting to standing, the robot's end-effector follows the human's hand (damped
least-squares inverse kinematics, legs stiff) and the hand force is a plausible bump of a few hundred
newtons. With a solution file it is ``viz.screenshot(viz.write_html(SOLUTION, HTML), PNG, 1280, 720)``
(``from pinsts import viz``).
"""

from __future__ import annotations

import argparse
import os
import tempfile

import numpy as np
import pinocchio as pin

from pinsts import viz
from pinsts.models import human, robot
from pinsts.solution import Solution, save


def synthetic_solution(T: int = 50, dt: float = 0.02, mass: float = 80.0, height: float = 1.8) -> Solution:
    """A kinematic sit-to-stand of T steps of dt [s] (not dynamically consistent)."""
    h, r = human(mass, height), robot()
    s = np.linspace(0.0, 1.0, T + 1)
    s = 3 * s**2 - 2 * s**3  # smooth step
    sit, stand = np.radians([0, -90, 90, 100, -20]), np.radians([0, 0, 0, 90, 0])
    human_q = (1 - s)[:, None] * sit + s[:, None] * stand
    hd, rd = h.model.createData(), r.model.createData()
    robot_q, q = np.zeros((T + 1, 5)), np.radians([0.0, 0.0, 0.0, 130.0, -40.0])
    W = np.diag([100.0, 100.0, 30.0, 0.1, 0.1])  # the robot reaches with its arm, not its legs
    for i in range(T + 1):
        pin.framesForwardKinematics(h.model, hd, human_q[i])
        target = r.base.actInv(hd.oMf[h.tip].translation)[[0, 2]]
        for _ in range(30):
            pin.framesForwardKinematics(r.model, rd, q)
            J = pin.computeFrameJacobian(r.model, rd, q, r.tip, pin.LOCAL_WORLD_ALIGNED)[[0, 2]]
            e = target - rd.oMf[r.tip].translation[[0, 2]]
            q = q + np.linalg.solve(J.T @ J + 1e-2 * W, J.T @ e)
        robot_q[i] = q
    bump = np.sin(np.pi * s[:-1])
    force = np.stack([40.0 + 60.0 * bump, 120.0 + 260.0 * bump], axis=1)  # N, world (x, z)
    return Solution(
        time=dt * np.arange(T + 1),
        human_q=human_q,
        human_v=np.gradient(human_q, dt, axis=0),
        human_tau=np.zeros((T, 5)),
        force=force,
        mass=mass,
        height=height,
        weights=np.array([1.0, 1.0, 1.0]),
        meta={"method": "synthetic (kinematic, not solved)", "dt": dt},
        robot_q=robot_q,
        robot_v=np.gradient(robot_q, dt, axis=0),
        robot_tau=np.zeros((T, 5)),
        robot_force=force,
        robot_base=r.base.homogeneous,
        executed_human_q=human_q,
        executed_human_v=np.gradient(human_q, dt, axis=0),
        executed_human_tau=np.zeros((T, 5)),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", nargs="?", help="solution file (default: a synthetic motion)")
    parser.add_argument(
        "--output", default=os.path.join("out", "replay.png"), help="PNG to write (default: out/replay.png)"
    )
    parser.add_argument("--wait-ms", type=int, default=900, help="virtual time before the shot [ms]")
    args = parser.parse_args()
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        solution = args.solution or save(os.path.join(tmp, "synthetic.npz"), synthetic_solution())
        html = viz.write_html(solution, os.path.join(tmp, "replay.html"))
        viz.screenshot(html, args.output, 1280, 720, wait_ms=args.wait_ms)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
