"""Memory of motion at scale (issue 19): library size x predictor, `combined` on held-out tests.

The libraries are the first N demonstrations of one Experiment 2 library (``--library``, built by
``pinsts demos --experiment 2 --count 1000``): the first N converged candidates of the seeded stream
are exactly the library ``pinsts demos --count N`` builds. The tests are Experiment 2's test
situations of ``--seed`` (continuous draws, never a demonstration). Each (size, predictor, test) plans
`combined` (human eq. 7, then robot eq. 8) and is appended to ``OUTPUT/records.jsonl`` as it finishes
(a rerun resumes); ``std``'s iterations and final costs are read from a finished experiment folder of
the same seed (``--std``, e.g. results/exp2/seed0: the same tests), or solved here without it.

Predictors (``pinsts.predictors``; ``plan.Method.candidates``):

- ``1nn``: the paper's 1-NN (candidates 1);
- ``best15``: the cheapest warm start of the 15 nearest, one rollout each (at N = 15: the shipped
  default, every demonstration);
- ``blend``: inverse-distance blend of the 5 nearest demonstrations' arrays (candidates 1);
- ``krr``: kernel ridge regression of the arrays on the situation (candidates 1);
- ``krr+nn``: the cheapest of the regression and the 14 nearest (candidates 15).

Writes OUTPUT/table.md (per size and predictor: the human problem's and the robot's mean, median and
95th-percentile iterations, the median final cost over std's, the mean plan time) and
OUTPUT/iterations.png (the human problem's mean and p95 iterations, the robot's median and p95,
against the size).

    (echo 10 > /proc/self/autogroup; OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/library_size.py \\
        --library results/library_size/demos_exp2_1000.npz --std results/exp2/seed0 --tests 100 \\
        --output results/library_size [--scheduler tcp://HOST:8786])
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import as_completed

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pinsts.atomic import write_atomic, write_text  # noqa: E402
from pinsts.engine import executor  # noqa: E402
from pinsts.experiments import read_results, test_situations  # noqa: E402
from pinsts.library import load_library  # noqa: E402
from pinsts.plan import Method, plan  # noqa: E402
from pinsts.predictors import BlendedNeighbours, KernelRidge, NearestNeighbour, demonstration_costs  # noqa: E402

# predictor name -> (its factory on a metric, plan.Method.candidates)
PREDICTORS = {
    "1nn": (NearestNeighbour, 1),
    "best15": (NearestNeighbour, 15),
    "blend": (BlendedNeighbours, 1),
    "krr": (KernelRidge, 1),
    "krr+nn": (KernelRidge, 15),
}


def _solve(job) -> dict:
    """One combined plan: ``job`` = (size, predictor name, test index, situation, demos, their c_d,
    metric); ``wall_s`` includes the predictor's fit [s]."""
    size, name, index, situation, demos, costs, metric = job
    make, candidates = PREDICTORS[name]
    start = time.perf_counter()
    situations = [d.situation for d in demos]
    predictor = make(metric)
    predictor = (
        predictor.fit(situations, demos)
        if make is NearestNeighbour
        else predictor.fit(situations, demos, costs)
    )
    p = plan(situation, Method("combined", candidates=candidates), predictor)
    return {
        "size": size,
        "predictor": name,
        "test": index,
        "wall_s": time.perf_counter() - start,
        **{
            prob: {
                "iterations": r.iterations,
                "cost": float(r.cost),
                "converged": bool(r.converged),
                "time_s": r.time_s,
            }
            for prob, r in (("human", p.human), ("robot", p.robot))
        },
    }


def _solve_std(job) -> dict:
    index, situation = job
    p = plan(situation, "std")
    return {
        "test": index,
        **{
            prob: {"iterations": r.iterations, "cost": float(r.cost)}
            for prob, r in (("human", p.human), ("robot", p.robot))
        },
    }


def _read_jsonl(path: str) -> list[dict]:
    if not os.path.exists(path):
        return []
    with open(path, encoding="utf-8") as f:
        lines = f.read().split("\n")
    return [json.loads(line) for line in lines[:-1]]  # a torn last line is solved again


def _append(path: str, record: dict) -> None:
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


