"""Choose the imitation weights (eq. 9) by a measured sweep.

The human's weight is lambda_H = kappa * c_d (``plan.Method``: relative to the neighbour's emulation
cost c_d); ``--human-lambdas`` adds rows with a fixed lambda_H instead, the paper's form. The robot's
lambda_R is a constant, swept with the human at its default by ``--robot-lambdas``. Each row runs
`imitation` and `combined` on seeded Experiment 1 (or 2) test situations, with the 1-NN of a seeded
demonstration library (seed 123, not the experiments' 0), and prints mean and median iterations, the
converged fraction and the median final emulation cost relative to `std`, per problem. The paper:
lambda "should be small as compared to other values in c ... but large enough to affect the
convergence".

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/sweep_lambda.py --experiment 1 --tests 40 \\
        --kappas 0.1,0.2,0.4,0.6,0.8 --human-lambdas 10
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pinsts.engine import executor  # noqa: E402
from pinsts.experiments import build_library, test_situations  # noqa: E402
from pinsts.plan import KAPPA_HUMAN, LAMBDA_ROBOT, Method, plan  # noqa: E402


def run(args):
    situation, library, method = args
    p = plan(situation, method, library.predictor())
    return [(r.iterations, r.converged, r.cost) for r in (p.human, p.robot)]


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")] if text else []


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=int, default=1)
    parser.add_argument("--tests", type=int, default=8)
    parser.add_argument("--kappas", default="0.1,0.4", help="human kappa values (lambda_H = kappa c_d)")
    parser.add_argument("--human-lambdas", default="", help="fixed human lambda values, for comparison")
    parser.add_argument("--robot-lambdas", default="", help="robot lambda values (human at its default)")
    parser.add_argument("--seed", type=int, default=123, help="seed of the sweep (not the experiments' 0)")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    args = parser.parse_args()
    rows = [(f"kappa_H {k:g}", dict(kappa_human=k)) for k in _floats(args.kappas)]
    rows += [(f"lambda_H {v:g}", dict(lambda_human=v)) for v in _floats(args.human_lambdas)]
    rows += [(f"lambda_R {v:g}", dict(lambda_robot=v)) for v in _floats(args.robot_lambdas)]
    library = build_library(args.experiment, 15, args.seed, args.workers)
    situations = test_situations(args.experiment, args.tests, args.seed)
    jobs = [(s, library, Method("std")) for s in situations]
    methods = [Method(m, **kw) for _, kw in rows for m in ("imitation", "combined")]
    jobs += [(s, library, method) for method in methods for s in situations]
    with executor(args.workers) as pool:
        results = list(pool.map(run, jobs))
    n = len(situations)
    std = results[:n]
    human, robot = np.mean([s[0][0] for s in std]), np.mean([s[1][0] for s in std])
    print(f"experiment {args.experiment}, {n} tests; std iterations human {human:.1f}, robot {robot:.1f}")
    print(f"defaults: kappa_H {KAPPA_HUMAN:g}, lambda_R {LAMBDA_ROBOT:g}")
    print("weights        method     | human: iters (median) conv cost/std | robot: likewise")
    for k in range(len(rows) * 2):
        block = results[n + k * n : n + (k + 1) * n]
        cells = []
        for p in range(2):
            its = [b[p][0] for b in block]
            conv = np.mean([b[p][1] for b in block])
            ratio = np.median([b[p][2] / s[p][2] for b, s in zip(block, std)])
            cells.append(f"{np.mean(its):6.1f} ({np.median(its):4.0f}) {conv:4.0%} {ratio:7.4f}")
        name = ("imitation", "combined")[k % 2]
        print(f"{rows[k // 2][0]:<14} {name:<10} | {cells[0]}        | {cells[1]}")


if __name__ == "__main__":
    main()
