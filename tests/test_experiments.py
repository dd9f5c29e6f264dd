"""Experiments: seeded situations, warm starts from demonstrations, resuming an interrupted run."""

from __future__ import annotations

import csv
import json
import sys
from dataclasses import asdict

import numpy as np
import pytest
from helpers import without_timing

from pinsts.demonstration import Demonstration
from pinsts.errors import PinstsError
from pinsts.experiments import (
    HEIGHT_LEVELS,
    MASS_LEVELS,
    R_LEVELS,
    demo_situations,
    normalised_cost_curves,
    read_results,
    run_experiment,
    statistics,
    table2_csv,
    table2_markdown,
)
from pinsts.experiments import test_situations as draw_tests
from pinsts.ilqr import Settings
from pinsts.library import Library, load_library, save_library, settings_signature
from pinsts.nearest import NearestNeighbour
from pinsts.plan import demonstration, plan
from pinsts.tasks.human import HumanTask, Situation
from pinsts.tasks.robot import RobotTask


def test_situations_follow_section_iv():
    demos1, demos2 = demo_situations(1, 30, 0), demo_situations(2, 30, 0)
    assert all(s.mass == 80 and s.height == 1.8 and set(s.weights) <= set(R_LEVELS) for s in demos1)
    assert all(s.mass in MASS_LEVELS and s.height in HEIGHT_LEVELS for s in demos2)
    # distinct: 30 draws from 125 levels would repeat one with probability 0.98 if drawn independently
    assert len(set(demos1)) == 30 and len(set(demos2)) == 30
    assert len(set(demo_situations(1, 125, 0))) == 125  # every level, once
    with pytest.raises(PinstsError, match="only 125 distinct"):
        demo_situations(1, 126, 0)
    tests2 = draw_tests(2, 200, 0)
    W = np.log10([s.weights for s in tests2])
    assert W.min() >= 0 and W.max() <= 4 and W.std() > 0.8  # log-uniform on [1, 1e4]
    assert all(60 <= s.mass <= 100 and 1.6 <= s.height <= 2.0 for s in tests2)
    assert len({s.mass for s in tests2}) == 200  # continuous, not the demo levels
    # seeded: the same seed gives the same draws, another seed other ones
    assert [s.weights for s in draw_tests(1, 5, 3)] == [s.weights for s in draw_tests(1, 5, 3)]
    assert [s.weights for s in draw_tests(1, 5, 3)] != [s.weights for s in draw_tests(1, 5, 4)]
    with pytest.raises(PinstsError):
        draw_tests(3, 5, 0)


def test_warm_start_from_a_demonstrations_own_situation_converges_at_once(tmp_path):
    situation = Situation(80.0, 1.8, (10.0, 100.0, 1.0))
    p = plan(situation, "std")
    assert p.converged
    # through a library file, as `pinsts solve --library` and the experiments read it
    meta = {"experiment": 1, "seed": 0, "failed_candidates": 0, "metric": "log", "versions": {}}
    meta.update(settings_signature(HumanTask(), RobotTask(), Settings()))
    path = save_library(tmp_path / "demos.npz", Library((demonstration(p),), meta))
    (demo,) = load_library(path).demos
    predictor = NearestNeighbour("log").fit([situation], [demo])
    for method in ("warm", "combined"):
        q = plan(situation, method, predictor)
        assert q.human.converged and q.human.iterations <= 2, (method, q.human.iterations)
        assert q.robot.converged and q.robot.iterations <= 2, (method, q.robot.iterations)
    # the projected joint angles are the least-squares fit of eq. (12): residual orthogonal to Psi
    from pinsts.primitives import basis, controls

    Phi = basis("rbf", p.human_ocp.T + 1, 5)
    residual = p.human.X[:, :5] - controls(Phi, demo.human_qw)
    assert np.abs(Phi.T @ residual).max() < 1e-8 * np.abs(Phi.T @ p.human.X[:, :5]).max()


