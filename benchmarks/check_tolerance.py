"""Is the convergence rule honest? A `std` run stopped by it against the same run with a 10x tighter
tolerance: the final emulation costs must agree within 0.1%, while the iteration counts move.

The robot problem depends on the human solution; both robot runs here solve it for the same one (the
human solved at the default tolerance), so that only the tolerance differs.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/check_tolerance.py --experiment 1 --tests 10
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pinsts.engine import executor  # noqa: E402
from pinsts.experiments import test_situations  # noqa: E402
from pinsts.ilqr import Settings  # noqa: E402
from pinsts.ilqr import solve  # noqa: E402
from pinsts.plan import plan  # noqa: E402
from pinsts.tasks.human import cold_start as human_cold_start  # noqa: E402
from pinsts.tasks.robot import cold_start as robot_cold_start  # noqa: E402


def run(args):
    situation, base, tol = args
    p = plan(situation, "std", settings=Settings(tol=base, max_iter=3000))
    tight = Settings(tol=tol, max_iter=3000)
    human = solve(p.human_ocp, human_cold_start(p.human_ocp), settings=tight) if tol != base else p.human
    robot = solve(p.robot_ocp, robot_cold_start(p.robot_ocp), settings=tight) if tol != base else p.robot
    return [(r.iterations, r.converged, r.cost) for r in (human, robot)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=int, default=1)
    parser.add_argument("--tests", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0, help="the experiments' seed: their first tests")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--tol", type=float, default=Settings().tol, help="the tolerance to check")
    args = parser.parse_args()
    tol = args.tol
    situations = test_situations(args.experiment, args.tests, args.seed)
    with executor(args.workers) as pool:
        loose = list(pool.map(run, [(s, tol, tol) for s in situations]))
        tight = list(pool.map(run, [(s, tol, tol / 10) for s in situations]))
    print(f"experiment {args.experiment}, first {args.tests} tests, std, tol {tol:g} vs {tol / 10:g}")
    print("test | human: iters (tight)  cost gap | robot: iters (tight)  cost gap")
    gaps = {0: [], 1: []}
    for i, (a, b) in enumerate(zip(loose, tight)):
        cells = []
        for p in (0, 1):
            gap = (a[p][2] - b[p][2]) / b[p][2]
            gaps[p].append(gap)
            flag = "" if a[p][1] and b[p][1] else " (not converged)"
            cells.append(f"{a[p][0]:4d} ({b[p][0]:4d})  {100 * gap:+.4f}%{flag}")
        print(f"{i:4d} | {cells[0]} | {cells[1]}")
    for p, name in ((0, "human"), (1, "robot")):
        g = np.array(gaps[p])
        print(f"{name}: median gap {100 * np.median(g):+.4f}%, worst {100 * g.max():+.4f}%")


if __name__ == "__main__":
    main()
