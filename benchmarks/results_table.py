"""Print our Table II over seeds beside the paper's (markdown), from results/exp1 and results/exp2.

    .venv/bin/python benchmarks/results_table.py [results] [--fig results/fig2.png]

Where the records hold the robust method (issue 37), a second table per experiment compares it with
std test by test, seed by seed (``robust_table``).

Each experiment folder holds one folder per seed (``seed0``, ``seed1``, ...: ``pinsts experiment
--seeds``); a folder without them is read as one seed. Iterations and times are the mean over seeds
of each seed's mean, ± the spread between seeds; median, 95th and 99th percentile and maximum are over
every test of every seed.
"""

from __future__ import annotations

import glob
import os
import sys

import numpy as np

from pinsts.experiments import LABELS, SHARED, TITLES, draw_fig2, read_results, seed_statistics
from pinsts.methods import ROBUST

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


def seed_runs(folder: str) -> tuple[list[int], list[list[dict]]]:
    """The seeds of an experiment folder and each seed's records (the folder itself as one seed when
    it has no seed folders)."""
    folders = sorted(glob.glob(os.path.join(folder, "seed*")), key=lambda f: int(f.rsplit("seed", 1)[1]))
    if not folders:
        records = read_results(folder)
        return ([0], [records]) if records else ([], [])
    runs = [(int(f.rsplit("seed", 1)[1]), read_results(f)) for f in folders]
    runs = [(seed, records) for seed, records in runs if records]  # a seed not started yet
    return [seed for seed, _ in runs], [records for _, records in runs]


def _fewer(reduction: float) -> str:
    """0.83 -> '83% fewer', -0.17 -> '17% more'."""
    return f"{100 * reduction:.0f}% fewer" if reduction >= 0 else f"{-100 * reduction:.0f}% more"


def experiment_table(e: int, seeds: list[int], runs: list[list[dict]]) -> str:
    stats = seed_statistics(runs)
    lines = [
        f"**Experiment {e}** (seeds {', '.join(map(str, seeds))}; {sum(map(len, runs))} tests)",
        "",
        "| problem | method | iterations: ours | median | p95 | p99 | max | paper | time [s]: ours | paper "
        "| not converged | cost / STD: median (p95) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in stats:
        for m in stats[p]:  # the paper's four, and robust where the records have it
            s = stats[p][m]
            paper = PAPER.get((p if p != SHARED else "robot", m))
            pi = "" if paper is None or p == SHARED else f"{paper[e - 1][0]:.1f} ± {paper[e - 1][1]:.1f}"
            pt = "" if paper is None or p == SHARED else f"{paper[e - 1][2]:.2f} ± {paper[e - 1][3]:.2f}"
            lines.append(
                f"| {TITLES[p]} | {LABELS[m]} | {s['iterations']:.1f} ± {s['iterations_spread']:.1f} | "
                f"{s['iterations_median']:.0f} | {s['iterations_p95']:.0f} | {s['iterations_p99']:.0f} | "
                f"{s['iterations_max']:.0f} | {pi} | {s['time_s']:.3f} ± {s['time_s_spread']:.3f} | {pt} | "
                f"{s['capped_or_stalled']} of {s['tests']} | {s['cost_ratio']:.4f} ({s['cost_ratio_p95']:.3f}) |"
            )
    lines.append("")
    for p in stats:
        mean = 1 - stats[p]["combined"]["iterations"] / stats[p]["std"]["iterations"]
        median = 1 - stats[p]["combined"]["iterations_median"] / stats[p]["std"]["iterations_median"]
        text = f"{TITLES[p]}: combined needs {_fewer(mean)} iterations than std by the mean over seeds, "
        text += f"{_fewer(median)} by the median"
        if p != SHARED:
            paper = 1 - PAPER[(p, "combined")][e - 1][0] / PAPER[(p, "std")][e - 1][0]
            text += f"; the paper: {_fewer(paper)} by the mean"
        lines.append(text + ".")
    return "\n".join(lines) + "\n"


def robust_table(e: int, seeds: list[int], runs: list[list[dict]]) -> str:
    """Per seed, how robust compares with std on each test (issue 37): the share of tests where its
    iterations are at most std's (human; robot in its own pipeline and on the shared problem), where its
    final cost is within 1% of std's (human; robot on the shared problem), the worst ratio, and the means
    of robust, combined and std. Empty where the records have no robust."""
    if not all(ROBUST in r["methods"] for records in runs for r in records):
        return ""
    lines = [
        f"**Robust against STD, Experiment {e}** (per seed, 100 tests each unless said)",
        "",
        (
            "| seed | human: iterations <= std | robot (pipeline) <= std | robot (shared) <= std | human cost within "
            "1% | worst human cost / std | robot cost (shared) within 1% | worst | human iterations: robust / "
            "combined / std | robot (pipeline): robust / combined / std | human: memory kept |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    def share(x) -> str:
        return f"{100 * np.mean(x):.0f}%"

    for seed, records in zip(seeds, runs):
        def of(m, p, k, records=records):
            return np.array([r["methods"][m][p][k] if p != SHARED else r[SHARED][m][k] for r in records], dtype=float)
        human = of(ROBUST, "human", "cost") / of("std", "human", "cost")
        shared = of(ROBUST, SHARED, "cost") / of("std", SHARED, "cost")
        memory = np.mean([r["methods"][ROBUST]["human"]["race"]["kept"] == "memory" for r in records])
        lines.append(
            f"| {seed} | {share(of(ROBUST, 'human', 'iterations') <= of('std', 'human', 'iterations'))} "
            f"| {share(of(ROBUST, 'robot', 'iterations') <= of('std', 'robot', 'iterations'))} "
            f"| {share(of(ROBUST, SHARED, 'iterations') <= of('std', SHARED, 'iterations'))} "
            f"| {share(human <= 1.01)} | {human.max():.4f} | {share(shared <= 1.01)} | {shared.max():.4f} "
            f"| {of(ROBUST, 'human', 'iterations').mean():.2f} / {of('combined', 'human', 'iterations').mean():.2f} / "
            f"{of('std', 'human', 'iterations').mean():.2f} "
            f"| {of(ROBUST, 'robot', 'iterations').mean():.2f} / {of('combined', 'robot', 'iterations').mean():.2f} / "
            f"{of('std', 'robot', 'iterations').mean():.2f} | {share(memory)} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    args = sys.argv[1:]
    fig = None
    if "--fig" in args:
        i = args.index("--fig")
        fig = args[i + 1]
        del args[i : i + 2]
    root = args[0] if args else "results"
    rows = []
    for e in (1, 2):
        seeds, runs = seed_runs(os.path.join(root, f"exp{e}"))
        if runs:
            print(experiment_table(e, seeds, runs))
            print(robust_table(e, seeds, runs))
            rows.append((e, [r for records in runs for r in records]))
    if fig and rows:  # Fig. 2 over every test of every seed
        draw_fig2(rows, fig)
        print(f"wrote {fig}")


if __name__ == "__main__":
    main()