def _csv_without_times(path):
    with open(path) as f:
        return [{k: v for k, v in row.items() if not k.startswith("time")} for row in csv.DictReader(f)]


def test_interrupted_experiment_resumes_to_the_same_files(tmp_path):
    # any library and a low iteration cap keep this quick: resuming does not depend on convergence
    demos = tuple(
        Demonstration(Situation(80.0, 1.8, (r, r, r)), np.zeros(35), np.zeros(56), np.zeros(25), np.zeros(40))
        for r in (1.0, 100.0)
    )
    settings = Settings(max_iter=8)
    signature = settings_signature(HumanTask(), RobotTask(), settings)
    library = Library(demos, {"experiment": 1, "seed": 0, "metric": "log", **signature})
    kwargs = dict(tests=3, demos=2, seed=5, workers=2, library=library, settings=settings)
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    run_experiment(1, str(whole), **kwargs)
    partial = run_experiment(1, str(cut), stop_after=1, **kwargs)
    assert partial["finished"] == 1 and not (cut / "table2.md").exists()
    (finished,) = (cut / "results.jsonl").read_text().splitlines()
    with open(cut / "results.jsonl", "a") as f:
        f.write('{"test": 2, "methods": {"std"')  # a line torn by the interruption
    final = run_experiment(1, str(cut), **kwargs)
    assert final["finished"] == 3
    # the finished test is not run again: its line (with its timings) is kept, no test is written twice,
    # and the finished journal is in test order (the tests finish in any order)
    lines = (cut / "results.jsonl").read_text().splitlines()
    assert finished in lines and len(lines) == 3
    assert [json.loads(line)["test"] for line in lines] == [0, 1, 2]
    assert without_timing(read_results(str(cut))) == without_timing(read_results(str(whole)))
    assert _csv_without_times(cut / "table2.csv") == _csv_without_times(whole / "table2.csv")
    for name in ("table2.md", "fig2.png", "summary.json", "config.json"):
        assert (cut / name).exists() and (whole / name).exists()
    # the folder extends to more tests: the three kept, one more solved
    kept = (cut / "results.jsonl").read_text()
    assert run_experiment(1, str(cut), **{**kwargs, "tests": 4})["finished"] == 4
    assert (cut / "results.jsonl").read_text().startswith(kept)
    assert json.loads((cut / "config.json").read_text())["tests"] == 4
    # other settings, or fewer tests, are refused with the setting named
    with pytest.raises(PinstsError, match="seed = 5, this run has 6"):
        run_experiment(1, str(cut), **{**kwargs, "seed": 6})
    with pytest.raises(PinstsError, match="solver.max_iter = 8, this run has 9"):
        run_experiment(
            1,
            str(cut),
            **{
                **kwargs,
                "settings": Settings(max_iter=9),
                "library": Library(demos, {**library.meta, "solver": asdict(Settings(max_iter=9))}),
            },
        )
    with pytest.raises(PinstsError, match="--tests 4 or more"):
        run_experiment(1, str(cut), **{**kwargs, "tests": 3})
    # a library made with other settings is refused, naming the setting
    with pytest.raises(PinstsError, match="solver.max_iter = 8, this problem has 9"):
        run_experiment(1, str(tmp_path / "other"), **{**kwargs, "settings": Settings(max_iter=9)})
    assert not (tmp_path / "other").exists()


def test_a_warm_start_is_used_only_when_it_costs_less_than_the_cold_start():
    from pinsts.ilqr import Settings, solve
    from pinsts.plan import better_start
    from pinsts.tasks.human import Situation, cold_start, human_problem

    ocp = human_problem(Situation(80.0, 1.8, (10.0, 10.0, 10.0)))
    cold = cold_start(ocp)
    better = solve(ocp, cold, settings=Settings(max_iter=5)).w
    worse = cold + 50.0 * np.random.default_rng(0).normal(size=ocp.nw)
    assert better_start(ocp, better, cold).w is better
    assert better_start(ocp, worse, cold).w is cold


