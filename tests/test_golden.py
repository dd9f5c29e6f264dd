"""Golden figures: deterministic outputs the README quotes, recomputed by the code (issue 20).

The expected values come from independent runs, not from this test: the README's table of
``benchmarks/bench_ilqr.py`` (iterations of the standard and the disabled subject's solves), the
pinsts rows of its Crocoddyl comparison for the cheapest situation (``results/bench_vs_crocoddyl.txt``,
situation 2: iterations and final costs of the four methods), and one committed experiment record per
experiment (``results/exp1/seed0``, ``results/exp2/seed0``: the cheapest test of each). A change that moves any of them fails here, and the README and results must then be redone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pinsts import core
from pinsts.experiments import _run_test
from pinsts.experiments import test_situations as draw_tests
from pinsts.ilqr import Settings, solve
from pinsts.library import SHIPPED, load_library, settings_signature
from pinsts.models import human, robot
from pinsts.plan import plan
from pinsts.tasks import human as human_task
from pinsts.tasks import robot as robot_task
from pinsts.tasks.human import HumanTask, Situation
from pinsts.tasks.robot import RobotTask

RESULTS = Path(__file__).resolve().parent.parent / "results"
# what a committed record's costs are held to on every path and CPU (test_an_experiment_record_is_reproduced)
START_RTOL = 1e-9  # the first cost of each solve: its start's one rollout
FINAL_RTOL = 1e-4  # the final cost: 10 x the solver's stopping tolerance (Settings().tol = 1e-5)

# README, "Time per iteration" table (bench_ilqr.py, method std, cold start, 80 kg, 1.8 m)
BENCH_ILQR = {(1.0, 1.0, 1.0): (17, 5), (1.0, 1000.0, 10.0): (28, 8)}
# README / results/bench_vs_crocoddyl.txt, situation 2 (the second draw of seed 7, R = (7.96, 15.9,
# 3120)), pinsts rows: method -> (iterations, final cost to 4 significant digits)
VS_CROCODDYL = {"std": (23, 67.22), "warm": (5, 66.67), "imitation": (11, 66.7), "combined": (5, 66.7)}


@pytest.mark.parametrize("weights", list(BENCH_ILQR), ids=["standard", "disabled"])
def test_bench_ilqr_iterations_match_the_readme(weights):
    """bench_ilqr.py's two subjects, both problems from their cold starts, as the benchmark builds them."""
    situation = Situation(80.0, 1.8, weights)
    h = human(situation.mass, situation.height)
    hocp = human_task.human_problem(situation, HumanTask(), agent=h)
    hres = solve(hocp, human_task.cold_start(hocp), settings=Settings())
    rocp = robot_task.robot_problem(h, hocp, hres, RobotTask(), r=robot())
    rres = solve(rocp, robot_task.cold_start(rocp), settings=Settings())
    assert hres.converged and rres.converged
    assert (hres.iterations, rres.iterations) == BENCH_ILQR[weights]


def test_bench_vs_crocoddyl_pinsts_rows_match_the_readme():
    """bench_vs_crocoddyl.py's situation 2 (80 kg, 1.8 m, R the second seed-7 draw), the human problem
    with each method from the shipped Experiment 1 library, as the benchmark plans it."""
    rng = np.random.default_rng(7)
    rng.uniform(0.0, 4.0, 3)  # situation 1
    situation = Situation(80.0, 1.8, tuple(float(r) for r in 10.0 ** rng.uniform(0.0, 4.0, 3)))
    assert situation.weights == pytest.approx((7.96, 15.9, 3120.0), rel=2e-3)
    predictor = load_library(SHIPPED[1]).predictor()
    for method, (iterations, cost) in VS_CROCODDYL.items():
        result = plan(situation, method, predictor, with_robot=False).human
        assert result.converged and result.iterations == iterations, (method, result.iterations)
        assert float(f"{result.cost:.4g}") == cost, (method, result.cost)


