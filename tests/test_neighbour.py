"""The neighbour a plan learns from: of the predictor's candidates, the one whose warm start costs
least on this problem (one rollout each); ``candidates=1`` is the paper's 1-NN."""

from __future__ import annotations

import numpy as np
import pytest

from pinsts.demonstration import Demonstration
from pinsts.errors import PinstsError
from pinsts.ilqr import Settings, Solver
from pinsts.models import human
from pinsts.nearest import NearestNeighbour
from pinsts.neighbour import Neighbour, Neighbours
from pinsts.plan import Method, choose_neighbour, neighbour_candidates, plan
from pinsts.scene import Scene
from pinsts.tasks.human import HumanTask, Situation, human_problem

SITUATION = Situation(80.0, 1.8, (10.0, 10.0, 10.0))


def _demo(weights, human_w) -> Demonstration:
    return Demonstration(Situation(80.0, 1.8, weights), np.asarray(human_w, float), np.zeros(56), np.zeros(25), np.zeros(40))


@pytest.fixture(scope="module")
def problem():
    task = HumanTask()
    h = human(80.0, 1.8, damping=Scene().human_joint_damping)
    return task, h, human_problem(SITUATION, task, agent=h)


@pytest.fixture(scope="module")
def demos(problem):
    """The nearest demonstration (R = 12) has weights that throw the person about; a farther one
    (R = 1000) holds the sitting posture (zero weights: the cold start), a third (R = 1e4) slightly off."""
    _, _, ocp = problem
    rng = np.random.default_rng(3)
    wild = 200.0 * rng.standard_normal(ocp.nw)
    return [_demo((12.0, 12.0, 12.0), wild), _demo((1e3, 1e3, 1e3), np.zeros(ocp.nw)),
            _demo((1e4, 1e4, 1e4), 5.0 * rng.standard_normal(ocp.nw))]


def test_candidates_are_the_k_nearest_nearest_first(demos):
    nn = NearestNeighbour("log").fit([d.situation for d in demos], demos)
    assert nn.candidates(SITUATION) == demos  # all, by distance
    assert nn.candidates(SITUATION, 2) == demos[:2]
    assert neighbour_candidates(nn, SITUATION, 1) == [demos[0]]  # the 1-NN


def test_the_cheapest_warm_start_is_chosen(problem, demos):
    task, h, ocp = problem
    solver = Solver(ocp)
    costs = [solver.emulation_cost(d.human_w) for d in demos]  # same body: the weights are the warm start
    assert costs[1] < costs[2] < costs[0]  # the set-up: the nearest is the worst start
    assert choose_neighbour(ocp, h, demos, task) is demos[1]
    assert choose_neighbour(ocp, h, [demos[0], demos[2]], task) is demos[2]
    assert choose_neighbour(ocp, h, [demos[0]], task) is demos[0]  # one candidate: no rollout needed


class _OnlyPredict:
    """A predictor of one's own with ``predict`` only."""

    def __init__(self, demo):
        self.demo = demo

    def predict(self, situation):
        return self.demo


def test_plans_learn_from_the_chosen_neighbour(demos):
    nn = NearestNeighbour("log").fit([d.situation for d in demos], demos)
    quick = Settings(max_iter=1)
    chosen = plan(SITUATION, Method("warm"), nn, settings=quick, with_robot=False)
    assert chosen.demo is demos[1]
    paper = plan(SITUATION, Method("warm", candidates=1), nn, settings=quick, with_robot=False)
    assert paper.demo is demos[0]
    own = plan(SITUATION, Method("combined"), _OnlyPredict(demos[2]), settings=quick, with_robot=False)
    assert own.demo is demos[2]


@pytest.mark.parametrize("bad", [0, -2, 1.5, "3"])
def test_candidates_must_be_a_positive_whole_number(bad):
    with pytest.raises(PinstsError, match="candidates"):
        Method("combined", candidates=bad)


