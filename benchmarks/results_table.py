"""Print our Table II beside the paper's (markdown), from results/exp1 and results/exp2.

    .venv/bin/python benchmarks/results_table.py [results]
"""

from __future__ import annotations

import os
import sys

import numpy as np

from pinsts.experiments import LABELS, METHODS, PROBLEMS, read_results, statistics

PAPER = {  # Table II: (iterations mean, std, time mean, std) per experiment
    ("human", "std"): [(80.84, 103.77, 10.63, 18.50), (80.24, 68.55, 10.07, 11.15)],
    ("human", "warm"): [(53.93, 119.67, 7.22, 19.32), (48.62, 41.06, 5.35, 5.77)],
    ("human", "imitation"): [(14.28, 3.28, 1.66, 0.30), (14.31, 2.75, 1.24, 0.65)],
    ("human", "combined"): [(7.26, 3.30, 1.27, 0.58), (9.33, 2.87, 0.77, 0.37)],
    ("robot", "std"): [(89.58, 71.58, 25.23, 37.79), (101.63, 111.81, 31.42, 53.86)],
    ("robot", "warm"): [(56.53, 74.77, 13.72, 25.38), (57.97, 45.00, 13.78, 16.67)],
    ("robot", "imitation"): [(43.39, 27.59, 9.30, 9.41), (46.99, 36.97, 10.64, 13.86)],
    ("robot", "combined"): [(17.90, 7.43, 2.79, 1.79), (28.73, 23.78, 5.32, 8.82)],
}


def main() -> None:
    root = sys.argv[1] if len(sys.argv) > 1 else "results"
    for e in (1, 2):
        records = read_results(os.path.join(root, f"exp{e}"))
        if not records:
            continue
        stats = statistics(records)
        print(f"\n**Experiment {e}** ({len(records)} tests)\n")
        print("| problem | method | iterations: ours (median) | paper | time [s]: ours | paper | converged | cost / STD |")
        print("|---|---|---|---|---|---|---|---|")
        for p in PROBLEMS:
            for m in METHODS:
                s = stats[p][m]
                it = np.median([r["methods"][m][p]["iterations"] for r in records])
                pi, ps, pt, pts = PAPER[(p, m)][e - 1]
                print(
                    f"| {p} | {LABELS[m]} | {s['iterations']:.1f} ± {s['iterations_std']:.1f} ({it:.0f}) | "
                    f"{pi:.1f} ± {ps:.1f} | {s['time_s']:.2f} ± {s['time_s_std']:.2f} | {pt:.2f} ± {pts:.2f} | "
                    f"{100 * s['converged']:.0f}% | {s['cost_ratio']:.4f} |"
                )
        for p in PROBLEMS:
            mean = 1 - stats[p]["combined"]["iterations"] / stats[p]["std"]["iterations"]
            med_c = np.median([r["methods"]["combined"][p]["iterations"] for r in records])
            med_s = np.median([r["methods"]["std"][p]["iterations"] for r in records])
            paper = 1 - PAPER[(p, "combined")][e - 1][0] / PAPER[(p, "std")][e - 1][0]
            median = 1 - med_c / med_s
            print(
                f"\n{p}: combined needs {_fewer(mean)} iterations than std by the mean, "
                f"{_fewer(median)} by the median; the paper: {_fewer(paper)} by the mean.",
                end="",
            )
        print()


def _fewer(reduction: float) -> str:
    """0.83 -> '83% fewer', -0.17 -> '17% more'."""
    return f"{100 * reduction:.0f}% fewer" if reduction >= 0 else f"{-100 * reduction:.0f}% more"


if __name__ == "__main__":
    main()
