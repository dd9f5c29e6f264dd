"""Bad files and bad arguments (issue 17): every file pinsts reads (a library, a solution, an experiment
folder) is checked in full on load, and every bad one ends with one line on stderr, exit status 2, no
traceback and nothing left behind.

The cases the issue found failing, and a fuzz test that mutates valid files with a seeded generator,
run the command line's ``main`` in this process (the same code as ``pinsts``, without a process start
per case; an argparse error is its SystemExit(2)); the issue's cases run in a case folder each as the
current folder, which must stay empty."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pinsts.cli import main
from pinsts.experiments import RECORD_TYPES, _config
from pinsts.experiments import test_situations as draw_tests
from pinsts.ilqr import Settings
from pinsts.library import SHIPPED, settings_signature
from pinsts.plan import CANDIDATES, KAPPA_HUMAN, LAMBDA_ROBOT
from pinsts.solution import Solution, save
from pinsts.tasks.human import HumanTask
from pinsts.tasks.robot import RobotTask

SUBJECT = ["--mass", "80", "--height", "1.8", "--weights", "1,1,1"]
T = 6  # steps of the synthetic solution


def _rewrite_npz(src, dst, **changes) -> None:
    """Copy an .npz with some arrays replaced (None: removed)."""
    with np.load(src) as z:
        data = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    with open(dst, "wb") as f:
        np.savez(f, **data)


def _meta(path) -> dict:
    with np.load(path) as z:
        return json.loads(str(z["meta"]))


def _solution(path) -> str:
    """A small valid solution file with a robot."""
    rng = np.random.default_rng(3)
    sol = Solution(
        time=0.02 * np.arange(T + 1),
        human_q=rng.normal(size=(T + 1, 5)) * 0.1,
        human_v=rng.normal(size=(T + 1, 5)) * 0.1,
        human_tau=rng.normal(size=(T, 5)),
        force=rng.normal(size=(T, 2)),
        mass=80.0,
        height=1.8,
        weights=np.array([1.0, 10.0, 100.0]),
        meta={
            "method": "std",
            "dt": 0.02,
            "human_damping": [3.0] * 5,
            "robot_damping": 3.0,
            "base_distance": 0.5,
        },
        robot_q=np.zeros((T + 1, 5)),
        robot_v=np.zeros((T + 1, 5)),
        robot_tau=np.zeros((T, 5)),
        robot_force=np.zeros((T, 2)),
        robot_base=np.eye(4),
        executed_human_q=np.zeros((T + 1, 5)),
        executed_human_v=np.zeros((T + 1, 5)),
        executed_human_tau=np.zeros((T, 5)),
    )
    return save(path, sol)


def _snapshot(folder) -> dict:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() if p.is_file() else None for p in folder.rglob("*")
    }


def _one_line_error(code, stderr, label) -> str:
    assert code == 2, (label, code, stderr)
    assert "Traceback" not in stderr, (label, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], (label, stderr)
    return lines[0]


# --- the command-line cases of the issue ---------------------------------------------------------


@pytest.fixture(scope="module")
def issue_runs(tmp_path_factory):
    import contextlib
    import io
    import os

    root = tmp_path_factory.mktemp("issue17")
    wrong_w = root / "wrong_w.npz"
    with np.load(SHIPPED[1]) as z:
        _rewrite_npz(SHIPPED[1], wrong_w, human_w=z["human_w"][:, :30])
    list_meta = root / "list_meta.npz"
    _rewrite_npz(SHIPPED[1], list_meta, meta=np.array(json.dumps([1, 2, 3])))
    other = root / "other_settings.npz"
    meta = _meta(SHIPPED[1])
    meta["scene"]["T"] = 50
    _rewrite_npz(SHIPPED[1], other, meta=np.array(json.dumps(meta)))
    solution = _solution(root / "solution.npz")
    sol_list = root / "sol_list.npz"
    _rewrite_npz(solution, sol_list, meta=np.array(json.dumps(["format", "pinsts-solution"])))
    zero = root / "zero.npz"
    with np.load(solution) as z:
        empty = {
            k: z[k][:0] for k in ("human_tau", "force", "robot_tau", "robot_force", "executed_human_tau")
        }
        first = {k: z[k][:1] for k in ("time", "human_q", "human_v", "robot_q", "robot_v", "executed_human_q",
                                       "executed_human_v")}  # fmt: skip
    _rewrite_npz(solution, zero, **empty, **first)
    (root / "garbage.npz").write_bytes(b"garbage")
    cases = {  # name: (arguments, what the error must say, what it must not say)
        "solve, library weights of the wrong length": (
            ["solve", *SUBJECT, "--method", "warm", "--library", wrong_w, "--output", "s.npz"], "human_w", None),
        "experiment, library weights of the wrong length": (
            ["experiment", "--experiment", "1", "--tests", "1", "--library", wrong_w, "--output", "e"], "human_w", None),
        "solve, library meta a JSON list": (
            ["solve", *SUBJECT, "--method", "warm", "--library", list_meta, "--output", "s.npz"], "JSON list", None),
        "replay, solution meta a JSON list": (["replay", sol_list, "--html", "r.html"], "JSON list", None),
        "replay, solution of zero steps": (["replay", zero, "--html", "r.html"], "no steps", None),
        "demos, seed -1": (["demos", "--experiment", "1", "--seed", "-1", "--output", "d.npz"], "seed", None),
        "experiment, seed -1": (["experiment", "--experiment", "1", "--seed", "-1", "--output", "e"], "seed", None),
        "solve, weights -1,10,10": (
            ["solve", "--mass", "80", "--height", "1.8", "--weights", "-1,10,10", "--output", "s.npz"],
            "positive finite numbers",
            "expected one argument",
        ),
        "solve, base distance 0.01": (
            ["solve", *SUBJECT, "--base-distance", "0.01", "--output", "s.npz"], "outside its range", "0.0 cm"),
        "replay, html into a folder": (["replay", solution, "--html", "."], "it is a folder", "busy"),
        "solve, empty output": (["solve", *SUBJECT, "--output", ""], "empty", None),
        "experiment, empty output": (["experiment", "--experiment", "1", "--output", ""], "empty", None),
        "solve, std with a garbage library": (
            ["solve", *SUBJECT, "--method", "std", "--library", root / "garbage.npz", "--output", "s.npz"],
            "not a readable demonstration library",
            None,
        ),
        "experiment, library of other settings": (
            ["experiment", "--experiment", "1", "--library", other, "--output", "e"], "scene.T = 50", None),
    }  # fmt: skip
    folders, runs, here = {}, {}, os.getcwd()
    for i, (name, (args, _, _)) in enumerate(cases.items()):
        folders[name] = root / f"case{i}"
        folders[name].mkdir()
        stderr = io.StringIO()
        try:
            os.chdir(folders[name])
            with contextlib.redirect_stderr(stderr):
                code = main([str(a) for a in args])
        except SystemExit as e:  # argparse's usage errors
            code = e.code
        finally:
            os.chdir(here)
        runs[name] = (code, "", stderr.getvalue())
    return cases, folders, runs


ISSUE_CASES = [
    "solve, library weights of the wrong length",
    "experiment, library weights of the wrong length",
    "solve, library meta a JSON list",
    "replay, solution meta a JSON list",
    "replay, solution of zero steps",
    "demos, seed -1",
    "experiment, seed -1",
    "solve, weights -1,10,10",
    "solve, base distance 0.01",
    "replay, html into a folder",
    "solve, empty output",
    "experiment, empty output",
    "solve, std with a garbage library",
    "experiment, library of other settings",
]


@pytest.mark.parametrize("case", ISSUE_CASES)
def test_issue_case_is_one_line_status_2_and_leaves_nothing(issue_runs, case):
    cases, folders, runs = issue_runs
    code, _stdout, stderr = runs[case]
    line = _one_line_error(code, stderr, case)
    _, must, must_not = cases[case]
    assert must in line, line
    assert must_not is None or must_not not in line, line
    assert list(folders[case].iterdir()) == [], f"{case} left {list(folders[case].iterdir())}"


# --- the fuzz test ----------------------------------------------------------------------------------


def _mutate_npz(rng, src, dst, kind: str) -> str:
    """Write a mutated copy of the .npz ``src``; returns a label."""
    with np.load(src) as z:
        data = {k: z[k] for k in z.files}
    arrays = sorted(k for k in data if k != "meta")
    name = str(rng.choice(arrays))
    a = data[name]
    meta = json.loads(str(data["meta"]))
    if kind == "truncate":
        raw = open(src, "rb").read()
        n = int(rng.integers(0, len(raw) - 1))
        open(dst, "wb").write(raw[:n])
        return f"truncated at {n} of {len(raw)} bytes"
    if kind == "shape":
        changes = {name: np.concatenate([a, a[:1]]) if a.ndim and rng.random() < 0.5 else np.append(a, 1.0)}
    elif kind == "type":
        changes = {name: np.full(a.shape, "x")}
    elif kind == "nan":
        b = a.astype(float).copy()
        b.flat[int(rng.integers(0, b.size))] = rng.choice([np.nan, np.inf])
        changes = {name: b}
    elif kind == "missing":
        changes = {name: None}
    elif kind == "foreign":
        changes = {
            "meta": np.array(['{"format": "other"}', '{"a": 1}', '"text"', "3"][int(rng.integers(0, 4))])
        }
    elif kind == "meta list":
        changes = {"meta": np.array(json.dumps(list(meta.items())))}
    elif kind == "meta field type":
        key = str(rng.choice(sorted(k for k in meta if k not in ("versions", "solver"))))
        value = [[1], {"a": None}, -1.5][int(rng.integers(0, 3))]
        changes = {"meta": np.array(json.dumps({**meta, key: value}))}
        name = f"meta[{key}]"
    elif kind == "zero":
        changes = {k: v[:0] for k, v in data.items() if k != "meta" and v.ndim and k != "robot_base"}
        name = "every array"
    else:
        raise ValueError(kind)
    _rewrite_npz(src, dst, **changes)
    return f"{kind} of {name}"


NPZ_KINDS = ("truncate", "shape", "type", "nan", "missing", "foreign", "meta list", "meta field type", "zero")


def _experiment_folder(folder) -> None:
    """A valid finished-test-0 experiment folder of the command line's defaults, built without solving."""
    folder.mkdir()
    signature = settings_signature(HumanTask(), RobotTask(), Settings())
    meta = _meta(SHIPPED[1])
    config = _config(1, 2, 0, meta, meta["count"], signature, (KAPPA_HUMAN, LAMBDA_ROBOT, CANDIDATES))
    (folder / "config.json").write_text(json.dumps(config))
    shutil.copy(SHIPPED[1], folder / "demos.npz")
    s = draw_tests(1, 1, 0)[0]
    problem = {"iterations": 3, "converged": True, "status": "converged", "time_s": 0.1, "cost": 2.0,
               "costs": [3.0, 2.5, 2.0]}  # fmt: skip
    record = {"test": 0, "situation": {"mass": s.mass, "height": s.height, "weights": list(s.weights)},
              "methods": {m: {"human": problem, "robot": problem} for m in ("std", "warm", "imitation", "combined")},
              "neighbour": 0}  # fmt: skip
    assert set(record) == set(RECORD_TYPES)
    (folder / "results.jsonl").write_text(json.dumps(record) + "\n")


