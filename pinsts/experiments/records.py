"""The experiments' files (docs/file-formats.md): the test records of ``results.jsonl`` (reading,
checking, sorting, a torn last line), the folder's ``config.json`` and the check of an existing folder
against a run, and the journal of a library being built (``OUTPUT.journal``).

A finished test is appended to ``results.jsonl`` at once, so an interrupted run resumes where it
stopped; once every test is done the file is rewritten in test order (atomically, each line as it
was).
"""

from __future__ import annotations

import json
import os

import numpy as np

from ..atomic import write_text
from ..checks import check_fields, first_difference, is_int, is_number
from ..demonstration import DEMO_ARRAYS, REFINED_ARRAYS, Demonstration, situation_vector
from ..errors import PinstsError
from ..methods import METHODS, ROBUST
from ..situation import Situation
from .design import test_situations

PROBLEMS = ("human", "robot")
# the robot's methods on one robot problem, the one that follows std's human solution (equal work)
SHARED = "shared_robot"


JOURNAL = "pinsts-demos-journal"  # the journal's format (first line), docs/file-formats.md


def journal_path(output: str) -> str:
    """Where a library being built into ``output`` keeps its journal: ``output + '.journal'``."""
    return os.fspath(output) + ".journal"


def _journal_header(experiment: int, seed: int, signature: dict) -> dict:
    return {"format": JOURNAL, "version": 1, "experiment": experiment, "seed": seed, **signature}


def _journal_line(index: int, situation: Situation, demo) -> str:
    """One solved candidate as a JSON line: its index in the candidate stream, its situation, and the
    demonstration's arrays (None: it did not converge). JSON floats are exact (shortest repr)."""
    record = {"candidate": index, "situation": situation_vector(situation).tolist()}
    names = DEMO_ARRAYS + (() if demo is None or demo.human_u is None else REFINED_ARRAYS)
    record["demo"] = None if demo is None else {k: getattr(demo, k).tolist() for k in names}
    return json.dumps(record) + "\n"


def read_journal(path: str, header: dict, candidates: list[Situation]) -> dict:
    """The candidates a journal holds, ``{index: Demonstration or None}`` (None: did not converge). A
    last line without its newline (torn by an interruption) is ignored; a journal of other settings
    or other candidates, or a line that is not a solved candidate, is a one-line PinstsError."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().split("\n")[:-1]  # after the last newline: a torn line or nothing
    except (OSError, UnicodeDecodeError) as e:
        raise PinstsError(f"cannot read {path} ({type(e).__name__})") from None
    try:
        stored = json.loads(lines[0]) if lines else None
    except (json.JSONDecodeError, RecursionError):
        stored = None
    if not isinstance(stored, dict) or stored.get("format") != JOURNAL:
        raise PinstsError(f"{path} is not a pinsts demonstration journal; remove it or use another output")
    diff = first_difference(stored, header)
    if diff is not None:
        raise PinstsError(
            f"{path} is the journal of a library with {diff[0]} = {diff[1]!r:.60}, this run has "
            f"{diff[2]!r:.60}; remove it or use another output"
        )
    out = {}
    for number, line in enumerate(lines[1:], start=2):
        try:
            r = json.loads(line)
            i = r["candidate"]
            ok = is_int(i) and 0 <= i < len(candidates)
            ok = ok and np.array_equal(r["situation"], situation_vector(candidates[i]))
            demo = r["demo"]
            if ok and demo is not None:
                names = DEMO_ARRAYS + (REFINED_ARRAYS if header.get("refine") is not None else ())
                demo = Demonstration(candidates[i], **{k: np.array(demo[k], dtype=float) for k in names})
                ok = all(np.all(np.isfinite(getattr(demo, k))) for k in names)
        except (json.JSONDecodeError, RecursionError, KeyError, TypeError, ValueError):
            ok = False
        if not ok:
            raise PinstsError(f"{path}: line {number} is not a solved candidate of this library")
        out[i] = demo
    return out


def _config(experiment, tests, seed, library_meta: dict, count: int, signature: dict, weights) -> dict:
    return {
        "experiment": experiment,
        "tests": tests,
        "seed": seed,
        "imitation": {"kappa_human": weights[0], "lambda_robot": weights[1]},
        "neighbour": {"candidates": weights[2]},  # plan.Method.candidates (None: the whole library)
        "library": {
            "experiment": library_meta.get("experiment"),
            "seed": library_meta.get("seed"),
            "count": count,
        },
        **signature,
    }


def _cost(v) -> bool:
    """A cost: a number, possibly infinite (a rollout that diverged), not NaN."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v


def _problem_record(r) -> bool:
    return isinstance(r, dict) and all(
        (
            is_int(r.get("iterations")) and r["iterations"] >= 0,
            isinstance(r.get("converged"), bool),
            is_number(r.get("time_s")),
            _cost(r.get("cost")),
            isinstance(r.get("costs"), list) and len(r["costs"]) > 0 and all(_cost(c) for c in r["costs"]),
        )
    )


