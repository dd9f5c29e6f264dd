"""Predictors beyond the 1-NN (pinsts.predictors): the blend of the k nearest and kernel ridge regression."""

from __future__ import annotations

import numpy as np
import pytest

from pinsts.demonstration import DEMO_ARRAYS, Demonstration
from pinsts.errors import PinstsError
from pinsts.experiments import test_situations as draw_tests
from pinsts.ilqr import Settings
from pinsts.library import SHIPPED, Library, load_library
from pinsts.nearest import NearestNeighbour
from pinsts.plan import Method, plan
from pinsts.predictors import BlendedNeighbours, KernelRidge, make
from pinsts.situation import Situation

SIZES = (35, 56, 25, 40)  # human_w, robot_w, human_qw, robot_qw of the default tasks


def _truth(s: Situation) -> list[np.ndarray]:
    """A smooth function of the situation, one array per field: what a regression should recover."""
    x = np.array([*np.log10(s.weights), (s.mass - 80.0) / 14.0, (s.height - 1.8) / 0.14])
    return [np.sin(np.arange(n) * 0.1 + x[i % 5]) + 0.3 * x[(i + 1) % 5] for i, n in enumerate(SIZES)]


def _library(situations) -> tuple[list[Demonstration], list[Situation]]:
    demos = [Demonstration(s, *_truth(s)) for s in situations]
    return demos, [d.situation for d in demos]


def _costs(situations) -> np.ndarray:
    """A c_d of each situation, smooth in it: 10 to about 1000."""
    return np.array([10.0 * np.sqrt(np.prod(s.weights)) ** (2.0 / 9.0) for s in situations])


def test_the_blend_weights_nearer_demonstrations_more_and_returns_a_demonstration_at_distance_zero():
    demos, situations = _library(draw_tests(2, 30, 3))
    costs = _costs(situations)
    blend = BlendedNeighbours("normalised", k=4).fit(situations, demos, costs)
    assert blend.predict(situations[7]) is demos[7]  # a query at a demonstration is that one
    query = Situation(71.0, 1.74, (5.0, 50.0, 500.0))
    order, a = blend.blend(query)
    d = blend.distances(query)[order]
    assert (
        len(order) == 4 and np.isclose(a.sum(), 1.0) and np.all(np.diff(d) >= 0) and np.all(np.diff(a) <= 0)
    )
    prediction = blend.predict(query)
    assert prediction.situation == query  # a demonstration of the queried situation
    assert np.isclose(prediction.cost, np.exp(a @ np.log(costs[order])))  # c_d blended in log
    for name in DEMO_ARRAYS:
        expected = sum(w * getattr(demos[i], name) for i, w in zip(order, a))
        assert np.allclose(getattr(prediction, name), expected)
    one = BlendedNeighbours("normalised", k=1).fit(situations, demos, costs).predict(query)
    nearest = NearestNeighbour("normalised").fit(situations, demos).predict(query)
    assert all(np.array_equal(getattr(one, k), getattr(nearest, k)) for k in DEMO_ARRAYS)
    assert blend.candidates(query, 5)[0].situation == query and len(blend.candidates(query, 5)) == 1


def test_kernel_ridge_recovers_a_smooth_function_better_than_the_nearest_neighbour():
    demos, situations = _library(draw_tests(2, 300, 4))
    held_out = draw_tests(2, 40, 5)
    costs = _costs(situations)
    exact = KernelRidge("normalised", length=1.0, alpha=1e-4).fit(situations, demos, costs)
    sparse = KernelRidge("normalised", length=1.0, alpha=1e-4, centres=150).fit(situations, demos, costs)
    nearest = NearestNeighbour("normalised").fit(situations, demos)

    def error(predictor) -> float:
        return float(
            np.mean(
                [
                    np.abs(
                        np.concatenate([getattr(predictor.predict(s), k) for k in DEMO_ARRAYS])
                        - np.concatenate(_truth(s))
                    ).mean()
                    for s in held_out
                ]
            )
        )

    e_exact, e_sparse, e_nearest = error(exact), error(sparse), error(nearest)
    assert e_exact < 0.5 * e_nearest and e_sparse < 0.5 * e_nearest, (e_exact, e_sparse, e_nearest)
    assert len(sparse.centres_) == 150 and len(exact.centres_) == 300
    # the training situations are (nearly) interpolated by the exact form
    fitted = exact.predict(situations[11])
    assert fitted.situation == situations[11]
    assert np.abs(fitted.human_w - demos[11].human_w).max() < 0.05
    truth = _costs(held_out)  # c_d regressed in log: a median error of a few percent at held-out situations
    assert np.median(np.abs(np.array([exact.predict(s).cost for s in held_out]) / truth - 1)) < 0.05
    # candidates: the regression, then the k - 1 nearest
    query = held_out[0]
    cands = exact.candidates(query, 4)
    assert cands[0].situation == query and [c.situation for c in cands[1:]] == [
        d.situation for d in nearest.candidates(query, 3)
    ]


def test_bad_predictor_settings_are_refused():
    with pytest.raises(PinstsError, match="k must be"):
        BlendedNeighbours(k=0)
    with pytest.raises(PinstsError, match="length and alpha"):
        KernelRidge(length=-1.0)
    with pytest.raises(PinstsError, match="centres"):
        KernelRidge(centres=0)
    with pytest.raises(PinstsError, match="unknown predictor 'svm'"):
        make("svm", Library((), {}))
    demos, situations = _library(draw_tests(2, 3, 0))
    with pytest.raises(PinstsError, match="one positive finite number per demonstration"):
        KernelRidge().fit(situations, demos, [1.0, np.inf, 2.0])


def test_a_regressed_demonstration_is_the_neighbour_of_a_plan_without_retargeting():
    """A plan learns from the regression's demonstration of its own situation: the neighbour's body is
    the plan's, its weights are the warm start as they are, and its c_d is the regression's (between
    the demonstrations' own, not its weights' replay)."""
    library = load_library(SHIPPED[2])
    predictor = make("krr", library)
    situation = Situation(77.0, 1.83, (3.0, 300.0, 30.0))
    p = plan(
        situation, Method("warm", candidates=1), predictor, settings=Settings(max_iter=1), with_robot=False
    )
    assert p.demo.situation == situation and p.demo not in library.demos
    assert np.array_equal(
        p.neighbour.warm_start(p.human_ocp, p.neighbour.body), predictor.predict(situation).human_w
    )