def test_a_neighbour_that_does_not_help_in_time_is_given_up_and_every_iteration_counts(problem, demos):
    from pinsts.ilqr import solve
    from pinsts.plan import Attempt, solve_with_patience

    _, _, ocp = problem
    wild, cold = demos[2].human_w, np.zeros(ocp.nw)  # a start a few iterations do not mend
    alone = solve(ocp, cold)
    first = solve(ocp, wild, settings=Settings(max_iter=3))
    assert first.iterations == 3 and not first.converged and alone.converged  # the set-up
    k, result = solve_with_patience(ocp, [Attempt(wild), Attempt(cold)], Settings(), patience=3)
    assert k == 1 and result.converged and result.status == "converged"
    assert result.iterations == 3 + alone.iterations
    np.testing.assert_array_equal(result.costs, np.concatenate([first.costs, alone.costs[1:]]))
    np.testing.assert_array_equal(result.X, alone.X)
    # the last attempt gets what is left of max_iter, and the cap is reported as such
    k, capped = solve_with_patience(ocp, [Attempt(wild), Attempt(cold)], Settings(max_iter=5), patience=3)
    assert k == 1 and capped.iterations == 5 and capped.status == "max_iterations" and not capped.converged
    assert capped.costs.shape == (6,)
    # without patience the first attempt runs to the end
    k, kept = solve_with_patience(ocp, [Attempt(cold), Attempt(wild)], Settings(), patience=None)
    assert k == 0 and kept.iterations == alone.iterations


def test_neighbours_keeps_one_neighbour_per_demonstration_task_and_scene(demos):
    """``Neighbours.get``: the same ``Neighbour`` for the same demonstration (by identity), task and
    scene, another for another of any of them; a predictor keeps none (the plans own the replays)."""
    kept = Neighbours()
    a = kept.get(demos[0], HumanTask(), Scene())
    assert isinstance(a, Neighbour) and a.demo is demos[0]
    assert kept.get(demos[0], HumanTask(), Scene()) is a and len(kept) == 1
    copy = Demonstration(demos[0].situation, demos[0].human_w, demos[0].robot_w, demos[0].human_qw, demos[0].robot_qw)
    others = [
        kept.get(copy, HumanTask(), Scene()),
        kept.get(demos[0], HumanTask(n_basis=6), Scene()),
        kept.get(demos[0], HumanTask(), Scene(human_damping=1.0)),
    ]
    assert all(o is not a for o in others) and len(kept) == 4
    predictor = NearestNeighbour().fit([d.situation for d in demos], demos)
    assert not hasattr(predictor, "neighbour") and "_neighbours" not in predictor.__dict__


def test_a_plan_builds_each_neighbour_once(monkeypatch):
    """One combined plan (Experiment 2: other bodies, so every warm start is retargeted along its
    neighbour's replayed motion) and the shared robot problem of the experiments: each candidate is
    one Neighbour, whose body, problem and rollout are built at most once; nothing replays a
    demonstration or costs it anew (issue 18)."""
    import pinsts.neighbour as neighbour_module
    import pinsts.plan as plan_module
    import pinsts.tasks.human as human_module
    from pinsts.library import SHIPPED, load_library

    counts = {"neighbours": [], "bodies": [], "problems": [], "rollouts": []}

    def counting(name, f):
        def wrapped(*args, **kwargs):
            counts[name].append(args[0])
            return f(*args, **kwargs)

        return wrapped

    class CountingSolver(Solver):
        def evaluate(self, w):
            counts["rollouts"].append(id(self.ocp))
            return super().evaluate(w)

    def refuse(*args, **kwargs):
        raise AssertionError("the plan replayed or costed a demonstration outside its Neighbour")

    made = counting("neighbours", neighbour_module.Neighbour)
    monkeypatch.setattr(plan_module, "Neighbour", made)  # made by the plan's Neighbours:
    monkeypatch.setattr(neighbour_module, "Neighbour", made)
    scene_human = Scene.human
    monkeypatch.setattr(Scene, "human", lambda self, m, h: counts["bodies"].append(m) or scene_human(self, m, h))
    monkeypatch.setattr(neighbour_module, "human_problem", counting("problems", neighbour_module.human_problem))
    monkeypatch.setattr(neighbour_module, "Solver", CountingSolver)
    monkeypatch.setattr(human_module, "replay", refuse)
    monkeypatch.setattr(plan_module, "demonstration_cost", refuse)

    library = load_library(SHIPPED[2])
    situation = Situation(75.0, 1.75, (10.0, 300.0, 30.0))
    quick = Settings(max_iter=2)
    predictor = library.predictor()
    kept = Neighbours()  # the replays, owned by the plans that share them
    p = plan(situation, Method("combined", candidates=3), predictor, settings=quick, neighbours=kept)
    plan_module.plan_robot(  # the experiments' shared robot problem, from the same neighbour
        human(75.0, 1.75, damping=Scene().human_joint_damping), p.human_ocp, p.human, p.method, p.neighbour,
        p.human_task, p.robot_task, quick,
    )
    demos = [id(d) for d in counts["neighbours"]]
    assert len(demos) == len(set(demos)) == 3  # one per candidate
    assert p.demo is p.neighbour.demo and id(p.demo) in demos
    # the plan's own body, and one per neighbour (each replayed: other bodies)
    assert len(counts["bodies"]) == 4 and counts["bodies"].count(75.0) == 1
    assert sorted(id(s) for s in counts["problems"]) == sorted(id(d.situation) for d in counts["neighbours"])
    assert len(counts["rollouts"]) == len(set(counts["rollouts"])) == 3  # one rollout per neighbour
    # the next plan sharing the replays, for another person, with the same candidates, replays none of
    # them again, and learns from the same neighbour's motion; a plan without them replays its own
    again = plan(
        Situation(76.0, 1.75, (10.0, 300.0, 30.0)), Method("combined", candidates=3), predictor, settings=quick,
        neighbours=kept,
    )
    assert len(counts["neighbours"]) == 3 and len(counts["rollouts"]) == 3 and len(counts["bodies"]) == 5
    assert again.neighbour in [kept.get(d, p.human_task, Scene()) for d in counts["neighbours"]]
    plan(Situation(76.0, 1.75, (10.0, 300.0, 30.0)), Method("combined", candidates=3), predictor, settings=quick)
    assert len(counts["neighbours"]) == 6
    # the robot's planned motion along the neighbour's hand path, kept for the imitation target
    from pinsts.tasks.robot import robot_motion_along

    motion = again.neighbour.robot_motion
    assert motion is again.neighbour.robot_motion  # made once
    assert np.array_equal(motion, robot_motion_along(Scene().robot(), again.neighbour.body, again.neighbour.Q))
    # sent to another process (a Dask worker), the predictor is its demonstrations and their features only
    import pickle

    copy = pickle.loads(pickle.dumps(predictor))
    arrays = sum(getattr(d, k).nbytes for d in predictor.demos_ for k in ("human_w", "robot_w", "human_qw", "robot_qw", "human_u"))
    assert len(pickle.dumps(predictor)) < arrays + 30_000  # its demonstrations' arrays, no replay (each is ~0.5 MB)
    assert copy.predict(situation).situation == predictor.predict(situation).situation


