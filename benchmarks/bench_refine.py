"""The refinement against FDDP from scratch, on the human assistance prediction (issue 38).

For the first ``--tests`` test situations of each experiment (seed 0, the experiments' own draw), side by
side in one run:

- ``primitives``: pinsts ``combined`` with the shipped library (``plan(..., with_robot=False)``);
- ``refined``: that solution refined over full-rate controls by FDDP (``pinsts.refine``), the
  primitives' solve included in its time;
- ``neighbour``: FDDP from the neighbour's own refined solution (stored in the shipped library,
  ``pinsts demos --refine``), retargeted to this body along its motion (``pinsts.refine.neighbour_start``),
  the primitives' solve included (it chooses the neighbour): what ``Method(refine=True)`` does;
- ``cold``: FDDP from the cold start (u = 0: the posture held by g(q)).

Per situation: each run's final cost over FDDP-cold's, and its time to first get within 1% of
FDDP-cold's final cost over FDDP-cold's own time to get there. Summary: how many situations end within
1% (and 3%) of FDDP-cold's cost, and the geometric mean of the time ratios. And for the refined plan,
whether it still holds: the robot controller (eq. 8) solved on the refined prediction, both problems
converged, the person standing (``Plan.outcome``).

    OMP_NUM_THREADS=1 python benchmarks/bench_refine.py [--tests 20] [--json FILE]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import time

import numpy as np

from pinsts.experiments import test_situations
from pinsts.library import SHIPPED, check_refined, load_library
from pinsts.outcome import assess
from pinsts.plan import Method, plan
from pinsts.refine import neighbour_start, primitives_start
from pinsts.refine.human import croco_problem, solve_fddp
from pinsts.scene import Scene

RUNS = ("primitives", "refined", "neighbour")


def time_to(times, costs, target: float) -> float:
    """Wall time [s] at which the cost first is <= target (inf if never)."""
    hit = np.nonzero(np.asarray(costs) <= target)[0]
    return float(np.asarray(times)[hit[0]]) if hit.size else np.inf


def situation_row(situation, predictor) -> dict:
    """One situation: FDDP cold, the primitives, both refinements, and the refined plan's outcome."""
    t0 = time.perf_counter()
    p = plan(situation, Method("combined"), predictor, with_robot=False)
    t_prim = time.perf_counter() - t0
    ocp = p.human_ocp
    problem = croco_problem(ocp)
    _, cold, cold_ok, cold_s = solve_fddp(problem, np.zeros((ocp.T, ocp.plant.nu)))
    target = 1.01 * cold.costs[-1]
    row = {
        "mass": situation.mass, "height": situation.height, "weights": list(situation.weights),
        "cold": {"cost": cold.costs[-1], "iterations": len(cold.costs) - 1, "time_s": cold_s, "converged": cold_ok,
                 "to_1pct_s": time_to(cold.times, cold.costs, target)},
        "primitives": {"cost": p.human.cost, "iterations": p.human.iterations, "time_s": t_prim,
                       "to_1pct_s": 0.0 if p.human.cost <= target else np.inf},
    }
    agent = Scene().human(situation.mass, situation.height)
    starts = {
        "refined": primitives_start(ocp, p.human),
        "neighbour": neighbour_start(ocp, p.neighbour, p.demo.human_u, agent),
    }
    for name, u0 in starts.items():
        _, trace, ok, wall = solve_fddp(problem, u0)
        row[name] = {"cost": trace.costs[-1], "iterations": len(trace.costs) - 1, "time_s": t_prim + wall,
                     "converged": ok, "to_1pct_s": t_prim + time_to(trace.times, trace.costs, target)}
    held = plan(situation, Method("combined", refine=True), predictor)  # the refined plan, robot included
    row["refined"]["stands"] = bool(assess(held.human, held.robot).ok)  # both converged, the person stands
    row["refined"]["plan_holds"] = bool(held.outcome.ok)  # ... and the robot within its effort ratings
    row["refined"]["robot_iterations"] = held.robot.iterations
    row["refined"]["robot_effort_ratio"] = held.summary()["robot_effort"]["max_ratio"]
    unrefined = plan(situation, Method("combined"), predictor)
    row["primitives"]["robot_effort_ratio"] = unrefined.summary()["robot_effort"]["max_ratio"]
    return row


