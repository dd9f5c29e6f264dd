"""Cost of the dynamics layer relative to Pinocchio's own ABA derivatives (issue 2, target ratio <= 2).

For the human plant (5 joints) and the coupled human-robot plant (10 joints), measured side by side in
one run (the cases interleaved, each repetition timing a block of calls of about a millisecond; the
ratio is taken within each repetition and its median kept, which resists a loaded machine):

- ``pin.computeABADerivatives``: one bare call on the same model, the reference;
- ``trajectory_derivatives``: A_t, B_t of the step with the world force, per step of a T-step trajectory;
- ``step_derivatives``: one call (the step itself and its A, B);
- ``pin.aba``: one bare call, the reference for the rollout;
- ``rollout``: per step of a T-step rollout.

Run single-threaded::

    OMP_NUM_THREADS=1 python benchmarks/bench_dynamics.py [--reps 31] [--T 100]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pinocchio as pin

from pinsts.dynamics import rollout, step_derivatives, trajectory_derivatives
from pinsts.models import coupled_plant, human, human_plant, robot


def _block_time(fn, calls: int) -> float:
    """Seconds per call of ``fn`` over ``calls`` calls."""
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls


def bench_plant(plant, T: int, reps: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Seconds per step of each case in every repetition (reps,), the cases interleaved within each."""
    model, data, nv = plant.model, plant.create_data(), plant.nv
    X = np.concatenate([rng.uniform(-1.0, 1.0, (T + 1, nv)), rng.uniform(-2.0, 2.0, (T + 1, nv))], axis=1)
    U = np.concatenate([rng.uniform(-50.0, 50.0, (T, nv)), rng.uniform(-100.0, 100.0, (T, 2))], axis=1)
    q, v, tau = X[0, :nv], X[0, nv:], U[0, :nv]
    cases = {  # name: (call, steps per call, calls per block)
        "pin.computeABADerivatives": (lambda: pin.computeABADerivatives(model, data, q, v, tau), 1, 200),
        "trajectory_derivatives": (lambda: trajectory_derivatives(plant, data, X, U), T, 1),
        "step_derivatives": (lambda: step_derivatives(plant, data, X[0], U[0]), 1, 20),
        "pin.aba": (lambda: pin.aba(model, data, q, v, tau), 1, 400),
        "rollout": (lambda: rollout(plant, data, X[0], U), T, 1),
    }
    for fn, _, _ in cases.values():  # warm up
        fn()
    samples = {key: np.empty(reps) for key in cases}
    for r in range(reps):
        for key, (fn, steps, calls) in cases.items():
            samples[key][r] = _block_time(fn, calls) / steps
    return samples


def report(name: str, s: dict[str, np.ndarray]) -> None:
    """Median times, and the median over repetitions of each ratio taken within a repetition."""
    med = {key: 1e6 * float(np.median(v)) for key, v in s.items()}
    print(f"\n{name:<36} median [us]   ratio (median of per-rep ratios)")
    rows = [
        ("pin.computeABADerivatives", "pin.computeABADerivatives", None),
        ("trajectory_derivatives per step", "trajectory_derivatives", "pin.computeABADerivatives"),
        ("step_derivatives, 1 call", "step_derivatives", "pin.computeABADerivatives"),
        ("pin.aba", "pin.aba", None),
        ("rollout per step", "rollout", "pin.aba"),
    ]
    for label, key, ref in rows:
        ratio = "1.00x (reference)" if ref is None else f"{np.median(s[key] / s[ref]):.2f}x {ref}"
        print(f"  {label:<34} {med[key]:8.2f}      {ratio}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=31, help="interleaved repetitions (median kept)")
    parser.add_argument("--T", type=int, default=100, help="trajectory length [steps]")
    args = parser.parse_args()
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("note: run with OMP_NUM_THREADS=1 for stable figures")
    rng = np.random.default_rng(0)
    h = human(80.0, 1.8)
    plants = {"human (nv=5)": human_plant(h, 0.02), "coupled (nv=10)": coupled_plant(h, robot(), 0.02)}
    print(f"pin {pin.__version__}, numpy {np.__version__}, T={args.T}, {args.reps} interleaved reps, median")
    for name, plant in plants.items():
        report(name, bench_plant(plant, args.T, args.reps, rng))


if __name__ == "__main__":
    main()
