"""The refinement (issue 38): the human prediction re-solved over full-rate controls by Crocoddyl's FDDP
from the primitives' solution, and the robot controller that follows it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("crocoddyl")

from pinsts.control import rollout  # noqa: E402
from pinsts.experiments import test_situations as draw_tests  # noqa: E402
from pinsts.ilqr import Solver  # noqa: E402
from pinsts.plan import Method, plan  # noqa: E402
from pinsts.refine import RefineSettings, primitives_start, refine_human  # noqa: E402
from pinsts.refine.human import croco_problem, solve_fddp  # noqa: E402
from pinsts.tasks.human import Situation, cold_start, human_problem  # noqa: E402

# Experiment 1's first seed-0 test (R = (2481, 10, 8)): FDDP converges from its cold start in about 30
# iterations (a second), so the refinement can be held to FDDP-cold's own optimum here
SITUATION = draw_tests(1, 100, 0)[0]


@pytest.fixture(scope="module")
def refined():
    """The std plan's human prediction and its refinement."""
    p = plan(SITUATION, "std", with_robot=False)
    return p, refine_human(p.human_ocp, p.human)


def test_the_refinement_ends_at_fddp_colds_optimum_below_the_primitives(refined):
    """From the primitives' solution the refinement ends where FDDP from the cold start ends (its
    optimum, within 0.1%: both stop on the same rule), below the primitives' optimum of the same cost
    (by more than 5% here), in fewer FDDP iterations than the cold start."""
    p, r = refined
    ocp = p.human_ocp
    _, cold, converged, _ = solve_fddp(croco_problem(ocp), np.zeros((ocp.T, ocp.plant.nu)))
    assert converged and r.converged and r.status == "converged"
    assert r.cost == pytest.approx(cold.costs[-1], rel=1e-3)
    assert r.cost < 0.95 * p.human.cost
    assert r.iterations < len(cold.costs) - 1
    assert r.costs[0] == pytest.approx(p.human.cost, rel=1e-8)  # FDDP starts on the primitives' solution
    assert np.all(np.diff(r.costs) <= 1e-9 * r.costs[0])  # FDDP never accepts a rise


def test_the_refined_solution_is_the_pinsts_rollout_of_its_full_rate_controls(refined):
    """The result's X, U are pinsts' own rollout of its open-loop controls (the human's control law adds
    its gravity torque), and its cost pinsts' cost of them: the same as FDDP's last cost to 1e-8."""
    p, r = refined
    ocp = p.human_ocp
    X, U = rollout(ocp.plant, ocp.law, ocp.plant.create_data(), ocp.x0, r.open_loop)
    np.testing.assert_array_equal(X, r.X)
    np.testing.assert_array_equal(U, r.U)
    assert r.cost == pytest.approx(Solver(ocp).evaluate_rollout(r.w, X, U).cost, rel=1e-12)
    assert r.cost == pytest.approx(r.costs[-1], rel=1e-8)
    assert r.open_loop.shape == (ocp.T, ocp.plant.nu) and np.array_equal(r.open_loop_controls(ocp), r.open_loop)
    # the warm start is the primitives' solution: its controls less the gravity feed-forward roll out to it
    X0, _ = rollout(ocp.plant, ocp.law, ocp.plant.create_data(), ocp.x0, primitives_start(ocp, p.human))
    np.testing.assert_allclose(X0, p.human.X, rtol=0, atol=1e-9)


def test_a_cap_is_reported_as_such():
    ocp = human_problem(Situation(80.0, 1.8, (1.0, 1.0, 1.0)))
    start = Solver(ocp).solve(cold_start(ocp), max_iter=2)
    r = refine_human(ocp, start, settings=RefineSettings(max_iter=2))
    assert r.iterations == 2 and r.status == "max_iterations" and not r.converged


def test_a_refined_plan_holds_and_its_robot_follows_the_refined_prediction(tmp_path):
    """``pinsts solve --refine``: the plan holds (exit 0; combined: from the shipped library's refined
    neighbour), the robot problem's human torques are the refined open-loop torques, and the solution file
    says what was refined from what."""
    from pinsts.cli import main
    from pinsts.solution import load

    out = tmp_path / "refined.npz"
    args = ["solve", "--mass", "75", "--height", "1.75", "--weights", "10,300,30", "--method", "combined"]
    assert main(args + ["--refine", "--output", str(out), "--json"]) == 0
    p = plan(Situation(75.0, 1.75, (10.0, 300.0, 30.0)), Method("std", refine=True))
    assert p.outcome.ok and p.primitives is not None and p.primitives.cost > p.human.cost
    np.testing.assert_array_equal(p.robot_ocp.u0[:, :5], p.human.open_loop[:, :5])
    solution = load(str(out))
    meta = solution.meta
    assert meta["ok"] and meta["refined_from"]["converged"] and meta["refined_from"]["cost"] > meta["human"]["cost"]
    assert meta["human_costs"][-1] == pytest.approx(meta["human"]["cost"], rel=1e-8)
    assert p.human.costs[0] == pytest.approx(p.primitives.cost, rel=1e-8)  # std: from the primitives' solution


