"""Plan a robot-assisted sit-to-stand for one person through the Python API.

Paper, Section III-B (task definition): first the human assistance prediction (eq. 7) finds how this
person, with this disability, would rise with help, the human's torques ``u_H*`` and the hand force
``F*``; then the robot controller (eq. 8) finds the robot's torques ``u_R`` and the interaction force
``F'`` that move its end-effector with the hand while the simulated human rises under ``F'``. Both
are solved by batch iLQR over control primitives (Section II-B, eqs. 1-6; Section III-E, eqs. 10-11:
5 RBFs per channel for the human, 8 for the robot), method ``std`` (cold starts, emulation cost only).
The disability is the torque cost weights R = (ankle, knee, hip): here a weak knee.

    python examples/02_plan_sts.py [--mass 75] [--height 1.75] [--weights 1,1000,10] [--output out/sts.npz]
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from pinsts.plan import plan
from pinsts.solution import load, save
from pinsts.situation import Situation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mass", type=float, default=75.0, help="body mass [kg]")
    parser.add_argument("--height", type=float, default=1.75, help="body height [m]")
    parser.add_argument("--weights", default="1,1000,10", help="R = ankle,knee,hip torque weights")
    parser.add_argument("--output", default=os.path.join("out", "02_plan_sts.npz"), help="solution file")
    args = parser.parse_args()

    person = Situation(args.mass, args.height, tuple(float(r) for r in args.weights.split(",")))
    print(f"person: {person.mass:g} kg, {person.height:g} m, R (ankle, knee, hip) = {person.weights}")

    p = plan(person, "std")  # eq. (7), then eq. (8) on the predicted human
    for name, result in (
        ("human assistance prediction (eq. 7)", p.human),
        ("robot controller (eq. 8)", p.robot),
    ):
        state = "converged" if result.converged else f"NOT converged ({result.status})"
        print(
            f"{name}: {state} in {result.iterations} iterations, {result.time_s:.2f} s; "
            f"cost {result.costs[0]:.4g} -> {result.cost:.4g}"
        )

    F_star, F_robot = p.human.U[:, 5:], p.robot.U[:, 10:]  # world (Fx, Fz) on the human's hand [N]
    peak = np.linalg.norm(F_star, axis=1)
    t_peak = p.human_ocp.plant.dt * np.argmax(peak)
    print(
        f"planned assistance F*: peak {peak.max():.0f} N at t = {t_peak:.2f} s, (Fx, Fz) = {F_star[np.argmax(peak)].round(0)} N"
    )
    print(f"robot's force F': peak {np.linalg.norm(F_robot, axis=1).max():.0f} N")
    knee = p.human.U[:, 1]
    print(f"human knee torque: RMS {np.sqrt(np.mean(knee**2)):.0f} N m, peak {np.abs(knee).max():.0f} N m")
    upright = np.degrees(np.cumsum(p.robot.X[-1, :3]))
    print(f"at the end the human's shank, thigh, trunk are {np.abs(upright).round(2)} deg from vertical")

    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    path = save(args.output, p.to_solution())
    s = load(path)  # the file reads back (docs/file-formats.md)
    print(f"wrote {path} ({s.T} steps of {s.meta['dt']} s); replay it with `pinsts replay {path}`")


if __name__ == "__main__":
    main()
