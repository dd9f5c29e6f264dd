"""The experiments' figures from the test records: the statistics of one run (``statistics``) and over
seeds (``seed_statistics``), Table II as markdown and csv, Fig. 2 (the mean normalised cost by
iteration), and the files of a finished folder (``write_outputs``). The records are sorted by test
index before they get here (``records.read_results``).
"""

from __future__ import annotations

import json
import os

import numpy as np

from ..atomic import write_atomic, write_text
from ..methods import METHODS, ROBUST
from .records import PROBLEMS, SHARED

FIG2_ITERATION = 60  # Fig. 2 normalises by the lowest cost any method reached at this iteration
CLIP = 1e5  # Fig. 2's y-axis ends there


def problem_record(record: dict, problem: str, method: str) -> dict:
    """One solve of a test record: ``problem`` is 'human', 'robot' (each method's own pipeline) or
    ``SHARED`` (each robot method on the robot problem that follows std's human solution)."""
    if problem == SHARED:
        return record[SHARED][method]
    return record["methods"][method][problem]


def methods_of(records: list[dict]) -> tuple[str, ...]:
    """The methods the records hold: the paper's four, and ``robust`` when every record has it (records
    written before it was added do not)."""
    return METHODS + ((ROBUST,) if records and all(ROBUST in r["methods"] for r in records) else ())


def problems_of(records: list[dict]) -> tuple[str, ...]:
    """The problems the records hold: human and robot, and the shared robot problem when every record
    has it (records written before it was added do not)."""
    return PROBLEMS + ((SHARED,) if records and all(SHARED in r for r in records) else ())


def _cost_ratios(rs: list[dict], records: list[dict], problem: str) -> np.ndarray:
    """Each solve's final emulation cost over std's on the same test, for the tests where both are
    finite (a rollout that diverged from its start has an infinite cost: no ratio), or [nan] if none."""
    pairs = [(r["cost"], problem_record(rec, problem, "std")["cost"]) for r, rec in zip(rs, records)]
    ratio = np.array([c / c_std for c, c_std in pairs if np.isfinite(c) and np.isfinite(c_std) and c_std > 0])
    return ratio if ratio.size else np.array([np.nan])


def statistics(records: list[dict]) -> dict:
    """``{problem: {method: STATS}}`` with STATS as docs/file-formats.md lists them (summary.json)."""
    out = {}
    for problem in problems_of(records):
        out[problem] = {}
        for m in methods_of(records):
            rs = [problem_record(r, problem, m) for r in records]
            if not rs:
                continue
            it = np.array([r["iterations"] for r in rs], dtype=float)
            t = np.array([r["time_s"] for r in rs])
            ratio = _cost_ratios(rs, records, problem)
            out[problem][m] = {
                "iterations": float(it.mean()),
                "iterations_std": float(it.std()),
                "time_s": float(t.mean()),
                "time_s_std": float(t.std()),
                "converged": float(np.mean([r["converged"] for r in rs])),
                "cost_ratio": float(np.median(ratio)),
            }
    return out


def seed_statistics(runs: list[list[dict]]) -> dict:
    """Table II over several seeds: ``runs`` holds each seed's records. Returns ``{problem: {method:
    STATS}}`` where ``iterations``, ``time_s``, ``converged`` and ``cost_ratio`` are the means over seeds
    of each seed's figure (``statistics``), ``*_spread`` their standard deviation between seeds, and
    ``iterations_median``, ``iterations_p95``, ``iterations_p99``, ``iterations_max``, ``cost_ratio_p95``
    and ``capped_or_stalled`` (a count) are over the tests of all seeds pooled."""
    per_seed = [statistics(records) for records in runs]
    pooled = [r for records in runs for r in records]
    out = {}
    methods = methods_of(pooled)
    for problem in problems_of(pooled):
        out[problem] = {}
        for m in methods:
            seeds = [s[problem][m] for s in per_seed]
            rs = [problem_record(r, problem, m) for r in pooled]
            it = np.array([r["iterations"] for r in rs], dtype=float)
            ratio = _cost_ratios(rs, pooled, problem)
            stats = {}
            for key in ("iterations", "time_s", "converged", "cost_ratio"):
                values = np.array([s[key] for s in seeds])
                stats[key], stats[f"{key}_spread"] = float(values.mean()), float(values.std())
            stats.update(
                iterations_median=float(np.median(it)),
                iterations_p95=float(np.percentile(it, 95)),
                iterations_p99=float(np.percentile(it, 99)),
                iterations_max=float(it.max()),
                cost_ratio_p95=float(np.percentile(ratio, 95)),
                capped_or_stalled=int(sum(r["status"] != "converged" for r in rs)),
                tests=len(rs),
            )
            out[problem][m] = stats
    return out


TITLES = {
    "human": "Human assistance prediction",
    "robot": "The robot controller",
    SHARED: "The robot controller on std's human solution",
}
LABELS = {
    "std": "STD", "warm": "Only warm start", "imitation": "Only imitation", "combined": "Combined",
    ROBUST: "Robust (ours: combined raced against STD)",
}


def _rows(stats: dict) -> list[tuple[str, str, dict]]:
    """(problem, method, STATS) for every row of a table, problem by problem."""
    return [(problem, m, stats[problem][m]) for problem in stats for m in stats[problem]]


ROBUST_NOTE = (
    "Robust counts the iterations of the solve it kept, the race's length; the other solve ran alongside "
    "on a second thread until it could no longer win (its work is not counted, as a second core's)."
)


def _robust_note(stats: dict) -> list[str]:
    """The note on what the Robust row counts, where the table has one."""
    return ["", ROBUST_NOTE] if any(ROBUST in methods for methods in stats.values()) else []


