"""Demonstrations (``pinsts.demonstration``), the 1-NN predictor (``pinsts.nearest``: both distances of
Section IV) and library files (``pinsts.library``)."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from pinsts.demonstration import Demonstration, situation_vector
from pinsts.errors import PinstsError
from pinsts.library import Library, load_library, save_library
from pinsts.nearest import NearestNeighbour
from pinsts.tasks.human import HumanTask, Situation


def _demos(rng, n=12):
    situations = [
        Situation(
            float(rng.uniform(60, 100)), float(rng.uniform(1.6, 2.0)), tuple(10 ** rng.uniform(0, 4, 3))
        )
        for _ in range(n)
    ]
    demos = [
        Demonstration(s, rng.normal(size=35), rng.normal(size=56), rng.normal(size=25), rng.normal(size=40))
        for s in situations
    ]
    return situations, demos


def _meta(**changes) -> dict:
    """A complete library meta: the default settings' signature and the fields build_library writes."""
    from pinsts.ilqr import Settings
    from pinsts.library import settings_signature
    from pinsts.tasks.robot import RobotTask

    signature = settings_signature(HumanTask(), RobotTask(), Settings())
    base = {"experiment": 2, "seed": 0, "failed_candidates": 0, "metric": "normalised", "versions": {}}
    return {**base, **signature, **changes}


def _brute_force(situations, query, metric):
    """The nearest neighbour by an independent computation of the paper's distances."""
    S = np.array([situation_vector(s) for s in situations])
    q = situation_vector(query)
    if metric == "log":
        d = [np.sqrt(np.sum((np.log10(s[2:]) - np.log10(q[2:])) ** 2)) for s in S]
    else:
        F = np.column_stack([np.log10(S[:, 2:]), S[:, :2]])
        mu, sd = F.mean(axis=0), F.std(axis=0)
        f = (np.concatenate([np.log10(q[2:]), q[:2]]) - mu) / sd
        d = [np.linalg.norm((row - mu) / sd - f) for row in F]
    return int(np.argmin(d))


@pytest.mark.parametrize("metric", ["log", "normalised"])
def test_predictor_returns_the_true_nearest_neighbour(rng, metric):
    situations, demos = _demos(rng)
    predictor = NearestNeighbour(metric).fit(situations, demos)
    for _ in range(50):
        query = Situation(
            float(rng.uniform(60, 100)), float(rng.uniform(1.6, 2.0)), tuple(10 ** rng.uniform(0, 4, 3))
        )
        expected = _brute_force(situations, query, metric)
        assert predictor.predict_index(query) == expected
        assert predictor.predict(query) is demos[expected]


def test_log_metric_ignores_mass_and_height_and_normalised_does_not(rng):
    a = Situation(60.0, 1.6, (10.0, 10.0, 10.0))
    b = Situation(100.0, 2.0, (10.5, 10.5, 10.5))  # same disability, another body
    c = Situation(61.0, 1.61, (30.0, 30.0, 30.0))  # same body, a little more disabled
    spread = [Situation(80.0, 1.8, (1.0, 1.0, 1.0)), Situation(80.0, 1.8, (1e4, 1e4, 1e4))]
    situations = [b, c, *spread]
    demos = [Demonstration(s, np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)) for s in situations]
    assert NearestNeighbour("log").fit(situations, demos).predict(a) is demos[0]
    assert NearestNeighbour("normalised").fit(situations, demos).predict(a) is demos[1]


def test_predictor_rejects_bad_input():
    with pytest.raises(PinstsError, match="metric must be 'log' or 'normalised'"):
        NearestNeighbour("cosine")
    with pytest.raises(PinstsError, match="at least one demonstration, one per situation"):
        NearestNeighbour("log").fit([], [])
    with pytest.raises(PinstsError, match="one per situation"):
        NearestNeighbour("log").fit([Situation(80.0, 1.8, (1.0, 1.0, 1.0))], [])


def test_predictor_defaults_array_input_and_constant_features(rng):
    """The default metric is 'log'; (N, 5) rows fit as the Situations do; a feature that does not vary
    over the demonstrations (one body, as in Experiment 1) leaves the normalised distance to the rest."""
    situations, demos = _demos(rng)
    assert NearestNeighbour().metric == "log"
    rows = np.array([situation_vector(s) for s in situations])
    query = Situation(70.0, 1.7, (3.0, 300.0, 30.0))
    for metric in ("log", "normalised"):
        by_rows = NearestNeighbour(metric).fit(rows, demos).distances(query)
        assert np.array_equal(by_rows, NearestNeighbour(metric).fit(situations, demos).distances(query))
    one_body = [Situation(80.0, 2.0, s.weights) for s in situations]  # mass, height std exactly 0
    query = Situation(80.0, 2.0, query.weights)
    normalised = NearestNeighbour("normalised").fit(one_body, demos)
    assert np.all(np.isfinite(normalised.distances(query)))
    F = np.log10([s.weights for s in one_body])
    mu, sd = F.mean(axis=0), F.std(axis=0)
    f = (np.log10(query.weights) - mu) / sd
    assert normalised.predict_index(query) == np.argmin(np.linalg.norm((F - mu) / sd - f, axis=1))