def test_the_human_imitation_weight_is_kappa_times_the_neighbours_cost():
    from pinsts.plan import Method

    situation = Situation(80.0, 1.8, (10.0, 100.0, 1.0))
    p = plan(situation, "std", settings=Settings(max_iter=10))
    predictor = NearestNeighbour("log").fit([situation], [demonstration(p)])
    other = Situation(80.0, 1.8, (30.0, 100.0, 3.0))
    one = Settings(max_iter=0)  # both stay at the cold start: the same motion, the same deviation
    q = plan(other, Method("imitation", kappa_human=0.5), predictor, settings=one, with_robot=False)
    # c_d is the demonstration's own emulation cost: its weights rolled out on its own problem
    assert q.lambda_human == pytest.approx(0.5 * p.human.cost, rel=1e-12)
    # the imitation term is what separates the total cost from the emulation cost
    lam = q.lambda_human
    fixed = plan(other, Method("imitation", lambda_human=2 * lam), predictor, settings=one, with_robot=False)
    assert fixed.lambda_human == 2 * lam
    extra, extra_fixed = q.human.total_cost - q.human.cost, fixed.human.total_cost - fixed.human.cost
    assert extra > 0 and extra_fixed == pytest.approx(2 * extra, rel=1e-12)
    assert plan(other, "std", settings=one, with_robot=False).lambda_human is None
    for bad in (dict(kappa_human=-1.0), dict(lambda_robot=float("nan")), dict(lambda_human=-2.0)):
        with pytest.raises(PinstsError, match="imitation weights"):
            Method("combined", **bad)


def test_workers_never_exceed_the_tests_and_the_shipped_library_is_reused(tmp_path, monkeypatch):
    import pinsts.experiments.run as ex
    from pinsts.library import SHIPPED

    asked = []
    real_executor = ex.executor
    monkeypatch.setattr(ex, "executor", lambda workers, scheduler=None, timeout=None: asked.append(workers) or real_executor(workers))
    # the shipped Experiment 1 library is the one this run would build: copied, not rebuilt (no pool)
    out = tmp_path / "e"
    ex.run_experiment(1, str(out), tests=1, workers=12, stop_after=0)
    assert (out / "demos.npz").read_bytes() == open(SHIPPED[1], "rb").read() and asked == []
    # one test, twelve workers asked for: one process
    settings = Settings(max_iter=2)
    signature = settings_signature(HumanTask(), RobotTask(), settings)
    demos = (Demonstration(Situation(80.0, 1.8, (1.0, 1.0, 1.0)), *(np.zeros(n) for n in (35, 56, 25, 40))),)
    library = Library(demos, {"experiment": 1, "seed": 0, "metric": "log", **signature})
    ex.run_experiment(1, str(tmp_path / "f"), tests=1, demos=1, workers=12, library=library, settings=settings)
    assert asked == [1]


def test_the_interrupt_message_says_that_rerunning_resumes(tmp_path, monkeypatch, capsys):
    import pinsts.experiments.run as ex
    from pinsts.cli import main

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ex, "run_experiment", interrupted)
    assert main(["experiment", "--experiment", "1", "--output", str(tmp_path / "e")]) == 130
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "rerun the same command to resume" in line

# --- statistics, Table II and Fig. 2 on hand-made records ------------------------------------------


def _records(human, robot):
    """Records of len(list) tests from {method: [(iterations, time_s, converged, cost, costs), ...]}."""
    n = len(human["std"])
    return [
        {
            "test": i,
            "methods": {
                m: {
                    problem: dict(zip(("iterations", "time_s", "converged", "cost", "costs"), rows[m][i]))
                    for problem, rows in (("human", human), ("robot", robot))
                }
                for m in human
            },
        }
        for i in range(n)
    ]


