"""`--scheduler`: `pinsts demos` and `pinsts experiment` on a Dask cluster (a ``distributed.LocalCluster``
on 127.0.0.1) write what a local run writes; an interrupted library build resumes from its journal."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli, without_timing

from pinsts.demonstration import Demonstration
from pinsts.errors import PinstsError
from pinsts.experiments import build_library, journal_path, read_results, run_experiment
from pinsts.ilqr import Settings
from pinsts.library import Library, load_library, save_library, settings_signature
from pinsts.situation import Situation
from pinsts.tasks.human import HumanTask
from pinsts.tasks.robot import RobotTask

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = (
    ROOT / "results" / "exp1" / "seed2" / "demos.npz"
)  # Experiment 1's seed 2 (its 4 first tests are quick)


@pytest.fixture(scope="module")
def scheduler():
    distributed = pytest.importorskip("distributed")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    os.environ.update(PYTHONPATH=env["PYTHONPATH"], OPENBLAS_NUM_THREADS="1")  # the workers' imports
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        yield cluster.scheduler_address


def _cli(*args, timeout=600):
    run = run_cli(*args, "--json", timeout=timeout)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def _arrays(path) -> dict:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _statistics_without_times(stats: dict) -> dict:
    return {
        p: {m: {k: v for k, v in s.items() if not k.startswith("time")} for m, s in ms.items()}
        for p, ms in stats.items()
    }


def test_demos_and_a_four_test_experiment_through_the_scheduler_write_the_local_files(scheduler, tmp_path):
    """`pinsts demos` through the scheduler writes the library a local run writes (arrays and meta);
    a 4-test `pinsts experiment` through it writes the files of a local run (records, config, library,
    figure, statistics; all but the timings)."""
    local, remote = tmp_path / "local.npz", tmp_path / "remote.npz"
    _cli(
        "demos", "--experiment", "1", "--count", "2", "--seed", "2", "--workers", "1", "--output", str(local)
    )
    summary = _cli(
        "demos",
        "--experiment",
        "1",
        "--count",
        "2",
        "--seed",
        "2",
        "--scheduler",
        scheduler,
        "--output",
        str(remote),
    )
    assert summary["count"] == 2 and not os.path.exists(journal_path(str(remote)))
    a, b = _arrays(local), _arrays(remote)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)

    out, here = tmp_path / "e", tmp_path / "here"
    args = ["--experiment", "1", "--seed", "2", "--tests", "4", "--library", str(LIBRARY)]
    _cli("experiment", *args, "--scheduler", scheduler, "--output", str(out))
    _cli("experiment", *args, "--workers", "2", "--output", str(here))
    records, expected = read_results(str(out)), read_results(str(here))
    assert [r["test"] for r in records] == [0, 1, 2, 3]
    assert without_timing(records) == without_timing(expected)
    for name in ("config.json", "fig2.png"):
        assert (out / name).read_bytes() == (here / name).read_bytes(), name
    assert _statistics_without_times(
        json.loads((out / "summary.json").read_text())
    ) == _statistics_without_times(json.loads((here / "summary.json").read_text()))


def test_an_experiment_through_the_scheduler_resumes_and_equals_the_local_run(scheduler, tmp_path):
    """In-process, a low iteration cap: a run stopped after one test and resumed through the scheduler
    ends with the files of a whole local run."""
    settings = Settings(max_iter=8)
    signature = settings_signature(HumanTask(), RobotTask(), settings)
    demos = tuple(
        Demonstration(Situation(80.0, 1.8, (r, r, r)), np.zeros(35), np.zeros(56), np.zeros(25), np.zeros(40))
        for r in (1.0, 100.0)
    )
    library = Library(demos, {"experiment": 1, "seed": 0, "metric": "log", **signature})
    kwargs = dict(tests=4, demos=2, seed=3, library=library, settings=settings)
    run_experiment(1, str(tmp_path / "local"), workers=2, **kwargs)
    assert (
        run_experiment(1, str(tmp_path / "cluster"), scheduler=scheduler, stop_after=1, **kwargs)["finished"]
        == 1
    )
    assert run_experiment(1, str(tmp_path / "cluster"), scheduler=scheduler, **kwargs)["finished"] == 4
    local, cluster = (read_results(str(tmp_path / f)) for f in ("local", "cluster"))
    assert without_timing(local) == without_timing(cluster)
    assert (tmp_path / "local" / "fig2.png").read_bytes() == (tmp_path / "cluster" / "fig2.png").read_bytes()


def test_an_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path):
    pytest.importorskip("distributed")
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pinsts.cli",
            "demos",
            "--experiment",
            "1",
            "--count",
            "2",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--output",
            str(tmp_path / "d.npz"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode != 0 and run.stderr.count("\n") == 1 and "scheduler" in run.stderr, run.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def idle_scheduler():
    """A Dask scheduler on 127.0.0.1 with no worker."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=0, processes=True, host="127.0.0.1", dashboard_address=":0"
    ) as cluster:
        yield cluster.scheduler_address


