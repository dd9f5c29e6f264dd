"""Choose the imitation weights lambda (eq. 9) by a measured sweep.

For each lambda (used for both problems) run `imitation` and `combined` on seeded Experiment 1 (or 2)
test situations, with the 1-NN of a seeded demonstration library, and print mean iterations, the
converged fraction and the median final emulation cost relative to `std` per problem. The paper: lambda
"should be small as compared to other values in c ... but large enough to affect the convergence".

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/sweep_lambda.py --experiment 1 --tests 8
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pinsts.experiments import _pool, build_library, test_situations  # noqa: E402
from pinsts.plan import Method, plan  # noqa: E402


def run(args):
    situation, library, name, lam, lam_human = args
    p = plan(situation, Method(name, lam if lam_human is None else lam_human, lam), library.predictor())
    return name, lam, [(r.iterations, r.converged, r.cost) for r in (p.human, p.robot)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=int, default=1)
    parser.add_argument("--tests", type=int, default=8)
    parser.add_argument("--lambdas", default="0.1,1,10,100")
    parser.add_argument(
        "--human-lambda",
        type=float,
        default=None,
        help="hold the human's lambda at this value and sweep the robot's only",
    )
    parser.add_argument("--seed", type=int, default=123, help="seed of the sweep (not the experiments' 0)")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    args = parser.parse_args()
    lambdas = [float(x) for x in args.lambdas.split(",")]
    library = build_library(args.experiment, 15, args.seed, args.workers)
    situations = test_situations(args.experiment, args.tests, args.seed)
    jobs = [(s, library, "std", 0.0, None) for s in situations]
    jobs += [
        (s, library, m, lam, args.human_lambda)
        for lam in lambdas
        for m in ("imitation", "combined")
        for s in situations
    ]
    with _pool(args.workers) as pool:
        results = list(pool.map(run, jobs))
    n = len(situations)
    std = [r[2] for r in results[:n]]
    print(
        f"experiment {args.experiment}, {n} tests; std iterations human {np.mean([s[0][0] for s in std]):.1f}, "
        f"robot {np.mean([s[1][0] for s in std]):.1f}"
    )
    if args.human_lambda is not None:
        print(f"human lambda held at {args.human_lambda:g}; the lambda column is the robot's")
    print("lambda  method     | human: iters conv cost/std | robot: iters conv cost/std")
    for k in range(len(lambdas) * 2):
        block = results[n + k * n : n + (k + 1) * n]
        name, lam = block[0][0], block[0][1]
        cells = []
        for p in range(2):
            it = np.mean([b[2][p][0] for b in block])
            conv = np.mean([b[2][p][1] for b in block])
            ratio = np.median([b[2][p][2] / s[p][2] for b, s in zip(block, std)])
            cells.append(f"{it:6.1f} {conv:4.0%} {ratio:7.4f}")
        print(f"{lam:6g}  {name:<10} | {cells[0]}      | {cells[1]}")


if __name__ == "__main__":
    main()