def test_default_library_is_experiment_1_for_the_reference_subject_only():
    from pinsts.library import SHIPPED, default_library

    assert default_library(Situation(80.0, 1.8, (1.0, 10.0, 100.0))) == SHIPPED[1]
    assert default_library(Situation(80.0 + 1e-12, 1.8 - 1e-12, (1.0, 1.0, 1.0))) == SHIPPED[1]
    for mass, height in ((80.0, 1.75), (75.0, 1.8), (80.001, 1.8)):
        assert default_library(Situation(mass, height, (1.0, 1.0, 1.0))) == SHIPPED[2], (mass, height)


def test_library_round_trip(tmp_path, rng):
    situations, demos = _demos(rng, 5)
    path = save_library(tmp_path / "demos.npz", Library(tuple(demos), _meta()))
    back = load_library(path, expect={"human_task": _meta()["human_task"]})
    assert back.metric == "normalised" and len(back.demos) == 5
    for d0, d1 in zip(demos, back.demos):
        assert d1.situation == d0.situation
        for name in ("human_w", "robot_w", "human_qw", "robot_qw"):
            assert np.array_equal(getattr(d1, name), getattr(d0, name)), name
    expected = {"format": "pinsts-demos", "version": 2, **_meta(), "count": 5}
    assert back.meta == json.loads(json.dumps(expected))  # the settings as JSON keeps them


def test_library_errors_are_one_line(tmp_path, rng):
    situations, demos = _demos(rng, 3)
    good = save_library(tmp_path / "good.npz", Library(tuple(demos), _meta()))
    cases = {}
    (tmp_path / "garbage.npz").write_bytes(b"not a zip at all")
    cases["garbage"] = tmp_path / "garbage.npz"
    np.savez(tmp_path / "foreign.npz", x=np.arange(3))
    cases["foreign"] = tmp_path / "foreign.npz"
    with np.load(good) as z:
        data = {k: z[k] for k in z.files}
    bad = dict(data, human_w=data["human_w"][:2])
    np.savez(tmp_path / "sizes.npz", **bad)
    cases["sizes"] = tmp_path / "sizes.npz"
    nan = dict(data, robot_w=np.full_like(data["robot_w"], np.nan))
    np.savez(tmp_path / "nan.npz", **nan)
    cases["nan"] = tmp_path / "nan.npz"
    meta = json.loads(str(data["meta"]))
    newer = dict(data, meta=np.array(json.dumps({**meta, "version": 99})))
    np.savez(tmp_path / "newer.npz", **newer)
    cases["newer"] = tmp_path / "newer.npz"
    cut = tmp_path / "cut.npz"
    cut.write_bytes(open(good, "rb").read()[:200])
    cases["truncated"] = cut
    cases["missing"] = tmp_path / "missing.npz"
    for label, path in cases.items():
        with pytest.raises(PinstsError) as e:
            load_library(path)
        assert "\n" not in str(e.value), label
    with pytest.raises(PinstsError, match=r"made with scene.T = 100, this problem has 50"):
        load_library(good, expect={"scene": {**_meta()["scene"], "T": 50}})
    assert zipfile.is_zipfile(good)


@pytest.mark.parametrize("experiment", [1, 2])
def test_shipped_libraries_match_the_default_settings(experiment):
    """`pinsts solve` and `make demo` load these with the default settings' signature: a change of any
    default (task or solver) must come with rebuilt libraries (`pinsts demos --experiment E`)."""
    from pinsts.ilqr import Settings
    from pinsts.library import SHIPPED, settings_signature
    from pinsts.tasks.human import HumanTask
    from pinsts.tasks.robot import RobotTask

    library = load_library(
        SHIPPED[experiment], expect=settings_signature(HumanTask(), RobotTask(), Settings())
    )
    assert len(library.demos) == 15
    assert library.metric == ("log" if experiment == 1 else "normalised")


def test_demonstrations_do_not_import_the_tasks():
    """Demonstrations name situations (``pinsts.situation``) without building any problem (issue 18)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    code = (
        "import sys, pinsts.demonstration, pinsts.solution; "
        "loaded = sorted(m for m in sys.modules if m.startswith(('pinsts.tasks', 'pinsts.plan'))); "
        "assert not loaded, loaded"
    )
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
