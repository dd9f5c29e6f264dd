"""Library size on disk and predictor query time at 10,000 demonstrations (issue 19).

Synthetic demonstrations (random arrays of the real sizes at Experiment 2 test situations, seeded):
the library file's bytes per demonstration, then each predictor's fit time and mean query time
(``predict``; and ``candidates(situation, 15)`` for the nearest neighbours) over 200 queries.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/predictor_query.py [--sizes 1000,10000]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from pinsts.experiments import test_situations
from pinsts.ilqr import Settings
from pinsts.demonstration import Demonstration
from pinsts.library import Library, load_library, save_library, settings_signature
from pinsts.predictors import BlendedNeighbours, KernelRidge, NearestNeighbour
from pinsts.tasks.human import HumanTask
from pinsts.tasks.robot import RobotTask


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000")
    args = parser.parse_args()
    rng = np.random.default_rng(19)
    queries = test_situations(2, 200, 7)
    meta = {"experiment": 2, "seed": 0, "failed_candidates": 0, "metric": "normalised", "versions": {}}
    meta.update(settings_signature(HumanTask(), RobotTask(), Settings()))
    for n in (int(s) for s in args.sizes.split(",")):
        demos = tuple(
            Demonstration(s, *(rng.standard_normal(k) for k in (35, 56, 25, 40)))
            for s in test_situations(2, n, 11)
        )
        with tempfile.TemporaryDirectory() as folder:
            path = save_library(os.path.join(folder, "lib.npz"), Library(demos, meta))
            size = os.path.getsize(path)
            start = time.perf_counter()
            library = load_library(path)
            load_s = time.perf_counter() - start
        print(f"N = {n}: file {size} bytes, {size / n:.0f} bytes per demonstration, load {load_s:.2f} s")
        situations = [d.situation for d in library.demos]
        costs = rng.uniform(10.0, 600.0, n)  # c_d, as the replays would give (predictors.demonstration_costs)
        for name, predictor in (
            ("1-NN", NearestNeighbour("normalised")),
            ("blend k=5", BlendedNeighbours("normalised")),
            ("kernel ridge (1000 centres)", KernelRidge("normalised")),
        ):
            start = time.perf_counter()
            predictor.fit(situations, library.demos, costs)
            fit_s = time.perf_counter() - start
            start = time.perf_counter()
            for q in queries:
                predictor.predict(q)
            query_ms = 1e3 * (time.perf_counter() - start) / len(queries)
            line = f"  {name}: fit {fit_s:.3f} s, predict {query_ms:.3f} ms"
            if type(predictor) is NearestNeighbour:
                start = time.perf_counter()
                for q in queries:
                    predictor.candidates(q, 15)
                line += f", 15 nearest {1e3 * (time.perf_counter() - start) / len(queries):.3f} ms"
            print(line)


if __name__ == "__main__":
    main()