def _cheapest_record(folder: Path) -> dict:
    """The committed record whose solves took the least time (to keep this test fast)."""
    records = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]
    return min(records, key=lambda r: sum(p["time_s"] for m in r["methods"].values() for p in m.values()))


@pytest.mark.parametrize("path", ["python", "compiled"])
@pytest.mark.parametrize("experiment", [1, 2])
def test_an_experiment_record_is_reproduced(experiment, path, monkeypatch):
    """One test of the committed experiment, rerun with its own library and weights: the same
    situation, neighbour, statuses and iteration counts, and the same costs at the start and the end
    (timings aside), alike on every path (the Python path, the compiled core with or without its
    AVX2/FMA kernels) and every CPU.

    What is held to what: the records were written on one machine; another CPU, or another path,
    rounds differently (the kernels' fused multiply-adds, the order of a sum), and the difference
    grows along a solve (measured: the whole cost history of a record reproduced to 1e-9 on the CPU
    that wrote it, 1e-8 relative apart from iteration 9 on another). So:

    - statuses and iteration counts exactly: a rounding difference that changed a step's acceptance
      or the stopping decision is a change of the solver's behaviour;
    - the first cost of each history (``START_RTOL`` = 1e-9): the start's one rollout and cost, no
      iteration to amplify rounding (on the other CPU above the histories agreed to 1e-9 up to
      iteration 9; here, over the 8 cheapest tests of each experiment's seed 0, the Python path is
      2.4e-10 relative from the records at worst, the core's own recursion 3.7e-10);
    - the final cost (``FINAL_RTOL`` = 1e-4): the solver stops when the predicted relative decrease is
      at most ``Settings().tol`` = 1e-5, so two converged solves of one problem, one a rounding away
      from the other, are only known to agree to about ``tol`` relative. Measured on another machine:
      a median 3e-13 relative, 3.5e-9 at worst but for one 4-iteration robot ``imitation`` solve at
      1.9e-5, inside ``tol``; 10 x ``tol`` leaves room for that and fails a real change of optimum.

    The bit-for-bit check is ``tools/fingerprint.py``, run by hand on one machine."""
    monkeypatch.setenv(core.ENV, path)
    folder = RESULTS / f"exp{experiment}" / "seed0"
    config = json.loads((folder / "config.json").read_text())
    tasks = (HumanTask(), RobotTask(), Settings())
    assert FINAL_RTOL == 10 * tasks[2].tol
    library = load_library(folder / "demos.npz", expect=settings_signature(*tasks))
    assert {k: config[k] for k in ("scene", "human_task", "robot_task", "solver")} == json.loads(
        json.dumps(settings_signature(*tasks))
    )
    golden = _cheapest_record(folder)
    index = golden["test"]
    situation = draw_tests(experiment, config["tests"], config["seed"])[index]
    weights = (config["imitation"]["kappa_human"], config["imitation"]["lambda_robot"], config["neighbour"]["candidates"])
    record = _run_test((index, situation, library, *tasks, weights))
    assert record["situation"] == golden["situation"] and record["neighbour"] == golden["neighbour"]
    assert {m: record["ok"][m] for m in golden["ok"]} == golden["ok"]  # records before robust lack it
    solves = [(m, p, record["methods"][m][p], want) for m, ps in golden["methods"].items() for p, want in ps.items()]
    solves += [(m, "shared_robot", record["shared_robot"][m], want) for m, want in golden["shared_robot"].items()]
    for method, problem, got, want in solves:
        label = str((experiment, index, method, problem))
        assert (got["status"], got["iterations"]) == (want["status"], want["iterations"]), label
        assert len(got["costs"]) == len(want["costs"]), label
        np.testing.assert_allclose(got["costs"][0], want["costs"][0], rtol=START_RTOL, err_msg=label)
        np.testing.assert_allclose(got["costs"][-1], want["costs"][-1], rtol=FINAL_RTOL, err_msg=label)