def gmean(v) -> float:
    v = [x for x in v if np.isfinite(x) and x > 0]
    return float(np.exp(np.mean(np.log(v)))) if v else float("nan")


def report(experiment: int, rows: list[dict]) -> None:
    print(f"\n### Experiment {experiment}: {len(rows)} situations (seed 0)\n")
    print("| # | m [kg] | h [m] | R | FDDP cold: cost, iterations, s to 1% | "
          + " | ".join(f"{n}: cost / cold, s to 1% / cold's" for n in RUNS)
          + " | refined plan: converged and standing, robot iterations, peak robot torque / rating (unrefined) |")
    print("|---:|---:|---:|---|---|" + "---|" * len(RUNS) + "---|")
    for k, r in enumerate(rows):
        c = r["cold"]
        cells = [f"{r[n]['cost'] / c['cost']:.4f}, {r[n]['to_1pct_s'] / c['to_1pct_s']:.3f}" for n in RUNS]
        R = ", ".join(f"{w:.3g}" for w in r["weights"])
        print(f"| {k} | {r['mass']:.1f} | {r['height']:.2f} | ({R}) | {c['cost']:.4g}, {c['iterations']}, "
              f"{c['to_1pct_s']:.2f} | " + " | ".join(cells) + f" | {r['refined']['stands']}, "
              f"{r['refined']['robot_iterations']}, {r['refined']['robot_effort_ratio']:.2f} "
              f"({r['primitives']['robot_effort_ratio']:.2f}) |")
    print()
    for n in RUNS:
        ratios = [r[n]["cost"] / r["cold"]["cost"] for r in rows]
        times = [r[n]["to_1pct_s"] / r["cold"]["to_1pct_s"] for r in rows]
        within1 = sum(x <= 1.01 for x in ratios)
        within3 = sum(x <= 1.03 for x in ratios)
        print(f"{n}: within 1% of FDDP-cold's cost in {within1} of {len(rows)}, within 3% in {within3}; "
              f"worst {max(ratios):.4f}; time to within 1% over FDDP-cold's, geometric mean {gmean(times):.3f} "
              f"(where reached: {sum(np.isfinite(times))} of {len(rows)})")
    stands = sum(r["refined"]["stands"] for r in rows)
    holds = sum(r["refined"]["plan_holds"] for r in rows)
    unrefined = sum(r["primitives"]["robot_effort_ratio"] <= 1.0 for r in rows)
    print(f"refined plans (the robot controller on the refined prediction): both problems converged and the person "
          f"standing in {stands} of {len(rows)}; the robot also within its effort ratings in {holds} "
          f"(unrefined plans: {unrefined})")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tests", type=int, default=20, help="test situations per experiment (default 20)")
    ap.add_argument("--experiments", default="1,2", help="which experiments (default 1,2)")
    ap.add_argument("--json", default=None, help="also write the rows to this JSON file")
    a = ap.parse_args(argv)
    import crocoddyl
    import pinocchio

    print(f"pinocchio {pinocchio.__version__}, crocoddyl {crocoddyl.__version__}, OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS')}; FDDP th_stop 1e-9, pinsts combined with the shipped libraries")
    out = {}
    for e in (int(x) for x in a.experiments.split(",")):
        library = load_library(SHIPPED[e])
        check_refined(library, SHIPPED[e])
        predictor = library.predictor()
        rows = [situation_row(s, predictor) for s in test_situations(e, 100, 0)[: a.tests]]
        report(e, rows)
        out[e] = rows
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return out


if __name__ == "__main__":
    main()
