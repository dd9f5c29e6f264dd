"""The planning grid with both couplings side by side: 5 x 5 bodies over the documented range, the 8
corners of R in [1, 1e4]^3, one method (``combined`` by default, the shipped libraries), each plan
with the paper's coupling (``penalty``) and the closed chain (``contact``). Prints, per coupling, how
many plans hold, why the others do not (``Plan.outcome``'s reasons, grouped), both problems' robot
iterations (mean, p99, max) and the time per plan; and every plan that does not hold.

    python benchmarks/planning_grid.py [--method combined] [--couplings penalty,contact]   (about 10 min)
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

import numpy as np

from pinsts.library import default_library, load_library
from pinsts.plan import plan
from pinsts.tasks.human import PLANNING_HEIGHT, PLANNING_MASS, PLANNING_R, Situation
from pinsts.tasks.robot import RobotTask

KINDS = (  # a reason's group, by the first words that name it (outcome.assess's phrases)
    ("the human problem did not converge", "human not converged"),
    ("the robot problem did not converge", "robot not converged"),
    ("the person does not end standing", "person not standing"),
    ("the predicted person's", "predicted person beyond a joint range"),
    ("the person's", "person beyond a joint range"),
    ("the robot's", "robot beyond a joint range or its effort limit"),
)


def kind(reason: str) -> str:
    for start, name in KINDS:
        if reason.startswith(start):
            return name
    return "other"


def grid() -> list[Situation]:
    bodies = itertools.product(np.linspace(*PLANNING_MASS, 5), np.linspace(*PLANNING_HEIGHT, 5))
    return [Situation(float(m), float(h), R) for (m, h) in bodies for R in itertools.product(PLANNING_R, repeat=3)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--method", default="combined")
    parser.add_argument("--couplings", default="penalty,contact")
    args = parser.parse_args(argv)
    couplings = args.couplings.split(",")
    libraries = {}
    rows = {c: [] for c in couplings}
    for s in grid():
        path = default_library(s)
        if args.method != "std" and path not in libraries:
            libraries[path] = load_library(path).predictor()
        for c in couplings:
            t = time.perf_counter()
            p = plan(s, args.method, libraries.get(path), robot_task=RobotTask(coupling=c))
            out = p.outcome
            rows[c].append((s, out.ok, out.reasons, p.human.iterations, p.robot.iterations, time.perf_counter() - t))
    print(f"planning grid: {len(grid())} plans (5 x 5 bodies, 8 corners of R), method {args.method}")
    for c in couplings:
        r = rows[c]
        held = sum(ok for _, ok, *_ in r)
        robot = np.array([x[4] for x in r])
        human = np.array([x[3] for x in r])
        seconds = np.array([x[5] for x in r])
        print(f"\n{c}: {held} of {len(r)} hold; robot iterations mean {robot.mean():.1f}, p99 {np.percentile(robot, 99):.0f}, "
              f"max {robot.max()}; human mean {human.mean():.1f}, max {human.max()}; "
              f"time per plan median {np.median(seconds):.2f} s, max {seconds.max():.1f} s")
        counts = {}
        for _, ok, reasons, *_ in r:
            for k in sorted({kind(x) for x in reasons}):
                counts[k] = counts.get(k, 0) + 1
        for k, n in sorted(counts.items(), key=lambda kv: -kv[1]):
            print(f"  {n:3d} plans: {k}")
        for s, ok, reasons, hi, ri, _ in r:
            if not ok:
                print(f"  {s.mass:5.1f} kg {s.height:.2f} m R = {tuple(s.weights)}: human {hi}, robot {ri} iterations; "
                      + "; ".join(reasons))
    return 0


if __name__ == "__main__":
    sys.exit(main())
