"""Table II over seeds (`experiments.seed_statistics`) on hand-made records with known figures."""

from __future__ import annotations

import numpy as np
import pytest

from pinsts.experiments import METHODS, SHARED, seed_statistics, seeds_markdown, statistics


def _solve(iterations, cost, status="converged", time_s=None):
    return {
        "iterations": iterations,
        "converged": status == "converged",
        "status": status,
        "time_s": iterations / 100 if time_s is None else time_s,
        "cost": cost,
        "costs": [cost],
    }


def _record(test, human_iterations, human_costs, robot_iterations=(9, 8, 7, 6), shared=True):
    """human_iterations / human_costs: one per method (std, warm, imitation, combined)."""
    record = {"test": test, "methods": {}}
    for m, it, c, rit in zip(METHODS, human_iterations, human_costs, robot_iterations):
        record["methods"][m] = {"human": _solve(it, c), "robot": _solve(rit, 10.0)}
    if shared:
        record[SHARED] = {m: _solve(rit, 10.0 + k) for k, (m, rit) in enumerate(zip(METHODS, robot_iterations))}
    return record


def test_seed_means_spread_and_pooled_percentiles():
    seed0 = [_record(0, (10, 8, 6, 2), (1.0, 1.0, 1.1, 1.2)), _record(1, (30, 8, 6, 4), (2.0, 2.0, 2.0, 2.0))]
    seed1 = [
        _record(0, (50, 8, 6, 6), (1.0, 1.0, 1.0, 1.0)),
        _record(1, (70, 8, 6, 1000), (1.0, 1.0, 1.0, 0.5)),
    ]
    seed1[1]["methods"]["combined"]["human"].update(status="max_iterations", converged=False)
    stats = seed_statistics([seed0, seed1])
    std, combined = stats["human"]["std"], stats["human"]["combined"]
    # std: seed means 20 and 60 -> 40 +- 20; pooled 10, 30, 50, 70
    assert std["iterations"] == pytest.approx(40.0) and std["iterations_spread"] == pytest.approx(20.0)
    assert std["iterations_median"] == pytest.approx(40.0)
    assert std["iterations_p95"] == pytest.approx(np.percentile([10, 30, 50, 70], 95))
    assert std["iterations_max"] == 70 and std["capped_or_stalled"] == 0 and std["tests"] == 4
    # combined: seed means 3 and 503; pooled median of 2, 4, 6, 1000 is 5; one capped
    assert combined["iterations"] == pytest.approx(253.0) and combined["iterations_spread"] == pytest.approx(250.0)
    assert combined["iterations_median"] == pytest.approx(5.0) and combined["capped_or_stalled"] == 1
    assert combined["converged"] == pytest.approx(0.75)  # 100% and 50%
    # cost ratios: seed 0 median of (1.2, 1.0) = 1.1, seed 1 median of (1.0, 0.5) = 0.75
    assert combined["cost_ratio"] == pytest.approx((1.1 + 0.75) / 2)
    assert combined["cost_ratio_p95"] == pytest.approx(np.percentile([1.2, 1.0, 1.0, 0.5], 95))
    # the shared robot problem is read from its own entry: cost 10 + k against std's 10
    assert stats[SHARED]["combined"]["cost_ratio"] == pytest.approx(1.3)
    assert stats[SHARED]["warm"]["iterations"] == pytest.approx(8.0)
    table = seeds_markdown(stats, 1, [0, 1])
    assert "| Human assistance prediction | Combined | 253.00 ± 250.00 | 5 |" in table
    assert "1 of 4" in table


def test_one_seed_reduces_to_the_single_experiment_statistics():
    records = [_record(i, (10 + i, 5, 4, 3 + i), (1.0 + i, 1.0, 1.0, 1.0 + i)) for i in range(5)]
    single, over_seeds = statistics(records), seed_statistics([records])
    for problem in ("human", "robot", SHARED):
        for m in METHODS:
            for key in ("iterations", "time_s", "converged", "cost_ratio"):
                assert over_seeds[problem][m][key] == pytest.approx(single[problem][m][key])
                assert over_seeds[problem][m][f"{key}_spread"] == 0.0


def test_records_without_the_shared_robot_problem_have_two_problems():
    records = [_record(0, (1, 2, 3, 4), (1, 1, 1, 1), shared=False)]
    assert set(seed_statistics([records])) == {"human", "robot"}


def test_a_test_whose_std_diverged_gives_no_cost_ratio():
    records = [_record(i, (10, 8, 6, 4), (2.0, 2.0, 2.0, 3.0)) for i in range(3)]
    records[1]["methods"]["std"]["human"]["cost"] = float("inf")  # std's rollout diverged there
    stats = statistics(records)
    assert stats["human"]["combined"]["cost_ratio"] == pytest.approx(1.5)  # the two other tests
    assert np.isfinite(seed_statistics([records])["human"]["warm"]["cost_ratio_p95"])


def test_the_robust_row_appears_only_when_every_record_has_it():
    from pinsts.experiments.report import ROBUST_NOTE, table2_markdown

    records = [_record(i, (10 + i, 5, 4, 3), (1.0, 1.0, 1.0, 1.0)) for i in range(3)]
    assert "robust" not in statistics(records)["human"]  # records written before robust
    for i, r in enumerate(records):
        r["methods"]["robust"] = {"human": _solve(4 + i, 1.0), "robot": _solve(5, 10.0)}
        r[SHARED]["robust"] = _solve(5, 10.0)
    stats = seed_statistics([records])
    assert stats["human"]["robust"]["iterations"] == pytest.approx(5.0)  # 4, 5, 6
    assert stats["human"]["std"]["iterations"] == pytest.approx(11.0)
    table = seeds_markdown(stats, 1, [0])
    assert "| Human assistance prediction | Robust" in table and ROBUST_NOTE in table
    assert ROBUST_NOTE in table2_markdown(statistics(records), 1)
    del records[1]["methods"]["robust"]  # one record without it: no row
    assert "robust" not in seed_statistics([records])["human"]