RECORD_TYPES = {
    "test": lambda v: is_int(v) and v >= 0,
    "situation": lambda v: (
        isinstance(v, dict)
        and is_number(v.get("mass"))
        and is_number(v.get("height"))
        and isinstance(v.get("weights"), list)
        and len(v["weights"]) == 3
        and all(is_number(r) for r in v["weights"])
    ),
    "methods": lambda v: (
        isinstance(v, dict)
        and all(
            isinstance(v.get(m), dict) and all(_problem_record(v[m].get(p)) for p in PROBLEMS)
            for m in METHODS + ((ROBUST,) if ROBUST in v else ())  # robust: not in records before it was added
        )
    ),
    "neighbour": lambda v: is_int(v) and v >= 0,
}


def read_results(folder: str) -> list[dict]:
    """The finished tests of an experiment folder, sorted by test index. A last line without its newline
    (torn by an interruption: that test runs again) is ignored; any other line that is not a complete
    test record, a test recorded twice, or (with the folder's ``config.json``) a test that is not one
    of the experiment's (an index beyond its tests, or a situation other than its draw) is a one-line
    PinstsError naming the test."""
    path = os.path.join(folder, "results.jsonl")
    if not os.path.exists(path):
        return []
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().split("\n")
    except (OSError, UnicodeDecodeError) as e:
        raise PinstsError(f"cannot read {path} ({type(e).__name__})") from None
    records, first_line = {}, {}
    for number, line in enumerate(lines[:-1], start=1):  # lines[-1]: after the last newline
        try:
            r = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            raise PinstsError(f"{path}: line {number} is not JSON") from None
        check_fields(path, f"line {number}", r, RECORD_TYPES)
        test = r["test"]
        if test in records:
            raise PinstsError(
                f"{path}: test {test} is recorded twice (lines {first_line[test]} and {number}); "
                "two runs wrote this folder"
            )
        records[test], first_line[test] = r, number
    ordered = [records[k] for k in sorted(records)]
    config_path = os.path.join(folder, "config.json")
    if os.path.exists(config_path):
        _check_design(path, ordered, _read_config(config_path))
    return ordered


def _check_design(path: str, records: list[dict], config: dict) -> None:
    """Every record is a test of the experiment ``config`` describes: its index below the config's
    number of tests, its situation that test's draw (``design.test_situations``)."""
    tests = config["tests"]
    situations = test_situations(config["experiment"], tests, config["seed"])
    for r in records:
        i, s = r["test"], r["situation"]
        if i >= tests:
            raise PinstsError(f"{path}: test {i} is not a test of this experiment (it has {tests} tests)")
        want = situations[i]
        if not np.allclose(
            [s["mass"], s["height"], *s["weights"]], [want.mass, want.height, *want.weights], rtol=1e-12
        ):
            raise PinstsError(f"{path}: test {i} is not a test of this experiment (another situation)")


def _drop_torn_tail(path: str) -> None:
    """Cut a last line that an interruption left without its newline (that test runs again)."""
    if not os.path.exists(path):
        return
    with open(path, "rb+") as f:
        data = f.read()
        if data and not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)


def _sort_by_test(path: str) -> None:
    """Rewrite a complete ``results.jsonl`` in test order, atomically (the journal is written in the
    order the tests finish; in test order two runs' files compare line by line). The lines are kept
    byte for byte."""
    with open(path, encoding="utf-8") as f:
        lines = f.read().splitlines(keepends=True)
    ordered = sorted(lines, key=lambda line: json.loads(line)["test"])
    if ordered != lines:
        write_text(path, "".join(ordered))


CONFIG_TYPES = {  # the fields of config.json that its reader needs (the others are compared with a run's)
    "tests": lambda v: is_int(v) and v >= 1,
    "experiment": lambda v: v in (1, 2) and is_int(v),
    "seed": lambda v: is_int(v) and v >= 0,
}


def _read_config(path: str) -> dict:
    try:
        with open(path, encoding="utf-8") as f:
            config = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise PinstsError(f"{path} is not a readable experiment config ({type(e).__name__})") from None
    check_fields(path, "the config", config, CONFIG_TYPES)
    return config


def _check_folder(output: str, config: dict) -> dict | None:
    """Check an existing experiment folder against this run before anything is written: its
    config (the same settings; at most as many tests as this run asks), its results (valid records of
    its test situations, ``read_results``). Returns the stored config, or None for a new folder."""
    config_path = os.path.join(output, "config.json")
    if not os.path.exists(config_path):
        if os.path.exists(os.path.join(output, "results.jsonl")):
            raise PinstsError(f"{output} holds results.jsonl but no config.json; use another output folder")
        return None
    old = _read_config(config_path)
    diff = first_difference(
        {k: v for k, v in old.items() if k != "tests"}, {k: v for k, v in config.items() if k != "tests"}
    )
    if diff is not None:
        name, stored, wanted = diff
        raise PinstsError(
            f"{output} holds an experiment with {name} = {stored!r:.60}, this run has {wanted!r:.60}; "
            "use another output folder or the same settings"
        )
    if config["tests"] < old["tests"]:
        raise PinstsError(
            f"{output} holds an experiment of {old['tests']} tests; "
            f"run it with --tests {old['tests']} or more"
        )
    read_results(output)  # valid records of this experiment's tests (old["tests"] <= this run's)
    return old
