"""One writer per output: a second `pinsts experiment` on a folder, or `pinsts demos` on a library,
that another run is writing is refused at once (one line, exit status 2) and changes nothing."""

from __future__ import annotations

import fcntl
import os
import time
from contextlib import contextmanager

import pytest
from helpers import run_cli

from pinsts.errors import PinstsError
from pinsts.experiments.lock import folder_lock, journal_lock
from pinsts.experiments.records import journal_path


@contextmanager
def _held(path):
    """Hold the lock file ``path`` as a running pinsts would (its pid in it)."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        os.close(fd)


def _snapshot(folder) -> dict:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.iterdir()}


def _refused_at_once(args, name) -> str:
    start = time.perf_counter()
    run = run_cli(*args, timeout=120)
    elapsed = time.perf_counter() - start
    assert run.returncode == 2, (run.returncode, run.stderr)
    (line,) = run.stderr.splitlines()
    assert f"{name} is being written by another pinsts run (pid {os.getpid()})" in line, line
    assert elapsed < 30, elapsed  # the time to start Python and import pinsts, no solve
    return line


def test_an_experiment_folder_being_written_is_refused_at_once(tmp_path):
    folder = tmp_path / "e"
    folder.mkdir()
    (folder / "results.jsonl").write_text('{"test": 0}\n')  # half a run's work: not read, not touched
    with _held(folder_lock(str(folder))):
        before = _snapshot(folder)
        line = _refused_at_once(
            ["experiment", "--experiment", "2", "--tests", "2", "--output", str(folder)], str(folder)
        )
        assert line.startswith("pinsts experiment: error: ")
        assert _snapshot(folder) == before


def test_a_library_being_built_is_refused_at_once(tmp_path):
    output = tmp_path / "d.npz"
    with _held(journal_lock(journal_path(str(output)))):
        before = _snapshot(tmp_path)
        _refused_at_once(["demos", "--experiment", "1", "--count", "2", "--output", str(output)], str(output))
        assert _snapshot(tmp_path) == before


def test_several_seeds_lock_their_parent_folder(tmp_path):
    from pinsts.experiments import run_seeds

    with _held(folder_lock(str(tmp_path))), pytest.raises(PinstsError, match="being written by another"):
        run_seeds(1, str(tmp_path), [0, 1], tests=1, stop_after=0)
    assert not (tmp_path / "seed0").exists()


def test_a_lock_file_left_by_a_killed_run_is_taken_over_and_removed(tmp_path):
    """A lock file no process holds (its run was killed) does not stop the next run, which removes it
    when it ends."""
    from pinsts.experiments import run_experiment

    folder = tmp_path / "e"
    folder.mkdir()
    (folder / ".lock").write_text("999999999\n")
    assert run_experiment(1, str(folder), tests=1, stop_after=0)["finished"] == 0
    assert sorted(p.name for p in folder.iterdir()) == ["config.json", "demos.npz"]
