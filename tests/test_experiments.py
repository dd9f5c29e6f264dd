"""Experiments: seeded situations, warm starts from demonstrations, resuming an interrupted run."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict

import numpy as np
import pytest

from pinsts.errors import PinstsError
from pinsts.experiments import (
    HEIGHT_LEVELS,
    MASS_LEVELS,
    R_LEVELS,
    demo_situations,
    read_results,
    run_experiment,
)
from pinsts.experiments import test_situations as draw_tests
from pinsts.ilqr import Settings
from pinsts.memory import Demonstration, Library, NearestNeighbour, settings_signature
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


def test_warm_start_from_a_demonstrations_own_situation_converges_at_once():
    situation = Situation(80.0, 1.8, (10.0, 100.0, 1.0))
    p = plan(situation, "std")
    assert p.converged
    demo = demonstration(p)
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


def _strip_times(records):
    out = []
    for r in records:
        r = json.loads(json.dumps(r))
        for m in r["methods"].values():
            for prob in m.values():
                prob.pop("time_s")
        for solve in r.get("shared_robot", {}).values():
            solve.pop("time_s")
        out.append(r)
    return out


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
    with open(cut / "results.jsonl", "a") as f:
        f.write('{"test": 2, "methods": {"std"')  # a line torn by the interruption
    final = run_experiment(1, str(cut), **kwargs)
    assert final["finished"] == 3
    assert _strip_times(read_results(str(cut))) == _strip_times(read_results(str(whole)))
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
    assert better_start(ocp, better, cold) is better
    assert better_start(ocp, worse, cold) is cold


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
    import pinsts.experiments as ex
    from pinsts.memory import SHIPPED

    asked = []
    real_pool = ex._pool
    monkeypatch.setattr(ex, "_pool", lambda workers: asked.append(workers) or real_pool(workers))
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
    import pinsts.experiments as ex
    from pinsts.cli import main

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ex, "run_experiment", interrupted)
    assert main(["experiment", "--experiment", "1", "--output", str(tmp_path / "e")]) == 130
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "rerun the same command to resume" in line