def test_refine_without_crocoddyl_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "never.npz"
    code = (
        "import sys; sys.modules['crocoddyl'] = None\n"
        "from pinsts.cli import main\n"
        f"sys.exit(main(['solve', '--mass', '80', '--height', '1.8', '--weights', '1,1,1', '--refine', "
        f"'--output', {str(out)!r}]))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().count("\n") == 0 and "pip install 'pinsts[refine]'" in run.stderr
    assert not out.exists() and "Traceback" not in run.stderr


def test_the_paper_methods_do_not_refine():
    """Table II's methods stay the paper's: no refinement unless asked for, and ``refine`` is a flag."""
    from pinsts.errors import PinstsError

    assert not Method("combined").refine
    with pytest.raises(PinstsError, match="refine"):
        Method("std", refine="yes")
    summary = plan(SITUATION, "std", with_robot=False).summary()
    assert summary["refined_from"] is None
    json.dumps(summary)


def test_a_refined_library_round_trips_and_an_unrefined_one_is_refused(tmp_path):
    """``pinsts demos --refine``: each demonstration keeps its human solution refined (the neighbour's
    warm start of a refinement); the file round-trips it (format version 2), and a library made without
    refinement (version 1, the committed records') is refused for a refinement that learns from it, in
    one line naming the file, with nothing written."""
    from pathlib import Path

    from pinsts.cli import main
    from pinsts.errors import PinstsError
    from pinsts.experiments.run import build_library
    from pinsts.library import check_refined, load_library, save_library

    library = build_library(1, count=2, workers=1, refine=RefineSettings())
    assert library.refined and all(d.human_u.shape == (100, 7) for d in library.demos)
    back = load_library(save_library(tmp_path / "refined.npz", library))
    assert back.refined and back.meta["version"] == 2 and back.meta["refine"] == {"max_iter": 500, "th_stop": 1e-9}
    for a, b in zip(back.demos, library.demos):
        np.testing.assert_array_equal(a.human_u, b.human_u)
    # the stored controls are the refinement of the demonstration's own std solution
    demo = back.demos[0]
    ocp = human_problem(demo.situation)
    primitives = Solver(ocp).evaluate(demo.human_w)
    X, U = rollout(ocp.plant, ocp.law, ocp.plant.create_data(), ocp.x0, demo.human_u)
    assert Solver(ocp).evaluate_rollout(demo.human_w, X, U).cost < primitives.cost
    old = Path(__file__).resolve().parent.parent / "results" / "exp1" / "seed0" / "demos.npz"
    with pytest.raises(PinstsError, match="holds no refined solutions"):
        check_refined(load_library(old), str(old))
    out = tmp_path / "never.npz"
    code = main(["solve", "--mass", "80", "--height", "1.8", "--weights", "10,10,10", "--method", "combined",
                 "--refine", "--refine-from", "neighbour", "--library", str(old), "--output", str(out)])
    assert code == 2 and not out.exists()


def test_a_refinement_from_the_neighbour_starts_on_its_retargeted_solution():
    """``refine_from="neighbour"``: FDDP starts from the neighbour's refined solution retargeted to this
    body (Experiment 2: another body), not from the primitives' solution, and ends at the same optimum
    here; a method without a neighbour cannot ask for it."""
    from pinsts.errors import PinstsError
    from pinsts.library import SHIPPED, load_library

    predictor = load_library(SHIPPED[2]).predictor()
    situation = Situation(75.0, 1.75, (10.0, 300.0, 30.0))
    a = plan(situation, Method("combined", refine=True), predictor, with_robot=False)
    b = plan(situation, Method("combined", refine=True, refine_from="neighbour"), predictor, with_robot=False)
    assert a.human.costs[0] == pytest.approx(a.primitives.cost, rel=1e-8)
    assert b.human.costs[0] != pytest.approx(b.primitives.cost, rel=1e-3) and b.demo.situation.mass != 75.0
    assert b.human.converged and b.human.cost == pytest.approx(a.human.cost, rel=1e-2)
    with pytest.raises(PinstsError, match="learns from one"):
        Method("std", refine=True, refine_from="neighbour")