def table2_markdown(stats: dict, experiment: int) -> str:
    lines = [
        f"Experiment {experiment}: mean ± std over tests of iterations and convergence time; converged "
        "fraction; final emulation cost relative to STD (median of per-test ratios).",
        *_robust_note(stats),
        "",
        "| problem | method | # iterations | conv. time (s) | converged | cost / STD |",
        "|---|---|---|---|---|---|",
    ]
    for problem, m, s in _rows(stats):
        lines.append(
            f"| {TITLES[problem]} | {LABELS[m]} | {s['iterations']:.2f} ± {s['iterations_std']:.2f} | "
            f"{s['time_s']:.3f} ± {s['time_s_std']:.3f} | {100 * s['converged']:.0f}% | {s['cost_ratio']:.4f} |"
        )
    return "\n".join(lines) + "\n"


def seeds_markdown(stats: dict, experiment: int, seeds) -> str:
    """Table II over seeds (``seed_statistics``) as markdown."""
    lines = [
        f"Experiment {experiment}, seeds {', '.join(str(s) for s in seeds)}: iterations and time are the mean "
        "over seeds of each seed's mean, ± the spread (standard deviation) between seeds; median, 95th and "
        "99th percentile and maximum over every test of every seed; cost / STD: the mean over seeds of the "
        "median per-test ratio, and the 95th percentile of all tests' ratios.",
        *_robust_note(stats),
        "",
        "| problem | method | iterations | median | p95 | p99 | max | not converged | time [s] | cost / STD (p95) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for problem, m, s in _rows(stats):
        lines.append(
            f"| {TITLES[problem]} | {LABELS[m]} | {s['iterations']:.2f} ± {s['iterations_spread']:.2f} | "
            f"{s['iterations_median']:.0f} | {s['iterations_p95']:.0f} | {s['iterations_p99']:.0f} | "
            f"{s['iterations_max']:.0f} | {s['capped_or_stalled']} of {s['tests']} | "
            f"{s['time_s']:.3f} ± {s['time_s_spread']:.3f} | {s['cost_ratio']:.4f} ({s['cost_ratio_p95']:.3f}) |"
        )
    return "\n".join(lines) + "\n"


def table2_csv(stats: dict) -> str:
    rows = ["problem,method,iterations,iterations_std,time_s,time_s_std,converged,cost_ratio"]
    for problem, m, s in _rows(stats):
        rows.append(
            f"{problem},{m},{s['iterations']:.4f},{s['iterations_std']:.4f},{s['time_s']:.5f},"
            f"{s['time_s_std']:.5f},{s['converged']:.4f},{s['cost_ratio']:.6f}"
        )
    return "\n".join(rows) + "\n"


def normalised_cost_curves(records: list[dict], problem: str, n: int = FIG2_ITERATION) -> dict:
    """Fig. 2's curves: per test, each method's emulation cost at iterations 0..n (a converged run
    keeps its final cost), divided by the lowest value any method reached at iteration n; then the
    mean over tests. A test where a method's cost is still not finite at iteration n (its rollout
    diverged from the start and never recovered) is left out. Returns {method: (n+1,) array}."""
    curves = {m: [] for m in METHODS}
    for r in records:
        padded = {}
        for m in METHODS:
            c = np.array(r["methods"][m][problem]["costs"], dtype=float)
            padded[m] = np.concatenate([c, np.full(max(0, n + 1 - len(c)), c[-1])])[: n + 1]
        if not all(np.isfinite(p[n]) for p in padded.values()):
            continue
        lowest = min(p[n] for p in padded.values())
        for m in METHODS:
            curves[m].append(padded[m] / lowest)
    # no test left: NaN curves (nothing to draw), not np.mean's scalar NaN of an empty list
    return {m: np.mean(v, axis=0) if v else np.full(n + 1, np.nan) for m, v in curves.items()}


def draw_fig2(rows: list[tuple[int, list[dict]]], path: str) -> None:
    """Fig. 2: one row per experiment, human (left) and robot (right), mean normalised cost (log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 2, figsize=(10, 3.6 * len(rows)), squeeze=False)
    for (experiment, records), row in zip(rows, axes):
        for problem, ax in zip(PROBLEMS, row):
            curves = normalised_cost_curves(records, problem)
            for m in METHODS:
                ax.semilogy(np.arange(len(curves[m])), curves[m], label=LABELS[m])
            title = "human assistance prediction" if problem == "human" else "robot controller"
            ax.set_title(f"Experiment {experiment}: {title}")
            ax.set_xlabel("iteration")
            ax.set_ylabel(f"mean normalised cost (÷ lowest at it. {FIG2_ITERATION})")
            ax.grid(True, which="both", alpha=0.3)
            top = max(float(np.max(c)) for c in curves.values())
            if top > CLIP:  # a diverged warm start would flatten every other curve
                ax.set_ylim(top=CLIP)
                ax.text(
                    0.98,
                    0.95,
                    f"clipped at {CLIP:.0e} (max {top:.0e})",
                    transform=ax.transAxes,
                    ha="right",
                    va="top",
                    fontsize=8,
                )
        row[0].legend()
    fig.tight_layout()
    try:
        write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".png")
    finally:
        plt.close(fig)


def write_outputs(folder: str, records: list[dict], stats: dict, experiment: int) -> None:
    """table2.md, table2.csv, fig2.png and summary.json in ``folder``."""
    write_text(os.path.join(folder, "table2.md"), table2_markdown(stats, experiment))
    write_text(os.path.join(folder, "table2.csv"), table2_csv(stats))
    write_text(os.path.join(folder, "summary.json"), json.dumps(stats, indent=1, sort_keys=True) + "\n")
    draw_fig2([(experiment, records)], os.path.join(folder, "fig2.png"))