HUMAN = {  # per test: iterations, time_s, converged, cost, costs
    "std": [(1, 0.5, True, 10.0, [1.0]), (2, 1.0, False, 20.0, [1.0]), (9, 3.0, True, 40.0, [1.0])],
    "warm": [(3, 0.2, True, 10.0, [1.0]), (3, 0.2, True, 30.0, [1.0]), (6, 0.8, True, 40.0, [1.0])],
    "imitation": [(0, 0.1, False, 20.0, [1.0]), (4, 0.1, False, 20.0, [1.0]), (8, 0.4, True, 20.0, [1.0])],
    "combined": [(5, 1.0, True, 5.0, [1.0]), (5, 1.0, True, 30.0, [1.0]), (5, 1.0, True, 80.0, [1.0])],
}
ROBOT = {m: [(10 * (i + 1), 2.0, True, 1.0 + i, [1.0]) for i in range(3)] for m in HUMAN}


def test_statistics_are_means_and_deviations_over_tests_and_median_cost_ratios():
    """By hand: std iterations 1, 2, 9: mean 4, population std sqrt(38 / 3) = 3.5590 (the median 2
    would be another figure); times 0.5, 1, 3: 1.5 +- sqrt(3.5 / 3); 2 of 3 converged; warm's cost
    ratios 1, 1.5, 1: median 1 (mean 1.1667); imitation's 2, 1, 0.5: median 1."""
    stats = statistics(_records(HUMAN, ROBOT))
    s = stats["human"]["std"]
    assert s["iterations"] == pytest.approx(4.0) and s["iterations_std"] == pytest.approx(np.sqrt(38 / 3))
    assert s["time_s"] == pytest.approx(1.5) and s["time_s_std"] == pytest.approx(np.sqrt(3.5 / 3))
    assert s["converged"] == pytest.approx(2 / 3) and s["cost_ratio"] == 1.0
    w, i, c = stats["human"]["warm"], stats["human"]["imitation"], stats["human"]["combined"]
    assert w["iterations"] == pytest.approx(4.0) and w["iterations_std"] == pytest.approx(np.sqrt(2.0))
    assert w["cost_ratio"] == pytest.approx(1.0) and w["converged"] == 1.0
    assert i["iterations"] == pytest.approx(4.0) and i["cost_ratio"] == pytest.approx(1.0)
    assert i["converged"] == pytest.approx(1 / 3)
    assert c["iterations"] == 5.0 and c["iterations_std"] == 0.0 and c["cost_ratio"] == pytest.approx(1.5)
    r = stats["robot"]["warm"]  # iterations 10, 20, 30; cost ratios all 1
    assert r["iterations"] == pytest.approx(20.0) and r["iterations_std"] == pytest.approx(np.sqrt(200 / 3))
    assert r["time_s_std"] == 0.0 and r["cost_ratio"] == 1.0


def test_table2_prints_the_statistics():
    """The rows of the hand-computed statistics above, as Table II's markdown and csv print them."""
    stats = statistics(_records(HUMAN, ROBOT))
    md = table2_markdown(stats, 1)
    assert md.startswith("Experiment 1:")
    assert "| Human assistance prediction | STD | 4.00 ± 3.56 | 1.500 ± 1.080 | 67% | 1.0000 |" in md
    assert "| Human assistance prediction | Combined | 5.00 ± 0.00 | 1.000 ± 0.000 | 100% | 1.5000 |" in md
    assert "| The robot controller | Only warm start | 20.00 ± 8.16 | 2.000 ± 0.000 | 100% | 1.0000 |" in md
    rows = table2_csv(stats).splitlines()
    assert rows[0] == "problem,method,iterations,iterations_std,time_s,time_s_std,converged,cost_ratio"
    assert "human,std,4.0000,3.5590,1.50000,1.08012,0.6667,1.000000" in rows
    assert "human,imitation,4.0000,3.2660,0.20000,0.14142,0.3333,1.000000" in rows
    assert len(rows) == 9