def _mutate_text(rng, path, kind: str) -> str:
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    if kind == "truncate":  # a config cut anywhere; results cut inside the last complete line
        n = int(rng.integers(1, len(text) - 1))
        path.write_text(text[:n] + ("\n" if path.suffix == ".jsonl" else ""))
        return f"{path.name} truncated at {n}"
    if kind == "foreign":
        path.write_text(['{"a": 1}\n', "[1, 2]\n", '"x"\n', "null\n"][int(rng.integers(0, 4))])
        return f"{path.name} foreign JSON"
    obj = json.loads(lines[0])
    if kind == "field type":
        key = str(rng.choice(sorted(obj)))
        obj[key] = ["x", [1], None, -1.5][int(rng.integers(0, 4))]
        if path.name == "config.json" and key in (
            "human_task",
            "robot_task",
            "solver",
            "imitation",
            "library",
        ):
            obj[key] = "x"  # other settings are a refusal too, this one a type error
        path.write_text(json.dumps(obj) + "\n")
        return f"{path.name} field {key}"
    if kind == "nan":
        if path.name == "config.json":
            obj["imitation"]["kappa_human"] = float("nan")
        else:
            obj["methods"]["std"]["robot"]["cost"] = float("nan")
        path.write_text(json.dumps(obj) + "\n")
        return f"{path.name} NaN"
    raise ValueError(kind)


