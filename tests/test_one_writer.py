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


# --- a results file that two runs wrote --------------------------------------------------------------


def _folder_with_a_record(tmp_path):
    """A valid two-test experiment folder whose results.jsonl holds test 0 (tests/test_bad_files.py)."""
    from test_bad_files import _experiment_folder

    folder = tmp_path / "e"
    _experiment_folder(folder)
    return folder, (folder / "results.jsonl").read_text()


def _run_main(capsys, args) -> str:
    from pinsts.cli import main

    assert main([str(a) for a in args]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    return line


def test_a_test_recorded_twice_is_refused_naming_it(tmp_path, capsys):
    from pinsts.experiments import read_results

    folder, line = _folder_with_a_record(tmp_path)
    assert [r["test"] for r in read_results(str(folder))] == [0]
    (folder / "results.jsonl").write_text(line + line)
    with pytest.raises(PinstsError, match="test 0 is recorded twice"):
        read_results(str(folder))
    before = _snapshot(folder)
    message = _run_main(capsys, ["experiment", "--experiment", "1", "--tests", "2", "--output", folder])
    assert "test 0 is recorded twice (lines 1 and 2)" in message
    assert _snapshot(folder) == before


@pytest.mark.parametrize("change", ["beyond the tests", "another situation"])
def test_a_record_of_a_test_outside_the_design_is_refused_naming_it(tmp_path, capsys, change):
    import json

    from pinsts.experiments import read_results

    folder, line = _folder_with_a_record(tmp_path)
    record = json.loads(line)
    if change == "beyond the tests":  # the folder's config has 2 tests
        record["test"] = 2
    else:  # test 1 with test 0's situation
        record["test"] = 1
    (folder / "results.jsonl").write_text(line + json.dumps(record) + "\n")
    number = record["test"]
    with pytest.raises(PinstsError, match=f"test {number} is not a test of this experiment"):
        read_results(str(folder))
    before = _snapshot(folder)
    message = _run_main(capsys, ["experiment", "--experiment", "1", "--tests", "3", "--output", folder])
    assert f"test {number} is not a test of this experiment" in message
    assert _snapshot(folder) == before
