"""Dynamics layer: Crocoddyl's ``problem.calc`` + ``problem.calcDiff`` against pinsts (issue 7, phase 1).

Over a T-step trajectory of the same plant (the pinsts plant in Crocoddyl, ``pinsts.refine.models``; empty
cost models, so only the dynamics and their derivatives are timed), measured side by side in one run
(cases interleaved, each repetition timing a block of calls, the median kept):

- ``croco calc+calcDiff``: our twin, the force through the Python actuation ``tau - b v + J^T F``;
- ``croco calc+calcDiff (C++ act.)``: the same problem with Crocoddyl's ``ActuationModelFull``
  (no force, no damping: the Python callbacks' cost and Crocoddyl's own floor);
- ``pinsts trajectory_derivatives``: A_t, B_t along the trajectory;
- ``pinsts rollout + trajectory_derivatives``: the like-for-like of calc + calcDiff (states too).

Run single-threaded::

    OMP_NUM_THREADS=1 python benchmarks/bench_crocoddyl_dynamics.py [--reps 15] [--T 100]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import time

import crocoddyl
import numpy as np

from pinsts.dynamics import rollout, trajectory_derivatives
from pinsts.models import coupled_plant, human, human_plant, robot
from pinsts.refine.models import free_fwd_dynamics, shooting_problem


def _block_time(fn, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls


def _cpp_problem(plant, x0: np.ndarray, T: int) -> crocoddyl.ShootingProblem:
    state = crocoddyl.StateMultibody(plant.model)
    actuation = crocoddyl.ActuationModelFull(state)

    def node(dt):
        costs = crocoddyl.CostModelSum(state, actuation.nu)
        return crocoddyl.IntegratedActionModelEuler(free_fwd_dynamics(state, actuation, costs), dt)

    return crocoddyl.ShootingProblem(x0, [node(plant.dt)] * T, node(0.0))


def bench_plant(plant, T: int, reps: int, rng: np.random.Generator) -> dict[str, float]:
    """Median seconds per trajectory of each case, the cases interleaved within every repetition."""
    nv, data = plant.nv, plant.create_data()
    x0 = np.concatenate([rng.uniform(-0.5, 0.5, nv), np.zeros(nv)])
    X = np.concatenate([rng.uniform(-1.0, 1.0, (T + 1, nv)), rng.uniform(-2.0, 2.0, (T + 1, nv))], axis=1)
    U = np.concatenate([rng.uniform(-50.0, 50.0, (T, nv)), rng.uniform(-100.0, 100.0, (T, 2))], axis=1)
    xs, us = list(X), list(U)
    us_cpp = [u[:nv].copy() for u in U]
    problem = shooting_problem(plant, x0, T)
    problem_cpp = _cpp_problem(plant, x0, T)

    def croco():
        problem.calc(xs, us)
        problem.calcDiff(xs, us)

    def croco_cpp():
        problem_cpp.calc(xs, us_cpp)
        problem_cpp.calcDiff(xs, us_cpp)

    def pinsts_both():
        rollout(plant, data, X[0], U)
        trajectory_derivatives(plant, data, X[:-1], U)

    cases = {
        "croco calc+calcDiff": croco,
        "croco calc+calcDiff (C++ act.)": croco_cpp,
        "pinsts trajectory_derivatives": lambda: trajectory_derivatives(plant, data, X[:-1], U),
        "pinsts rollout + trajectory_derivatives": pinsts_both,
    }
    for fn in cases.values():  # warm up
        fn()
    samples = {key: [] for key in cases}
    for _ in range(reps):
        for key, fn in cases.items():
            samples[key].append(_block_time(fn, 3))
    return {key: float(np.median(s)) for key, s in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=15)
    parser.add_argument("--T", type=int, default=100)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    h = human(80.0, 1.8)
    plants = {"human (nv=5)": human_plant(h, 0.02), "coupled (nv=10)": coupled_plant(h, robot(), 0.02)}
    print(f"T = {args.T}, median of {args.reps} reps, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
    print(f"crocoddyl {crocoddyl.__version__}")
    for name, plant in plants.items():
        res = bench_plant(plant, args.T, args.reps, rng)
        print(f"\n{name}")
        print(f"  {'case':42s} {'ms / trajectory':>16s} {'us / step':>10s}")
        for key, sec in res.items():
            print(f"  {key:42s} {1e3 * sec:16.3f} {1e6 * sec / args.T:10.1f}")
        ref = res["pinsts trajectory_derivatives"]
        print(
            f"  ratio croco calc+calcDiff / pinsts trajectory_derivatives: {res['croco calc+calcDiff'] / ref:.2f}"
        )
        print(
            "  ratio croco calc+calcDiff / pinsts rollout + trajectory_derivatives: "
            f"{res['croco calc+calcDiff'] / res['pinsts rollout + trajectory_derivatives']:.2f}"
        )
        print(
            "  ratio croco (C++ actuation, no force) / pinsts trajectory_derivatives: "
            f"{res['croco calc+calcDiff (C++ act.)'] / ref:.2f}"
        )


if __name__ == "__main__":
    main()