def _run_main(capsys, args) -> tuple[int, str]:
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("seed", range(5))
def test_fuzzed_files_give_one_line_and_status_2(tmp_path, capsys, seed):
    rng = np.random.default_rng([17, seed])
    good_solution = _solution(tmp_path / "good_solution.npz")
    runs = []
    for kind in NPZ_KINDS:
        lib = tmp_path / f"lib_{kind}.npz"
        label = _mutate_npz(rng, SHIPPED[1], lib, kind)
        out = tmp_path / "never.npz"
        runs.append(
            (f"library: {label}", ["solve", *SUBJECT, "--method", "warm", "--library", lib, "--output", out])
        )
        sol = tmp_path / f"sol_{kind}.npz"
        label = _mutate_npz(rng, good_solution, sol, kind)
        runs.append((f"solution: {label}", ["replay", sol, "--html", tmp_path / "never.html"]))
    for label, args in runs:
        code, err = _run_main(capsys, args)
        _one_line_error(code, err, label)
    assert not (tmp_path / "never.npz").exists() and not (tmp_path / "never.html").exists()

    for target in ("config.json", "results.jsonl", "demos.npz"):
        kinds = NPZ_KINDS if target == "demos.npz" else ("truncate", "foreign", "field type", "nan")
        for kind in kinds:
            folder = tmp_path / f"exp_{target}_{kind}"
            _experiment_folder(folder)
            path = folder / target
            if target == "demos.npz":
                label = _mutate_npz(rng, SHIPPED[1], tmp_path / "mutated.npz", kind)
                shutil.move(tmp_path / "mutated.npz", path)
            else:
                label = _mutate_text(rng, path, kind)
            before = _snapshot(folder)
            code, err = _run_main(
                capsys, ["experiment", "--experiment", "1", "--tests", "2", "--output", folder]
            )
            _one_line_error(code, err, f"experiment folder: {label}")
            assert _snapshot(folder) == before, label


def test_an_experiment_folder_names_what_differs(tmp_path, capsys):
    folder = tmp_path / "e"
    _experiment_folder(folder)
    code, err = _run_main(capsys, ["experiment", "--experiment", "1", "--tests", "2", "--kappa", "0.2",
                                   "--output", folder])  # fmt: skip
    assert "imitation.kappa_human = 0.1, this run has 0.2" in _one_line_error(code, err, "kappa")
    code, err = _run_main(capsys, ["experiment", "--experiment", "1", "--tests", "1", "--output", folder])
    assert "--tests 2 or more" in _one_line_error(code, err, "fewer tests")