def table(records: list[dict], std: dict) -> tuple[str, dict]:
    """The markdown table and {(size, predictor): stats} of the records (``std``: test -> record)."""
    groups = {}
    for r in records:
        groups.setdefault((r["size"], r["predictor"]), []).append(r)
    lines = [
        "| demos | predictor | tests | human it. mean | median | p95 | robot it. mean | median | p95 | "
        "human cost / std (median) | robot cost / std (median) | converged | plan time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    stats = {}
    order = list(PREDICTORS)
    for size, name in sorted(groups, key=lambda k: (k[0], order.index(k[1]))):
        rs = sorted(groups[(size, name)], key=lambda r: r["test"])
        s = {"tests": len(rs)}
        for prob in ("human", "robot"):
            it = np.array([r[prob]["iterations"] for r in rs], dtype=float)
            ratio = np.array([r[prob]["cost"] / std[r["test"]][prob]["cost"] for r in rs])
            s[prob] = {
                "mean": it.mean(),
                "median": float(np.median(it)),
                "p95": float(np.percentile(it, 95)),
                "ratio": float(np.median(ratio[np.isfinite(ratio)])),
            }
        total = np.array([r["human"]["iterations"] + r["robot"]["iterations"] for r in rs], dtype=float)
        s["total_mean"], s["total_p95"] = float(total.mean()), float(np.percentile(total, 95))
        s["robot_capped"] = sum(r["robot"]["iterations"] >= 1000 for r in rs)
        s["converged"] = float(np.mean([r["human"]["converged"] and r["robot"]["converged"] for r in rs]))
        s["wall_s"] = float(np.mean([r["wall_s"] for r in rs]))
        stats[(size, name)] = s
        h, ro = s["human"], s["robot"]
        lines.append(
            f"| {size} | {name} | {len(rs)} | {h['mean']:.1f} | {h['median']:.0f} | {h['p95']:.0f} | {ro['mean']:.1f} | "
            f"{ro['median']:.0f} | {ro['p95']:.0f} | {h['ratio']:.4f} | {ro['ratio']:.4f} | "
            f"{100 * s['converged']:.0f}% | {s['wall_s']:.2f} |"
        )
    std_rows = [std[t] for t in sorted({r["test"] for r in records})]
    if std_rows:
        h = np.array([r["human"]["iterations"] for r in std_rows], dtype=float)
        ro = np.array([r["robot"]["iterations"] for r in std_rows], dtype=float)
        lines.append(
            f"| - | std | {len(std_rows)} | {h.mean():.1f} | {np.median(h):.0f} | {np.percentile(h, 95):.0f} | "
            f"{ro.mean():.1f} | {np.median(ro):.0f} | {np.percentile(ro, 95):.0f} | 1 | 1 | - | - |"
        )
    return "\n".join(lines) + "\n", stats


def figure(stats: dict, path: str) -> None:
    """Two panels against the library size: the human problem's mean and 95th-percentile iterations,
    the robot's median and 95th percentile (its mean is a few capped solves), per predictor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.0))
    for ax, prob, centre in ((axes[0], "human", "mean"), (axes[1], "robot", "median")):
        for name in PREDICTORS:
            rows = sorted((size, s) for (size, n), s in stats.items() if n == name)
            if not rows:
                continue
            sizes = [size for size, _ in rows]
            line = ax.plot(sizes, [s[prob][centre] for _, s in rows], "o-", label=f"{name} ({centre})")[0]
            ax.plot(
                sizes,
                [s[prob]["p95"] for _, s in rows],
                "s--",
                color=line.get_color(),
                alpha=0.6,
                label=f"{name} (p95)",
            )
        ax.set_xscale("log")
        ax.set_xlabel("demonstrations in the library")
        ax.set_ylabel(f"combined: {prob} iterations")
        ax.set_title(f"Experiment 2 tests: the {prob} problem")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    try:
        write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".png")
    finally:
        plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", required=True, help="the largest library (.npz); sizes are its first N")
    parser.add_argument("--sizes", default="15,50,200,1000")
    parser.add_argument("--predictors", default=",".join(PREDICTORS))
    parser.add_argument("--tests", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0, help="Experiment 2's test seed")
    parser.add_argument("--std", help="a finished experiment folder of the same seed (std's records)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--scheduler", help="a Dask scheduler's address (pinsts.engine)")
    parser.add_argument("--output", required=True, help="folder for records.jsonl, table.md, iterations.png")
    args = parser.parse_args()

    library = load_library(args.library)
    sizes = [int(s) for s in args.sizes.split(",")]
    names = args.predictors.split(",")
    unknown = [n for n in names if n not in PREDICTORS] + [
        str(s) for s in sizes if not 1 <= s <= len(library.demos)
    ]
    if unknown:
        parser.error(f"unknown predictor or size beyond the library: {', '.join(unknown)}")
    situations = test_situations(2, args.tests, args.seed)
    os.makedirs(args.output, exist_ok=True)
    path, std_path = os.path.join(args.output, "records.jsonl"), os.path.join(args.output, "std.jsonl")
    std = {}
    if args.std:
        for r in read_results(args.std):
            if r["test"] < args.tests:
                std[r["test"]] = {p: r["methods"]["std"][p] for p in ("human", "robot")}
    std.update({r["test"]: r for r in _read_jsonl(std_path)})
    done = {(r["size"], r["predictor"], r["test"]) for r in _read_jsonl(path)}
    costs = demonstration_costs(library.demos[: max(sizes)])  # c_d of each, replayed once (about 10 ms each)
    jobs = [
        (size, name, i, situations[i], library.demos[:size], costs[:size], library.metric)
        for size in sizes
        for name in names
        for i in range(args.tests)
        if (size, name, i) not in done
    ]
    std_jobs = [(i, situations[i]) for i in range(args.tests) if i not in std]
    print(f"{len(jobs)} combined plans and {len(std_jobs)} std plans to solve", flush=True)
    start = time.perf_counter()
    with executor(args.workers, args.scheduler) as pool:
        futures = [pool.submit(_solve_std, j) for j in std_jobs] + [pool.submit(_solve, j) for j in jobs]
        for n, future in enumerate(as_completed(futures), start=1):
            r = future.result()
            if "size" in r:
                _append(path, r)
            else:
                _append(std_path, r)
                std[r["test"]] = r
            if n % 10 == 0:
                print(f"{n}/{len(futures)} in {time.perf_counter() - start:.0f} s", flush=True)
    records = [
        r
        for r in _read_jsonl(path)
        if r["test"] < args.tests and r["size"] in sizes and r["predictor"] in names
    ]
    text, stats = table(records, std)
    write_text(os.path.join(args.output, "table.md"), text)
    figure(stats, os.path.join(args.output, "iterations.png"))
    print(text)


if __name__ == "__main__":
    main()
