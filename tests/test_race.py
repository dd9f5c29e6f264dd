"""The robust method (issue 37): a race of the cold start against the memory of motion, whose memory can
only shorten a solve; the race's rule, the polish, and a poor teacher."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from pinsts.errors import PinstsError
from pinsts.ilqr import ILQRResult, Settings, Solver
from pinsts.library import SHIPPED, load_library
from pinsts.plan import Method, plan, polish
from pinsts.race import race
from pinsts.situation import Situation
from pinsts.tasks import human as human_task
from pinsts.tasks.human import human_problem

# a poor teacher (Experiment 1's body): with only the shipped library's demonstration 0 (R = (100, 1e4,
# 1e4)), combined takes about 135 iterations where std takes 88, and ends about 7% above std's cost
POOR_SITUATION = Situation(80.0, 1.8, (7562.0, 5658.0, 2.0))
POOR_TEACHER = 0


def _fake(iterations: int, converges: bool, cost: float, made: list, gate: threading.Event | None = None):
    """A run that 'iterates' up to ``iterations`` times, asking ``stop`` before each, and records how far it
    got in ``made``; ``gate``: wait for it before the first iteration (the other run finishes first)."""

    def run(stop):
        if gate is not None:
            gate.wait(5.0)
        i = 0
        while i < iterations and not stop(i):
            i += 1
        stopped = i < iterations
        made.append(i)
        status = "stopped" if stopped else ("converged" if converges else "max_iterations")
        result = ILQRResult(
            w=np.zeros(1), X=np.zeros((2, 1)), U=np.zeros((1, 1)), iterations=i, converged=status == "converged",
            status=status, time_s=0.0, cost=cost, costs=np.full(i + 1, cost), total_cost=cost,
        )
        return result

    return run


@pytest.mark.parametrize("parallel", [True, False])
def test_the_race_keeps_the_fewest_iterations_and_stops_the_other(parallel):
    made_slow, made_fast = [], []
    out = race({"slow": _fake(50, True, 1.0, made_slow), "fast": _fake(7, True, 2.0, made_fast)}, parallel)
    assert out.race["kept"] == "fast"
    assert out.iterations == 7 and out.cost == 2.0
    assert out.race["runs"]["slow"]["status"] in ("stopped", "converged")
    assert made_fast == [7]
    if not parallel:  # one after the other, the slow run first: it converges, the fast one wins anyway
        assert made_slow == [50]


def test_a_run_is_stopped_only_beyond_the_winners_count():
    """The slow run starts after the fast one has converged in 7: it is stopped before its 8th iteration."""
    gate = threading.Event()
    made_slow = []
    runs = {"slow": _fake(50, True, 1.0, made_slow, gate), "fast": _fake(7, True, 2.0, [])}
    thread_result = {}

    def go():
        thread_result["out"] = race(runs, parallel=True)

    t = threading.Thread(target=go)
    t.start()
    # the fast run is on the caller's thread of the race (the last): give it time, then open the gate
    t.join(0.5)
    gate.set()
    t.join(5.0)
    assert thread_result["out"].race["kept"] == "fast"
    assert thread_result["out"].race["runs"]["slow"] == {"iterations": 8, "status": "stopped"}
    for _ in range(500):  # the race did not wait for the slow run's thread to end: it ends on its own
        if made_slow:
            break
        time.sleep(0.01)
    assert made_slow == [8]  # iterations 0..7 allowed (7 could still tie), stopped asking at 8


def test_equal_counts_keep_the_lower_cost_then_the_first_run():
    assert race({"a": _fake(5, True, 3.0, []), "b": _fake(5, True, 2.0, [])}, False).race["kept"] == "b"
    assert race({"a": _fake(5, True, 2.0, []), "b": _fake(5, True, 2.0, [])}, False).race["kept"] == "a"


def test_with_none_converged_the_race_keeps_the_lowest_cost_and_counts_the_longest():
    out = race({"a": _fake(30, False, 3.0, []), "b": _fake(12, False, 2.0, [])}, True)
    assert out.race["kept"] == "b" and out.iterations == 30 and not out.converged


def test_an_error_in_a_run_reaches_the_caller():
    def broken(stop):
        raise PinstsError("broken run")

    with pytest.raises(PinstsError, match="broken run"):
        race({"broken": broken, "fine": _fake(3, True, 1.0, [])}, True)


def test_a_solve_asked_to_stop_ends_stopped_at_that_count():
    ocp = human_problem(Situation(80.0, 1.8, (1.0, 1.0, 1.0)))
    full = Solver(ocp).solve(human_task.cold_start(ocp))
    assert full.iterations > 5
    part = Solver(ocp).solve(human_task.cold_start(ocp), stop=lambda i: i >= 5)
    assert (part.iterations, part.status, part.converged) == (5, "stopped", False)
    assert part.costs.tolist() == full.costs[:6].tolist()  # the same iterates up to the stop


def test_polish_ends_at_the_emulation_costs_own_optimum():
    """combined's solution (with its imitation term) solved on without it: no higher emulation cost, and
    the convergence rule of the emulation cost alone holds where it ends."""
    library = load_library(SHIPPED[1])
    situation = Situation(80.0, 1.8, (317.0, 2198.0, 44.0))
    p = plan(situation, "combined", library.predictor(), with_robot=False)
    polished = polish(p.human_ocp, p.human, Settings())
    assert polished.converged
    assert polished.cost <= p.human.cost
    assert polished.iterations > p.human.iterations  # its iterations counted after combined's
    assert polished.costs[: p.human.iterations + 1].tolist() == p.human.costs.tolist()
    solver = Solver(p.human_ocp)
    end = solver.evaluate(polished.w)
    assert solver.converged(solver.direction(end), end)


def test_a_polish_given_up_keeps_the_solution_it_started_from():
    """Within ``patience`` iterations or not at all: a polish that needs more keeps the combined solution
    as it was (converged by its own rule), its iterations counted, its curve ending at the kept cost."""
    library = load_library(SHIPPED[1])
    situation = Situation(80.0, 1.8, (317.0, 2198.0, 44.0))
    p = plan(situation, "combined", library.predictor(), with_robot=False)
    full = polish(p.human_ocp, p.human, Settings())
    assert full.iterations - p.human.iterations >= 2  # the premise: the polish needs more than one
    given_up = polish(p.human_ocp, p.human, Settings(), patience=1)
    assert given_up.converged and given_up.status == "converged"
    assert given_up.iterations == p.human.iterations + 1
    assert np.array_equal(given_up.w, p.human.w) and given_up.cost == p.human.cost
    assert len(given_up.costs) == given_up.iterations + 1 and given_up.costs[-1] == p.human.cost


def test_robust_is_the_same_on_one_thread_and_on_two():
    library = load_library(SHIPPED[1])
    situation = Situation(80.0, 1.8, (317.0, 2198.0, 44.0))
    a = plan(situation, Method("robust", parallel=True), library.predictor())
    b = plan(situation, Method("robust", parallel=False), library.predictor())
    for x, y in ((a.human, b.human), (a.robot, b.robot)):
        assert (x.iterations, x.status, x.race["kept"]) == (y.iterations, y.status, y.race["kept"])
        assert x.cost == pytest.approx(y.cost, rel=1e-12)


def test_a_poor_teacher_makes_combined_worse_and_robust_no_worse_than_std():
    """A library whose one demonstration misleads: combined is slower and costlier than std; robust takes
    at most std's iterations and ends at no more than std's cost (1e-4: 10x the stopping tolerance)."""
    library = load_library(SHIPPED[1])
    poor = replace(library, demos=[library.demos[POOR_TEACHER]]).predictor()
    std = plan(POOR_SITUATION, "std", with_robot=False)
    combined = plan(POOR_SITUATION, "combined", poor, with_robot=False)
    robust = plan(POOR_SITUATION, Method("robust", parallel=False), poor, with_robot=False)
    assert combined.human.iterations > std.human.iterations  # the teacher misleads ...
    assert combined.human.cost > 1.02 * std.human.cost  # ... into a costlier optimum
    assert robust.human.converged
    assert robust.human.iterations <= std.human.iterations
    assert robust.human.cost <= std.human.cost * (1 + 1e-4)


@pytest.mark.parametrize("bad", [0.0, 1.0, -1e-3, float("nan")])
def test_a_bad_polish_tolerance_is_refused(bad):
    with pytest.raises(PinstsError, match="polish_tol"):
        Method("robust", polish_tol=bad)
