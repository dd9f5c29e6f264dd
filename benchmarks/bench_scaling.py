"""How a pinsts iteration's cost grows with the horizon T and the number of bases (issue 7).

The human assistance prediction problem (80 kg, 1.8 m, R = (10, 10, 10)) from the cold start, a fixed
number of iterations (``Settings(max_iter=5)``; none converges that early), so the time measured is
the time per iteration. Two sweeps:

- horizon T in (50, 100, 200, 400) over the same 2 s of motion (dt = 2.0 / T), 5 RBFs per channel;
- bases per channel in (5, 10, 20, 40) at T = 100.

Per case: time per iteration (median and best over ``--reps`` solves: on a machine shared with other
jobs the best is the steadier estimate of the intrinsic cost, and the figure and the fit use it), rollouts per iteration (line search and
geodesic probe), peak traced memory (``tracemalloc``, a separate solve: tracing slows numpy), and the
ratio to the Pinocchio derivative floor ``T * t(pin.computeABADerivatives)`` (the bare analytical
derivatives of one step, on the same model, timed here). Where the time goes in an iteration: the
solver's stages timed by wrappers (the damped steps: the line-search trials and the geodesic probe, each
a rollout with its cost terms, one call on the compiled core; the linearisation: A and B, the law's Jacobians, the sensitivity recursion and the cost
terms' Jacobian in w, one call on the compiled core; the Gauss-Newton assembly, the rest). The exponent of time per iteration in T
is fitted by least squares on the log-log points.

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_scaling.py [--reps 7] [--figure docs/scaling.png]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pinocchio as pin

from pinsts import core
from pinsts.ilqr import Settings, Solver
from pinsts.scene import Scene
from pinsts.tasks.human import HumanTask, Situation, cold_start, human_problem

SITUATION = Situation(80.0, 1.8, (10.0, 10.0, 10.0))
HORIZONS = (50, 100, 200, 400)
BASES = (5, 10, 20, 40)
STAGES = ("damped steps", "linearisation", "Gauss-Newton assembly", "other")


class Clock:
    """The seconds of each stage of a solve (a solver's ``timer``: it changes nothing of the solve)."""

    def __init__(self):
        self.clock = dict.fromkeys(STAGES, 0.0)

    def __call__(self, stage: str, seconds: float) -> None:
        if stage in self.clock:
            self.clock[stage] += seconds


def derivative_floor(ocp, calls: int = 2000) -> float:
    """Seconds of one bare ``pin.computeABADerivatives`` on the problem's model (best of 7 blocks)."""
    model = ocp.plant.model
    data = model.createData()
    rng = np.random.default_rng(0)
    q, v, tau = rng.uniform(-1, 1, model.nv), rng.uniform(-1, 1, model.nv), rng.uniform(-20, 20, model.nv)
    blocks = []
    for _ in range(7):
        start = time.perf_counter()
        for _ in range(calls):
            pin.computeABADerivatives(model, data, q, v, tau)
        blocks.append((time.perf_counter() - start) / calls)
    return float(np.min(blocks))


def measure(task: HumanTask, reps: int, iterations: int, scene: Scene = Scene(), backend: str = "compiled") -> dict:
    ocp = human_problem(SITUATION, task, scene)
    settings = Settings(max_iter=iterations)
    w0 = cold_start(ocp)
    per_iter, clocks, rollouts = [], [], []
    for _ in range(reps):
        clock = Clock()
        solver = Solver(ocp, None, settings, backend, timer=clock)
        r = solver.solve(w0)
        assert r.iterations == iterations, (
            f"T={scene.T}, n_basis={task.n_basis}: stopped after {r.iterations} ({r.status})"
        )
        per_iter.append(r.time_s / r.iterations)
        clocks.append(clock.clock)
        rollouts.append(solver.evaluations / r.iterations)
    tracemalloc.start()
    Solver(ocp, None, settings, backend).solve(w0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    i = int(np.argsort(per_iter)[len(per_iter) // 2])
    total = sum(clocks[i].values())
    clock = dict(clocks[i])
    clock["other"] = per_iter[i] * iterations - total
    floor = scene.T * derivative_floor(ocp)
    return {
        "T": scene.T,
        "n_basis": task.n_basis,
        "nw": ocp.nw,
        "time_per_iter_s": float(np.median(per_iter)),
        "best_per_iter_s": float(np.min(per_iter)),
        "rollouts_per_iter": float(np.median(rollouts)),
        "peak_mb": peak / 2**20,
        "floor_s": floor,
        "share": {k: v / (per_iter[i] * iterations) for k, v in clock.items()},
    }


def print_table(rows, title):
    print(f"\n{title}\n")
    print(
        "| T | dt [s] | bases/channel | nw | time/iteration, median [ms] | best [ms] | rollouts/iteration "
        "| floor T*ABA-derivs [ms] | best iteration/floor | peak memory [MB] |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['T']} | {2.0 / r['T']:.4g} | {r['n_basis']} | {r['nw']} | {1e3 * r['time_per_iter_s']:.2f} | "
            f"{1e3 * r['best_per_iter_s']:.2f} | {r['rollouts_per_iter']:.1f} | {1e3 * r['floor_s']:.2f} | "
            f"{r['best_per_iter_s'] / r['floor_s']:.1f} | {r['peak_mb']:.1f} |"
        )


def figure(by_T, by_basis, path: Path, python_by_T=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    T = np.array([r["T"] for r in by_T])
    t = np.array([1e3 * r["best_per_iter_s"] for r in by_T])
    f = np.array([1e3 * r["floor_s"] for r in by_T])
    m = np.array([r["peak_mb"] for r in by_T])
    ax[0].loglog(T, t, "o-", label="pinsts iteration, compiled core (best of reps)")
    if python_by_T is not None:
        tp = np.array([1e3 * r["best_per_iter_s"] for r in python_by_T])
        ax[0].loglog(T, tp, "d-", color="tab:green", label="pinsts iteration, Python path")
    ax[0].loglog(T, f, "s--", label="floor: T x computeABADerivatives")
    ax[0].loglog(T, t[0] * T / T[0], ":", color="gray", label="linear in T")
    ax[0].set_xlabel("horizon T (dt = 2 s / T), 5 RBFs per channel")
    ax[0].set_ylabel("time [ms]")
    ax0 = ax[0].twinx()
    ax0.plot(T, m, "^-", color="tab:red", label="peak memory")
    ax0.set_ylabel("peak traced memory [MB]", color="tab:red")
    lines = ax[0].get_lines() + ax0.get_lines()
    ax[0].legend(lines, [ln.get_label() for ln in lines], loc="upper left", fontsize=8)
    ax[0].set_xticks(T, [str(x) for x in T])
    n = np.array([r["n_basis"] for r in by_basis])
    tb = np.array([1e3 * r["best_per_iter_s"] for r in by_basis])
    mb = np.array([r["peak_mb"] for r in by_basis])
    ax[1].semilogx(n, tb, "o-", label="pinsts iteration, T = 100 (best of reps)")
    ax[1].set_ylim(0, 1.15 * tb.max())
    ax[1].set_xlabel("bases per channel")
    ax[1].set_ylabel("time [ms]")
    ax[1].set_xticks(n, [str(x) for x in n])
    ax1 = ax[1].twinx()
    ax1.plot(n, mb, "^-", color="tab:red", label="peak memory")
    ax1.set_ylabel("peak traced memory [MB]", color="tab:red")
    lines = ax[1].get_lines() + ax1.get_lines()
    ax[1].legend(lines, [ln.get_label() for ln in lines], loc="upper left", fontsize=8)
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    for a in ax:
        a.xaxis.set_minor_formatter(NullFormatter())
    ax[0].yaxis.set_major_formatter(ScalarFormatter())
    ax[0].yaxis.set_minor_formatter(NullFormatter())
    fig.suptitle("pinsts batch iLQR: cost of one iteration (human assistance prediction)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--iterations", type=int, default=5)
    ap.add_argument(
        "--figure", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "scaling.png"
    )
    a = ap.parse_args(argv)
    runs = {}
    for backend in ("python", "compiled"):  # the Python path and the compiled core, in one run
        by_T = [measure(HumanTask(), a.reps, a.iterations, Scene(T=T, dt=2.0 / T), backend) for T in HORIZONS]
        by_basis = [measure(HumanTask(n_basis=n), a.reps, a.iterations, Scene(), backend) for n in BASES]
        runs[backend] = (by_T, by_basis)
    print(
        f"pinsts {a.iterations} iterations from the cold start, median of {a.reps}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; "
        f"the compiled core's recursion: {core.kernels()}"
    )
    for backend, (by_T, by_basis) in runs.items():
        path = "compiled core" if backend == "compiled" else "Python path"
        print_table(by_T, f"{path}, horizon (5 RBFs per channel, 2 s of motion):")
        T = np.array([r["T"] for r in by_T], dtype=float)
        slope = np.polyfit(np.log(T), np.log([r["best_per_iter_s"] for r in by_T]), 1)[0]
        slope_med = np.polyfit(np.log(T), np.log([r["time_per_iter_s"] for r in by_T]), 1)[0]
        print(
            f"\n{path}: fitted exponent of time per iteration in T: {slope:.2f} on the best times, {slope_med:.2f} on the medians (1 = linear)"
        )
        print_table(by_basis, f"{path}, bases per channel (T = 100, dt = 0.02 s):")
    by_T, by_basis = runs[True]
    print("\nWhere an iteration's time goes (share of the wall time):\n")
    print("| T | bases | " + " | ".join(STAGES) + " |")
    print("|---:|---:|" + "---:|" * len(STAGES))
    for r in by_T + by_basis:
        print(
            f"| {r['T']} | {r['n_basis']} | "
            + " | ".join(f"{100 * r['share'][s]:.0f}%" for s in STAGES)
            + " |"
        )
    figure(by_T, by_basis, a.figure, runs[False][0])
    print(f"\nfigure: {a.figure}")
    return {"by_T": by_T, "by_basis": by_basis, "exponent_T": slope}


if __name__ == "__main__":
    main()