def test_the_model_minimum_is_the_gauss_newton_models_least_cost(problem, demos):
    """``Solver.model_minimum``: the least of ||r + Jw dw||^2 over dw at the start, by least squares on
    the Python path's stacked residuals and Jacobian, below the start's own cost."""
    _, _, ocp = problem
    w = demos[2].human_w
    solver = Solver(ocp, backend="python")
    cur = solver.evaluate(w)
    Su, Uw, residuals = solver.problem.linearise(cur.X, cur.U)
    _, _, J, r = solver.problem.gauss_newton(Su, Uw, residuals)
    dw = np.linalg.lstsq(J, -r, rcond=None)[0]
    want = float(np.sum((r + J @ dw) ** 2))
    for backend in ("python", "compiled"):
        s = Solver(ocp, backend=backend)
        got = s.model_minimum(s.model_at(s.evaluate(w)))
        assert got == pytest.approx(want, rel=1e-6) and got < 0.5 * cur.total
    s = Solver(ocp)
    assert s.model_minimum(s.model_at(s.evaluate(demos[0].human_w))) == np.inf  # a diverging start


def test_warm_starts_are_tried_in_the_order_their_models_promise(problem, demos, monkeypatch):
    """Of the ``screen`` cheapest warm starts, a ``warm`` or ``combined`` plan tries first the one of the
    lowest model minimum; ``screen=None`` keeps the cheapest start first, and ``imitation`` (which starts
    cold) is not screened. The minima are set here, in the order of the starts' costs (demos[1], [2],
    [0]): the cheapest start's the highest."""
    nn = NearestNeighbour("log").fit([d.situation for d in demos], demos)
    promised = []

    def model_minimum(self, start):
        return promised.pop(0)

    monkeypatch.setattr(Solver, "model_minimum", model_minimum)
    quick = Settings(max_iter=1)

    def chosen(method, minima=()):
        promised[:] = list(minima)
        demo = plan(SITUATION, method, nn, settings=quick, with_robot=False).demo
        assert not promised, "every screened start's model was asked once"
        return demo

    for name in ("warm", "combined"):
        assert chosen(Method(name), (9.0, 1.0, 5.0)) is demos[2]
        assert chosen(Method(name), (1.0, 5.0, 9.0)) is demos[1]
        assert chosen(Method(name, screen=2), (9.0, 5.0)) is demos[2]
        assert chosen(Method(name, screen=1), (9.0,)) is demos[1]  # one screened: the cheapest start
        assert chosen(Method(name, screen=None)) is demos[1]
    assert chosen(Method("imitation")) is demos[1]  # no model asked
    with pytest.raises(PinstsError, match="screen"):
        Method("warm", screen=0)