@pytest.mark.parametrize("command", ["demos", "experiment"])
def test_a_scheduler_without_workers_exits_after_the_timeout(idle_scheduler, tmp_path, command):
    """--scheduler-timeout 2: one line saying the scheduler has no worker, exit status 2, after about
    two seconds (not a wait for ever); `pinsts demos` leaves no file."""
    import time

    output = tmp_path / ("d.npz" if command == "demos" else "e")
    args = ["--experiment", "1", "--scheduler", idle_scheduler, "--scheduler-timeout", "2"]
    args += ["--count", "2"] if command == "demos" else ["--tests", "2", "--demos", "2"]
    start = time.perf_counter()
    run = run_cli(command, *args, "--output", str(output), timeout=120)
    elapsed = time.perf_counter() - start
    assert run.returncode == 2, run.stderr
    (line,) = run.stderr.splitlines()
    assert f"the Dask scheduler at {idle_scheduler} has no worker after 2 s" in line, line
    assert 2 <= elapsed < 60, elapsed
    if command == "demos":
        assert list(tmp_path.iterdir()) == []


def _fake_solve(args):
    """A stand-in standard solve (no iLQR): candidates whose ankle weight is 10 do not converge, the
    others give a demonstration that records their situation in its weights."""
    situation = args[0]
    if situation.weights[0] == 10.0:
        return None, {}
    v = np.array([situation.mass, situation.height, *situation.weights])
    return Demonstration(situation, v, v[:2], v[:3], v[:4]), {}


def test_an_interrupted_library_build_keeps_its_journal_and_resumes_to_the_same_library(
    tmp_path, monkeypatch
):
    """A build stopped after 4 solves keeps them in its journal (a torn last line is dropped); the
    resumed build solves none of them again and gives the library of an uninterrupted build; a
    journal of other settings is refused, naming the setting."""
    from pinsts.experiments import run as experiments

    monkeypatch.setattr(experiments, "_solve_demo", _fake_solve)
    whole = build_library(2, count=6, seed=4, workers=1)
    journal = str(tmp_path / "d.npz.journal")
    with pytest.raises(KeyboardInterrupt):
        build_library(2, count=6, seed=4, workers=1, journal=journal, stop_after=4)
    lines = Path(journal).read_text().splitlines()
    assert len(lines) == 5 and json.loads(lines[0])["format"] == "pinsts-demos-journal"
    with open(journal, "a") as f:
        f.write('{"candidate": 4, "situation": [60.0')  # torn by the interruption
    resumed = build_library(2, count=6, seed=4, workers=1, journal=journal)
    again = Path(journal).read_text().splitlines()
    assert again[:5] == lines  # the four kept, not solved again
    solved = [json.loads(line)["candidate"] for line in again[1:]]
    assert len(solved) == len(set(solved))
    assert [d.situation for d in resumed.demos] == [d.situation for d in whole.demos]
    assert all(np.array_equal(a.human_w, b.human_w) for a, b in zip(resumed.demos, whole.demos))
    assert resumed.meta["failed_candidates"] == whole.meta["failed_candidates"] > 0
    # a smaller library of the same stream is the first demonstrations of the larger, from the journal
    monkeypatch.setattr(experiments, "_solve_demo", None)  # nothing may be solved
    small = build_library(2, count=3, seed=4, workers=1, journal=journal)
    assert [d.situation for d in small.demos] == [d.situation for d in whole.demos[:3]]
    with pytest.raises(PinstsError, match="seed = 4, this run has 5"):
        build_library(2, count=3, seed=5, workers=1, journal=journal)
    with pytest.raises(PinstsError, match="solver.max_iter"):
        build_library(2, count=3, seed=4, workers=1, journal=journal, settings=Settings(max_iter=3))


def test_a_library_of_10000_is_small_and_its_query_fast(tmp_path):
    """Synthetic demonstrations of the real arrays' sizes: the file is written and read back intact and
    the 1-NN query is under 5 ms (measured: docs/results.md)."""
    import time

    from pinsts.experiments import test_situations

    rng = np.random.default_rng(0)
    demos = tuple(
        Demonstration(s, *(rng.standard_normal(n) for n in (35, 56, 25, 40)))
        for s in test_situations(2, 10_000, 1)
    )
    meta = {"experiment": 2, "seed": 0, "failed_candidates": 0, "metric": "normalised", "versions": {}}
    path = save_library(
        tmp_path / "big.npz",
        Library(demos, {**meta, **settings_signature(HumanTask(), RobotTask(), Settings())}),
    )
    library = load_library(path)
    assert len(library.demos) == 10_000 and np.array_equal(library.demos[-1].robot_qw, demos[-1].robot_qw)
    predictor = library.predictor()
    query = Situation(77.0, 1.83, (3.0, 300.0, 30.0))
    start = time.perf_counter()
    for _ in range(20):
        index = predictor.predict_index(query)
    elapsed = (time.perf_counter() - start) / 20
    assert index == int(np.argmin(predictor.distances(query))) and elapsed < 5e-3
