"""pinsts against Crocoddyl's FDDP on the human assistance prediction problem, measured in one run (issue 7).

The same problem in both (``pinsts.refine.human``: same model, integrator, T, dt, damping, control law and
cost, checked term by term by ``tests/test_crocoddyl_cost.py``). Per test situation (Experiment 1:
80 kg, 1.8 m, R drawn log-uniformly in [1, 1e4], seeded) and method:

- pinsts ``std`` (cold start: zero CP weights, i.e. hold the posture by g(q)), ``warm`` (the nearest
  demonstration's CP weights), ``imitation`` and ``combined`` (``pinsts.plan.plan(..., with_robot=False)``);
- Crocoddyl FDDP ``cold`` (u = 0: the same motion as pinsts' cold start) and ``warm`` (the neighbour's
  controls at full rate, ``u = Psi w``, and their rollout as states);
- pinsts ``refined``: ``combined``, then FDDP from its solution, as ``Method(refine=True)`` does
  (``pinsts.refine``), its time counted from the plan's start.

The demonstrations are the shipped Experiment 1 library when it exists and matches the settings,
else a library built here (solved std problems, R_j drawn from {1, 10, 100, 1000, 10000}).

Stopping rules differ, so the solvers are compared at equal cost as well as at their own stops:

- pinsts: stop when the Gauss-Newton step predicts a relative decrease <= tol = 1e-5 (``pinsts.ilqr``);
- FDDP: stop when ``|d1 + d2/2| < th_stop = 1e-9``, the absolute decrease expected from a full step
  (crocoddyl ``SolverDDP::stoppingCriteria``), or at ``--maxiter``.

Crocoddyl optimises the full-rate controls, a larger space than pinsts' control primitives, so its
optimum is lower. "Equal cost" for a pair of runs is the higher of their two final costs (the one both
reach): each solver's time to first get within 1% of it. Wall times are medians over ``--reps`` runs
(the iterations and costs are deterministic), single-threaded, problem construction excluded for both.

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_vs_crocoddyl.py            # a few minutes
    OMP_NUM_THREADS=1 python benchmarks/bench_vs_crocoddyl.py --quick    # about a minute
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np

from pinsts.demonstration import Demonstration
from pinsts.errors import PinstsError
from pinsts.ilqr import Settings
from pinsts.library import SHIPPED, Library, load_library, settings_signature
from pinsts.plan import joint_angle_weights, plan
from pinsts.primitives import basis
from pinsts.refine import primitives_start
from pinsts.refine.human import croco_problem, pinsts_cost, solve_fddp
from pinsts.scene import Scene
from pinsts.tasks.human import HumanTask, Situation, human_problem, solve_human
from pinsts.tasks.robot import RobotTask

PINSTS_METHODS = ("std", "warm", "imitation", "combined")
REFINED = "refined"  # combined, then refined over full-rate controls (pinsts.refine, Method(refine=True))
CROCO_METHODS = ("cold", "warm")
GRID = (1.0, 10.0, 100.0, 1000.0, 10000.0)


@dataclass
class Run:
    """One solve: iterations, status, wall time [s], final emulation cost, and its trace (times, costs)."""

    iterations: int
    status: str
    time_s: float
    cost: float
    times: np.ndarray
    costs: np.ndarray

    def time_to(self, target: float) -> float:
        """Wall time [s] at which the cost first is <= target (inf if never)."""
        hit = np.nonzero(self.costs <= target)[0]
        return float(self.times[hit[0]]) if hit.size else np.inf


def build_library(n: int, task: HumanTask, rng: np.random.Generator) -> tuple[Library, str]:
    """The shipped Experiment 1 library if usable, else n demonstrations solved here."""
    try:
        lib = load_library(SHIPPED[1], expect=settings_signature(task, RobotTask(), Settings()))
        return lib, f"shipped {os.path.relpath(SHIPPED[1])} ({len(lib.demos)} demos)"
    except PinstsError as e:  # absent or made with other settings
        reason = str(e).split(":")[0]
    Phi_states = basis(task.basis, Scene().T + 1, task.n_basis)
    demos, start = [], time.perf_counter()
    for _ in range(n):
        s = Situation(80.0, 1.8, tuple(float(r) for r in rng.choice(GRID, 3)))
        _, res = solve_human(s, task)
        demos.append(
            Demonstration(s, res.w, np.zeros(0), joint_angle_weights(Phi_states, res.X[:, :5]), np.zeros(0))
        )
    lib = Library(tuple(demos), {"metric": "log"})
    return lib, f"built here: {n} std solves in {time.perf_counter() - start:.1f} s ({reason})"


def run_pinsts(situation: Situation, method: str, predictor, task: HumanTask) -> Run:
    stamps, costs = [], []

    def callback(problem, iteration, state):
        stamps.append(time.perf_counter())
        costs.append(state.cost)

    p = plan(situation, method, predictor, human_task=task, with_robot=False, callback=callback)
    end = time.perf_counter()
    r = p.human
    start = end - r.time_s  # plan returns right after the solve; its time_s excludes the model build
    times = np.concatenate([[0.0], np.array(stamps) - start])
    return Run(r.iterations, r.status, r.time_s, r.cost, times, np.array(r.costs))


def run_refined(situation: Situation, predictor, task: HumanTask, problem) -> Run:
    """pinsts ``combined``, then its refinement by FDDP on ``problem`` (the situation's human problem in
    Crocoddyl, built beforehand) from the primitives' solution, as ``Method(refine=True)`` does; times
    from the plan's start, the primitives' solve included."""
    t0 = time.perf_counter()
    p = plan(situation, "combined", predictor, human_task=task, with_robot=False)
    u0 = primitives_start(p.human_ocp, p.human)
    t_primitives = time.perf_counter() - t0
    _, trace, converged, wall = solve_fddp(problem, u0)
    times = np.concatenate([[0.0], t_primitives + np.array(trace.times)])
    costs = np.concatenate([[p.human.costs[0]], trace.costs])
    status = "converged" if converged else "stopped"
    return Run(len(trace.costs) - 1, status, t_primitives + wall, float(trace.costs[-1]), times, costs)


def run_croco(problem, u0: np.ndarray, maxiter: int) -> Run:
    solver, trace, converged, wall = solve_fddp(problem, u0, maxiter=maxiter)
    status = (
        "converged" if converged else ("max_iterations" if len(trace.costs) - 1 >= maxiter else "stopped")
    )
    return Run(
        len(trace.costs) - 1, status, wall, float(solver.cost), np.array(trace.times), np.array(trace.costs)
    )


def median_runs(runs: list[Run]) -> Run:
    """The first run with the median wall time (iterations and costs are the same in every run)."""
    med = float(np.median([r.time_s for r in runs]))
    first = runs[0]
    assert all(r.iterations == first.iterations for r in runs), "runs should be deterministic"
    return Run(first.iterations, first.status, med, first.cost, first.times, first.costs)


def equal_cost(a: list[Run], b: list[Run]) -> tuple[float, float, float]:
    """(target, median time of a, median time of b) to first get within 1% of the higher final cost."""
    target = 1.01 * max(a[0].cost, b[0].cost)
    return (
        target / 1.01,
        float(np.median([r.time_to(target) for r in a])),
        float(np.median([r.time_to(target) for r in b])),
    )


def fmt_time(t: float) -> str:
    return "never" if not np.isfinite(t) else f"{t:.3f}"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 situation, 2 repetitions, 5 demos")
    ap.add_argument("--tests", type=int, default=None, help="test situations (default 3, quick 1)")
    ap.add_argument("--reps", type=int, default=None, help="repetitions per solve (default 3, quick 2)")
    ap.add_argument(
        "--demos", type=int, default=None, help="demonstrations if none shipped (default 15, quick 5)"
    )
    ap.add_argument("--maxiter", type=int, default=1000, help="FDDP iteration cap")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--json", type=str, default=None, help="also write the results to this JSON file")
    a = ap.parse_args(argv)
    tests = a.tests or (1 if a.quick else 3)
    reps = a.reps or (2 if a.quick else 3)
    n_demos = a.demos or (5 if a.quick else 15)
    task, scene = HumanTask(), Scene()
    rng = np.random.default_rng(a.seed)
    lib, lib_note = build_library(n_demos, task, rng)
    predictor = lib.predictor()
    import crocoddyl
    import pinocchio

    print(
        f"human assistance prediction, T={scene.T}, dt={scene.dt}, {task.n_basis} RBFs/channel; "
        f"pinocchio {pinocchio.__version__}, crocoddyl {crocoddyl.__version__}, OMP_NUM_THREADS="
        f"{os.environ.get('OMP_NUM_THREADS')}; {reps} reps; library: {lib_note}"
    )
    results = []
    for k in range(tests):
        R = tuple(float(r) for r in 10.0 ** rng.uniform(0.0, 4.0, 3))
        s = Situation(80.0, 1.8, R)
        ocp = human_problem(s, task)
        # the neighbour pinsts' warm method starts from (pinsts.plan's rule), also FDDP's warm start
        demo = plan(s, "warm", predictor, human_task=task, with_robot=False).demo
        problem = croco_problem(ocp)
        starts = {"cold": np.zeros((ocp.T, ocp.plant.nu)), "warm": ocp.weights_to_controls(demo.human_w)}
        runs: dict[tuple[str, str], list[Run]] = {}
        for _ in range(reps):  # interleaved: every case once per repetition
            for m in PINSTS_METHODS:
                runs.setdefault(("pinsts", m), []).append(run_pinsts(s, m, predictor, task))
            runs.setdefault(("pinsts", REFINED), []).append(run_refined(s, predictor, task, problem))
            for m in CROCO_METHODS:
                runs.setdefault(("crocoddyl", m), []).append(run_croco(problem, starts[m], a.maxiter))
        # Crocoddyl's final controls, costed by pinsts (the same function: a check)
        us = np.array(solve_fddp(problem, starts["cold"], maxiter=a.maxiter)[0].us)
        check = (
            abs(pinsts_cost(ocp, us) - runs[("crocoddyl", "cold")][0].cost)
            / runs[("crocoddyl", "cold")][0].cost
        )
        med = {key: median_runs(v) for key, v in runs.items()}
        label = (
            "R = ("
            + ", ".join(f"{r:.3g}" for r in R)
            + "), neighbour ("
            + ", ".join(f"{r:.3g}" for r in demo.situation.weights)
            + ")"
        )
        print(
            f"\n### situation {k + 1}: {label}; pinsts cost of FDDP's cold solution: rel. diff {check:.1e}\n"
        )
        print(
            "| solver | method | iterations | status | wall time [s] | final cost | croco/pinsts time | croco/pinsts cost |"
        )
        print("|---|---|---:|---|---:|---:|---:|---:|")
        counterpart = {"std": "cold", "warm": "warm", "imitation": "cold", "combined": "cold", REFINED: "cold"}
        for (solver, m), r in med.items():
            ratio_t = ratio_c = ""
            if solver == "pinsts":
                c = med[("crocoddyl", counterpart[m])]
                ratio_t = f"{c.time_s / r.time_s:.2f} (vs {counterpart[m]})"
                ratio_c = f"{c.cost / r.cost:.3f}"
            print(
                f"| {solver} | {m} | {r.iterations} | {r.status} | {r.time_s:.3f} | {r.cost:.4g} | {ratio_t} | {ratio_c} |"
            )
        print("\nAt equal cost (the higher final cost of the pair; time to first get within 1% of it):\n")
        print(
            "| pinsts method | vs Crocoddyl | equal cost | pinsts time [s] | Crocoddyl time [s] | pinsts/croco time |"
        )
        print("|---|---|---:|---:|---:|---:|")
        eq = {}
        for m in PINSTS_METHODS + (REFINED,):
            for cm in CROCO_METHODS:
                target, tp, tc = equal_cost(runs[("pinsts", m)], runs[("crocoddyl", cm)])
                eq[f"{m}/{cm}"] = {"cost": target, "pinsts_s": tp, "croco_s": tc}
                print(
                    f"| {m} | {cm} | {target:.4g} | {fmt_time(tp)} | {fmt_time(tc)} | {(tp / tc if tc > 0 else float('inf')):.3f} |"
                )
        # the target: pinsts combined reaches Crocoddyl-cold's final cost within 1% in <= 1/10 of its time
        cc = med[("crocoddyl", "cold")]
        t_comb = float(np.median([r.time_to(1.01 * cc.cost) for r in runs[("pinsts", "combined")]]))
        print(
            f"\ntarget: pinsts combined within 1% of Crocoddyl-cold's final cost {cc.cost:.4g}: "
            + (
                f"in {t_comb:.3f} s = {t_comb / cc.time_s:.3f} of FDDP's {cc.time_s:.3f} s"
                if np.isfinite(t_comb)
                else f"never (its optimum over the primitives is {med[('pinsts', 'combined')].cost:.4g}); at equal cost "
                f"{eq['combined/cold']['cost']:.4g}: {eq['combined/cold']['pinsts_s']:.3f} s vs FDDP "
                f"{eq['combined/cold']['croco_s']:.3f} s, ratio {eq['combined/cold']['pinsts_s'] / eq['combined/cold']['croco_s']:.3f}"
            )
        )
        results.append(
            {
                "weights": R,
                "neighbour": demo.situation.weights,
                "runs": {
                    f"{solver}/{m}": {
                        "iterations": r.iterations,
                        "status": r.status,
                        "time_s": r.time_s,
                        "cost": r.cost,
                    }
                    for (solver, m), r in med.items()
                },
                "equal_cost": eq,
                "cost_check": check,
            }
        )
    if tests > 1:
        print("\n### over the situations (geometric mean of the per-situation ratios)\n")
        print(
            "| pinsts method | vs Crocoddyl | croco/pinsts time at own stops | pinsts/croco time at equal cost |"
        )
        print("|---|---|---:|---:|")
        for m in PINSTS_METHODS + (REFINED,):
            for cm in CROCO_METHODS:
                own = [
                    r["runs"][f"crocoddyl/{cm}"]["time_s"] / r["runs"][f"pinsts/{m}"]["time_s"]
                    for r in results
                ]
                pairs = [
                    (r["equal_cost"][f"{m}/{cm}"]["pinsts_s"], r["equal_cost"][f"{m}/{cm}"]["croco_s"])
                    for r in results
                ]
                # a Crocoddyl start already at the equal cost takes 0 s: no ratio for that situation
                at = [tp / tc for tp, tc in pairs if tc > 0]
                g = lambda v: float(np.exp(np.mean(np.log(v)))) if v else float("nan")
                skipped = len(pairs) - len(at)
                note = f" (without {skipped} where Crocoddyl starts there)" if skipped else ""
                print(f"| {m} | {cm} | {g(own):.2f} | {g(at):.3f}{note} |")
    out = {
        "task": {"T": scene.T, "dt": scene.dt, "n_basis": task.n_basis},
        "reps": reps,
        "library": lib_note,
        "tests": results,
    }
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return out


if __name__ == "__main__":
    main()