def test_fig2_divides_by_the_lowest_cost_at_iteration_60_then_averages():
    """Test 0: std's cost falls 100, 99, ... (40 at iteration 60), imitation's stops at 10 after 3
    iterations (then held): the lowest at 60 is 10, so std's curve starts at 10 and is 4 at 60; warm
    [50, 20] gives 5 then 2. Test 1: constant costs 4, 8, 2, 2, lowest 2. The means of the two."""
    costs = [
        {"std": list(range(100, 29, -1)), "warm": [50, 20], "imitation": [80, 60, 40, 10], "combined": [30, 25]},
        {"std": [4], "warm": [8], "imitation": [2], "combined": [2]},
    ]
    human = {m: [(0, 0.0, True, c[m][-1], c[m]) for c in costs] for m in costs[0]}
    robot = {m: [(0, 0.0, True, 1.0, [3.0, 1.0])] * 2 for m in costs[0]}
    curves = normalised_cost_curves(_records(human, robot), "human")
    assert all(c.shape == (61,) for c in curves.values())
    assert curves["std"][0] == pytest.approx((10 + 2) / 2) and curves["std"][60] == pytest.approx((4 + 2) / 2)
    assert curves["std"][30] == pytest.approx((7 + 2) / 2)
    assert curves["warm"][0] == pytest.approx((5 + 4) / 2) and curves["warm"][60] == pytest.approx((2 + 4) / 2)
    assert curves["imitation"][2] == pytest.approx((4 + 1) / 2) and curves["imitation"][3] == pytest.approx(1.0)
    assert curves["combined"][60] == pytest.approx((2.5 + 1) / 2)
    robot_curves = normalised_cost_curves(_records(human, robot), "robot")
    assert np.allclose(robot_curves["std"], [3.0] + [1.0] * 60)
    short = normalised_cost_curves(_records(human, robot), "human", n=1)  # lowest at iteration 1
    assert short["std"] == pytest.approx([(100 / 20 + 2) / 2, (99 / 20 + 2) / 2])


def test_fig2_with_no_test_left_gives_nan_curves_and_still_draws(tmp_path):
    """Every test's robot cost still infinite at iteration 60 (each first rollout diverged): no test is
    left to average, so each curve is 61 NaNs (not np.mean's scalar NaN), and the figure is drawn."""
    from pinsts.experiments import draw_fig2

    human = {m: [(0, 0.0, True, 1.0, [2.0, 1.0])] for m in ("std", "warm", "imitation", "combined")}
    robot = {m: [(0, 0.0, False, float("inf"), [float("inf")])] for m in human}
    curves = normalised_cost_curves(_records(human, robot), "robot")
    assert all(c.shape == (61,) and np.all(np.isnan(c)) for c in curves.values())
    draw_fig2([(1, _records(human, robot))], str(tmp_path / "fig2.png"))
    assert (tmp_path / "fig2.png").stat().st_size > 0


# --- building a library: candidates that do not converge are replaced ------------------------------

FAILING = {1, 3}  # candidate positions whose fake standard solve "does not converge"


def _fake_solve_demo(args):
    """Stands in for ``experiments._solve_demo`` (no solve): a demonstration that records the
    candidate's position in its weights, None for the FAILING ones."""
    situation = args[0]
    position = demo_situations(1, 15, 0).index(situation)
    if position in FAILING:
        return None, {"converged": False}
    return Demonstration(situation, np.full(1, position), np.zeros(1), np.zeros(1), np.zeros(1)), {}


