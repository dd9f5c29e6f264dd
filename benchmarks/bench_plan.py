"""Time to plan for a new situation: both problems, method ``combined``, the shipped library (issue 15).

Over Experiment 2's first ``--tests`` test situations (seed 0, the experiments' own draw), each planned
on the Python path and on the compiled core in turn (``pinsts.backend``), side by side in one run: the
wall time of ``pinsts.plan.plan`` (the neighbour's choice, both solves, the robot's IK and problem),
its median and 90th percentile per path, and the ratio of the medians.

    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py [--tests 20]

With ``--methods A,B``, methods instead of paths, on the compiled core, alternating test by test: each
method's mean, median, 90th percentile and largest plan time, and the ratio of the means of each to the
first (issue 37: ``--methods combined,robust``, the robust method's mean against today's combined), over
``--tests`` tests of ``--experiment`` and each of ``--seeds``, each seed with the library its experiment
would use (``--libraries DIR`` holding ``exp{E}/seed{S}/demos.npz``, as ``pinsts experiment --seeds``
writes them; default ``results``, the committed seeds 0-3).

    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py --methods combined,robust --experiment 1 --seeds 4,5
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from pinsts import core
from pinsts.experiments import test_situations
from pinsts.library import SHIPPED, load_library
from pinsts.neighbour import Neighbours
from pinsts.plan import Method, plan

PATHS = ("python", "compiled")
NEIGHBOURS = Neighbours()  # the library's replays, made once for every plan (as a service would keep them)  # pinsts.backend's names, chosen through PINSTS_CORE


def timed_plan(situation, predictor, backend: str, method: str = "combined", neighbours=NEIGHBOURS) -> tuple[float, int]:
    """(wall time [s], iterations of both problems) of one plan with ``method`` on one backend."""
    os.environ[core.ENV] = backend
    start = time.perf_counter()
    p = plan(situation, Method(method), predictor, neighbours=neighbours)
    return time.perf_counter() - start, p.human.iterations + p.robot.iterations


def compare_methods(methods: list[str], experiment: int, seeds: list[int], tests: int, libraries: str) -> None:
    """The methods side by side on the compiled core (module docstring)."""
    times = {m: [] for m in methods}
    for seed in seeds:
        path = os.path.join(libraries, f"exp{experiment}", f"seed{seed}", "demos.npz")
        predictor = load_library(path).predictor()
        neighbours = Neighbours()
        situations = test_situations(experiment, tests, seed)
        for m in methods:  # warm-up: imports, caches, the neighbours' replays
            timed_plan(situations[0], predictor, "compiled", m, neighbours)
        for s in situations:
            for m in methods:  # alternating: the machine's drift hits both alike
                times[m].append(timed_plan(s, predictor, "compiled", m, neighbours)[0])
    print(f"Experiment {experiment}, seeds {','.join(map(str, seeds))}, {tests} tests each; compiled core "
          f"({core.kernels()}); OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; {os.cpu_count()} cores")
    print(f"{'method':<10} {'mean [ms]':>10} {'median [ms]':>12} {'p90 [ms]':>10} {'max [ms]':>10} {'mean / ' + methods[0]:>14}")
    first = np.mean(times[methods[0]])
    for m in methods:
        t = 1e3 * np.array(times[m])
        print(f"{m:<10} {t.mean():10.1f} {np.median(t):12.1f} {np.percentile(t, 90):10.1f} {t.max():10.1f} "
              f"{np.mean(times[m]) / first:14.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tests", type=int, default=20)
    ap.add_argument("--methods", help="compare these methods (comma-separated) instead of the paths")
    ap.add_argument("--experiment", type=int, default=2, choices=(1, 2))
    ap.add_argument("--seeds", default="0", help="comma-separated seeds (with --methods)")
    ap.add_argument("--libraries", default="results", help="folder of exp{E}/seed{S}/demos.npz")
    a = ap.parse_args()
    if a.methods:
        seeds = [int(s) for s in a.seeds.split(",")]
        compare_methods(a.methods.split(","), a.experiment, seeds, a.tests, a.libraries)
        return
    predictor = load_library(SHIPPED[2]).predictor()
    situations = test_situations(2, a.tests, 0)
    timed_plan(situations[0], predictor, "compiled")  # warm-up: imports, caches
    times = {name: [] for name in PATHS}
    iterations = {name: [] for name in PATHS}
    for s in situations:
        for name in PATHS:  # alternating: the machine's drift hits both alike
            t, it = timed_plan(s, predictor, name)
            times[name].append(t)
            iterations[name].append(it)
    print(f"{a.tests} test situations of Experiment 2 (seed 0), combined, shipped library; "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; the compiled core's recursion: {core.kernels()}")
    print(f"{'path':<10} {'median [ms]':>12} {'p90 [ms]':>10} {'max [ms]':>10} {'iterations (median)':>20}")
    for name in PATHS:
        t = 1e3 * np.array(times[name])
        print(f"{name:<10} {np.median(t):12.1f} {np.percentile(t, 90):10.1f} {t.max():10.1f} "
              f"{np.median(iterations[name]):20.0f}")
    ratio = np.median(times["compiled"]) / np.median(times["python"])
    same = sum(a == b for a, b in zip(iterations["python"], iterations["compiled"]))
    print(f"compiled / python, median plan time: {ratio:.2f}; same iteration counts in {same} of {a.tests} plans")


if __name__ == "__main__":
    main()
