"""Compare two runs of an experiment solve by solve: iteration counts, final costs, solve times.

    python tools/compare_runs.py A_FOLDER B_FOLDER

Each folder is a `pinsts experiment` output (its results.jsonl); the tests both hold are compared, every
method and problem (human, robot): how many solves changed their iteration count and by how much, the
relative difference of the final costs, the sums of the solve times (B / A), and Table II's mean
iterations of both (summary.json).
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np

from pinsts.experiments import read_results


def records(folder: str) -> dict:
    """{test: record} of an experiment folder (``experiments.read_results``: checked, a torn line left out)."""
    return {r["test"]: r for r in read_results(folder)}


def main(argv=None) -> None:
    a_dir, b_dir = (argv or sys.argv[1:])[:2]
    a, b = records(a_dir), records(b_dir)
    changes, rel, ta, tb, n = [], [], 0.0, 0.0, 0
    for t in sorted(set(a) & set(b)):
        for m, problems in a[t]["methods"].items():
            for p, x in problems.items():
                y = b[t]["methods"][m][p]
                n += 1
                ta, tb = ta + x["time_s"], tb + y["time_s"]
                if x["iterations"] != y["iterations"]:
                    changes.append(y["iterations"] - x["iterations"])
                if np.isfinite(x["cost"]) and x["cost"] != 0:
                    rel.append(abs(y["cost"] - x["cost"]) / abs(x["cost"]))
    rel = np.array(rel)
    print(f"{n} solves: iterations changed in {len(changes)} (by {sorted(changes)}); final cost relative "
          f"difference median {np.median(rel):.1e}, 95th percentile {np.percentile(rel, 95):.1e}, max {rel.max():.1e}; "
          f"solve time sum {ta:.0f} s vs {tb:.0f} s ({tb / ta:.2f})")
    sa = json.load(open(os.path.join(a_dir, "summary.json")))
    sb = json.load(open(os.path.join(b_dir, "summary.json")))
    for problem in ("human", "robot"):
        means = {m: (round(sa[problem][m]["iterations"], 1), round(sb[problem][m]["iterations"], 1)) for m in sa[problem]}
        print(f"  {problem} mean iterations (A, B): {means}")


if __name__ == "__main__":
    main()