def test_build_library_replaces_candidates_that_do_not_converge(monkeypatch):
    """Of candidates 0, 1, 2, 3, 4, ... the fake solves fail 1 and 3: a library of 3 holds candidates
    0, 2, 4 in that order, counts the 2 failures, and records its settings; when too few converge the
    build is refused."""
    from pinsts.experiments import run as experiments
    from pinsts.experiments import build_library
    from pinsts.library import settings_signature
    from pinsts.tasks.human import HumanTask
    from pinsts.tasks.robot import RobotTask

    monkeypatch.setattr(experiments, "_solve_demo", _fake_solve_demo)
    library = build_library(1, count=3, seed=0, workers=1)
    assert [int(d.human_w[0]) for d in library.demos] == [0, 2, 4]
    assert [d.situation for d in library.demos] == [demo_situations(1, 15, 0)[i] for i in (0, 2, 4)]
    meta = library.meta
    assert (meta["experiment"], meta["seed"], meta["count"], meta["failed_candidates"]) == (1, 0, 3, 2)
    assert meta["metric"] == "log" and library.metric == "log"
    assert {k: meta[k] for k in ("scene", "human_task", "robot_task", "solver")} == settings_signature(
        HumanTask(), RobotTask(), Settings()
    )
    monkeypatch.setattr(sys.modules[__name__], "FAILING", set(range(1, 15)))  # only candidate 0 converges
    with pytest.raises(PinstsError, match="only 1 of 5 demonstrations converged"):
        build_library(1, count=5, seed=0, workers=1)


def _zero_demo(args):
    """A stand-in standard solve: a demonstration of zero weights with the real problems' sizes."""
    return Demonstration(args[0], np.zeros(35), np.zeros(56), np.zeros(25), np.zeros(40)), {}


def _no_solve(args):
    raise AssertionError("the library was built again instead of read")


def _one_iteration_test(args):
    """A stand-in for ``experiments._run_test``: every method one iteration from cost 2 to 1."""
    record = {"iterations": 1, "converged": True, "status": "converged", "time_s": 0.1, "cost": 1.0}
    methods = {m: {p: {**record, "costs": [2.0, 1.0]} for p in ("human", "robot")} for m in HUMAN}
    s = args[1]
    situation = {"mass": s.mass, "height": s.height, "weights": list(s.weights)}
    return {"test": args[0], "situation": situation, "methods": methods, "neighbour": 0}


def test_an_experiment_builds_its_library_into_its_folder_and_reads_it_back(tmp_path, monkeypatch):
    """Without a library the run builds one (stand-in solves and tests) into OUTPUT/demos.npz with
    this run's settings; resuming reads that file instead of building again; another demonstration
    count is refused."""
    from pinsts.experiments import run as experiments

    monkeypatch.setattr(experiments, "_solve_demo", _zero_demo)
    monkeypatch.setattr(experiments, "_run_test", _one_iteration_test)
    kwargs = {"tests": 1, "demos": 2, "seed": 0, "workers": 1, "settings": Settings(max_iter=2)}
    out = tmp_path / "e"
    run_experiment(1, str(out), **kwargs)
    library = load_library(out / "demos.npz")
    assert [d.situation for d in library.demos] == demo_situations(1, 2, 0)
    assert library.meta["solver"]["max_iter"] == 2 and library.meta["scene"]["T"] == 100
    monkeypatch.setattr(experiments, "_solve_demo", _no_solve)
    assert run_experiment(1, str(out), **kwargs)["finished"] == 1
    with pytest.raises(PinstsError, match="holds 2 demonstrations of seed 0, this run asks for 3"):
        run_experiment(1, str(out), **{**kwargs, "demos": 3})


def test_a_finished_journal_is_rewritten_in_test_order_line_for_line(tmp_path):
    from pinsts.experiments import _sort_by_test

    lines = ['{"test": 2, "x": 1.0000000000000002}\n', '{"test": 0, "x": 3}\n', '{"test": 1, "x": [1, 2]}\n']
    path = tmp_path / "results.jsonl"
    path.write_text("".join(lines))
    _sort_by_test(str(path))
    assert path.read_text() == lines[1] + lines[2] + lines[0]
