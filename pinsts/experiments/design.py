"""The experiments' design (Section IV; docs/design.md, Conventions: experiments): the situations of
the demonstrations and of the tests, and the checks of an experiment's number, seed and library size.

- Experiment 1: m = 80 kg, h = 1.8 m; demonstrations draw each R_j from {1, 10, 100, 1000, 10000},
  tests draw R_j log-uniformly in [1, 1e4].
- Experiment 2: demonstrations also draw m from {60, ..., 100} kg and h from {1.6, ..., 2.0} m, tests
  draw them uniformly in [60, 100] and [1.6, 2.0].

Random draws are seeded: demonstrations from ``default_rng([seed, experiment, 0])``, tests from
``default_rng([seed, experiment, 1])``.
"""

from __future__ import annotations

import numpy as np

from ..checks import is_int
from ..errors import PinstsError
from ..situation import Situation

R_LEVELS = (1.0, 10.0, 100.0, 1000.0, 10000.0)
MASS_LEVELS = (60.0, 70.0, 80.0, 90.0, 100.0)
HEIGHT_LEVELS = (1.6, 1.7, 1.8, 1.9, 2.0)


def _check_experiment(experiment: int) -> None:
    if experiment not in (1, 2):
        raise PinstsError(f"experiment must be 1 or 2, got {experiment}")


def distinct_situations(experiment: int) -> int:
    """How many distinct demonstration situations the experiment's levels allow (5 per variable)."""
    _check_experiment(experiment)
    return 5 ** (3 if experiment == 1 else 5)


def _check_seed(seed) -> None:
    if not is_int(seed) or seed < 0:
        raise PinstsError(f"a seed must be a non-negative whole number, got {seed!r}")


def _check_demo_count(experiment: int, count: int) -> None:
    """A library of ``count`` demonstrations must be possible: at least one, at most the levels allow."""
    if count < 1:
        raise PinstsError(f"a library needs at least one demonstration, got count={count}")
    levels = distinct_situations(experiment)
    if count > levels:
        raise PinstsError(
            f"experiment {experiment} has only {levels} distinct demonstration situations, got count={count}"
        )


def demo_situations(experiment: int, count: int, seed: int) -> list[Situation]:
    """The candidate demonstration situations, in order (discrete levels, Section IV), all distinct: a
    draw that repeats an earlier one is skipped (the solve is deterministic, so a repeat would be a copy
    of a demonstration; seed 0 of Experiment 1 drew two repeats among its first 15)."""
    levels = distinct_situations(experiment)
    if count > levels:
        raise PinstsError(f"experiment {experiment} has only {levels} distinct demonstration situations")
    _check_seed(seed)
    rng = np.random.default_rng([seed, experiment, 0])
    out, seen = [], set()
    while len(out) < count:
        R = tuple(float(r) for r in rng.choice(R_LEVELS, size=3))
        if experiment == 1:
            s = Situation(80.0, 1.8, R)
        else:
            s = Situation(float(rng.choice(MASS_LEVELS)), float(rng.choice(HEIGHT_LEVELS)), R)
        if s not in seen:
            seen.add(s)
            out.append(s)
    return out


def test_situations(experiment: int, count: int, seed: int) -> list[Situation]:
    """The test situations, in order (continuous ranges, Section IV)."""
    _check_experiment(experiment)
    _check_seed(seed)
    rng = np.random.default_rng([seed, experiment, 1])
    out = []
    for _ in range(count):
        R = tuple(float(r) for r in 10.0 ** rng.uniform(0.0, 4.0, size=3))
        if experiment == 1:
            out.append(Situation(80.0, 1.8, R))
        else:
            out.append(Situation(float(rng.uniform(60.0, 100.0)), float(rng.uniform(1.6, 2.0)), R))
    return out
