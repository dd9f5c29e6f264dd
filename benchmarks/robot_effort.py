"""Measure the robot's joint torques over the experiments' situations: the envelope its effort limits
(``anthropometry.ROBOT_EFFORT``) are set from.

Solves ``std`` (the demonstrations' method) and ``combined`` (the demo's method) for every situation of
the shipped libraries (Experiment 1: 80 kg / 1.8 m, Experiment 2: 60 to 100 kg, 1.6 to 2.0 m, R from 1
to 1e4) and the first test situations of both experiments, and prints each joint's peak |tau_R| [N m],
the situation it came from, and the ratio to the URDF's effort limit.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/robot_effort.py --tests 10   # results/robot_effort.txt
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pinsts.anthropometry import JOINTS, ROBOT_EFFORT  # noqa: E402
from pinsts.engine import executor  # noqa: E402
from pinsts.experiments import test_situations  # noqa: E402
from pinsts.library import SHIPPED, load_library  # noqa: E402
from pinsts.plan import plan  # noqa: E402
from pinsts.tasks.human import Situation  # noqa: E402


def peaks(args):
    situation, method, library_path = args
    predictor = None if method == "std" else load_library(library_path).predictor()
    p = plan(situation, method, predictor)
    return situation, method, np.abs(p.robot_torques()[1]).max(axis=0), p.converged


def rating_plans(tests: int = 10) -> list[tuple[Situation, str, str]]:
    """The plans the ratings are set from, as (situation, method, library path): the shipped
    demonstrations' situations with ``std``, the first ``tests`` test situations of each experiment
    (seed 0) with ``std`` and ``combined``, and ``make demo``'s plan, last."""
    jobs = []
    for experiment in (1, 2):
        library = load_library(SHIPPED[experiment])
        for d in library.demos:
            jobs.append((d.situation, "std", SHIPPED[experiment]))
        for s in test_situations(experiment, tests, 0):
            jobs += [(s, "std", SHIPPED[experiment]), (s, "combined", SHIPPED[experiment])]
    demo = Situation(75.0, 1.75, (10.0, 300.0, 30.0))  # make demo's plan
    jobs.append((demo, "combined", SHIPPED[2]))
    return jobs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tests", type=int, default=10, help="test situations per experiment (default 10)")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    args = parser.parse_args()
    jobs = rating_plans(args.tests)
    with executor(args.workers) as pool:
        rows = list(pool.map(peaks, jobs))
    P = np.array([r[2] for r in rows])
    limits = np.array([ROBOT_EFFORT[j] for j in JOINTS])
    print(f"# {len(rows)} plans ({sum(r[3] for r in rows)} converged); peak |tau_R| per joint [N m]")
    print(f"{'joint':<9} {'peak':>8} {'median':>8} {'limit':>8} {'ratio':>6}  from")
    for j, name in enumerate(JOINTS):
        k = int(np.argmax(P[:, j]))
        s, method = rows[k][0], rows[k][1]
        print(
            f"{name:<9} {P[k, j]:8.1f} {np.median(P[:, j]):8.1f} {limits[j]:8.0f} {P[k, j] / limits[j]:6.2f}  "
            f"{method} m={s.mass:.1f} h={s.height:.2f} R={tuple(round(r, 1) for r in s.weights)}"
        )
    print(f"demo plan (75 kg, 1.75 m, R=10,300,30, combined): {np.round(rows[-1][2], 1).tolist()}")


if __name__ == "__main__":
    main()
