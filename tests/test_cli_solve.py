"""``pinsts solve`` end to end (issues 3, 4): one quick subject solved in a subprocess
writes a solution file with every field and a ``--json`` summary of both problems; bad input ends
with one line on stderr, a non-zero exit, no traceback and nothing written.

Every case runs in its own process; the processes are started together to keep the suite fast."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import PREPARED, run_cli_cases

from pinsts.solution import load

SUBJECT = ["--mass", "80", "--height", "1.8", "--weights", "1,1,1"]
BAD = {  # case: (arguments replacing SUBJECT and the method, output relative to the case folder, word in the error)
    "mass -1": (["--mass", "-1", "--height", "1.8", "--weights", "1,1,1"], "out.npz", "mass"),
    "mass 0": (["--mass", "0", "--height", "1.8", "--weights", "1,1,1"], "out.npz", "mass"),
    "mass nan": (["--mass", "nan", "--height", "1.8", "--weights", "1,1,1"], "out.npz", "mass"),
    "height 0": (["--mass", "80", "--height", "0", "--weights", "1,1,1"], "out.npz", "height"),
    "height 4": (["--mass", "80", "--height", "4", "--weights", "1,1,1"], "out.npz", "height"),
    "weights zero": (["--mass", "80", "--height", "1.8", "--weights=1,0,1"], "out.npz", "weights"),
    "weights negative": (["--mass", "80", "--height", "1.8", "--weights=-1,1,1"], "out.npz", "weights"),
    "weights nan": (["--mass", "80", "--height", "1.8", "--weights=1,nan,1"], "out.npz", "weights"),
    "weights two numbers": (["--mass", "80", "--height", "1.8", "--weights=1,1"], "out.npz", "weights"),
    "weights text": (["--mass", "80", "--height", "1.8", "--weights=weak,knee,hip"], "out.npz", "weights"),
    "unknown method": ([*SUBJECT, "--method", "magic"], "out.npz", "method"),
    "kappa negative": ([*SUBJECT, "--method", "combined", "--kappa=-0.1"], "out.npz", "kappa"),
    "robot lambda nan": (
        [*SUBJECT, "--method", "combined", "--robot-lambda", "nan"],
        "out.npz",
        "robot-lambda",
    ),
    "missing library": (
        [*SUBJECT, "--method", "warm", "--library", "/nonexistent/demos.npz"],
        "out.npz",
        "library",
    ),
    "missing folder": (SUBJECT, "missing/out.npz", "cannot write"),
    "folder is a file": (SUBJECT, "afile/out.npz", "cannot write"),
    "output is a folder": (SUBJECT, "existing_folder", "cannot write"),
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{case: (folder, output, returncode, stdout, stderr)}; the good run and every bad one in parallel."""
    root = tmp_path_factory.mktemp("solve")
    cases = {"good": ([*SUBJECT, "--method", "std", "--json"], "solution.npz")}
    cases["kappa"] = ([*SUBJECT, "--method", "imitation", "--kappa", "0.8", "--json"], "solution.npz")
    cases["robust"] = ([*SUBJECT, "--method", "robust", "--json"], "solution.npz")
    cases.update({name: (args, rel) for name, (args, rel, _) in BAD.items()})
    return run_cli_cases("solve", cases, root, lambda folder, rel: str(folder / rel), timeout=300)


FILE_FIELDS = (
    "time", "human_q", "human_v", "human_tau", "force", "robot_q", "robot_v", "robot_tau", "robot_force",
    "robot_base", "mass", "height", "weights", "meta",
)  # fmt: skip


def test_solve_writes_a_complete_solution_file(runs):
    folder, output, code, _stdout, stderr = runs["good"]
    assert code == 0, stderr
    assert "Traceback" not in stderr
    assert sorted(p.name for p in folder.iterdir()) == sorted([*PREPARED, "solution.npz"])  # no temp file
    with np.load(output, allow_pickle=False) as z:
        assert set(FILE_FIELDS) <= set(z.files), sorted(set(FILE_FIELDS) - set(z.files))
    s = load(output)
    T = s.T
    assert s.time.shape == (T + 1,) and s.human_q.shape == (T + 1, 5) and s.human_v.shape == (T + 1, 5)
    assert s.human_tau.shape == (T, 5) and s.force.shape == (T, 2)
    assert s.robot_q.shape == (T + 1, 5) and s.robot_v.shape == (T + 1, 5) and s.robot_tau.shape == (T, 5)
    assert s.robot_force.shape == (T, 2) and s.robot_base.shape == (4, 4)
    assert (s.mass, s.height) == (80.0, 1.8) and np.array_equal(s.weights, [1.0, 1.0, 1.0])
    m = s.meta
    for key in ("method", "human", "robot", "dt", "integrator", "versions", "human_costs", "robot_costs"):
        assert key in m, key
    assert m["method"] == "std" and m["dt"] > 0
    assert {"pinsts", "pinocchio", "numpy"} <= set(m["versions"])
    assert len(m["human_costs"]) == m["human"]["iterations"] + 1
    assert len(m["robot_costs"]) == m["robot"]["iterations"] + 1


def test_solve_json_summary_reports_both_problems(runs):
    _, output, code, stdout, _ = runs["good"]
    assert code == 0
    summary = json.loads(stdout)  # one JSON object, nothing else on stdout
    s = load(output)
    for problem in ("human", "robot"):
        r = summary[problem]
        assert {"iterations", "converged", "time_s", "cost"} <= set(r)
        assert isinstance(r["iterations"], int) and r["iterations"] >= 1
        assert r["converged"] is True
        assert r["time_s"] > 0 and math.isfinite(r["cost"]) and r["cost"] > 0
        assert r["iterations"] == s.meta[problem]["iterations"]
        assert r["cost"] == pytest.approx(s.meta[f"{problem}_costs"][-1], rel=1e-12)
    assert summary["library"] is None and summary["neighbour"] is None and summary["imitation"] is None
    effort = summary["robot_effort"]  # the peak joint torques against the robot URDF's limits
    assert np.allclose(effort["peak_N_m"], np.abs(s.robot_tau).max(axis=0), atol=1e-3)
    assert effort["max_ratio"] == pytest.approx(
        max(p / q for p, q in zip(effort["peak_N_m"], effort["limit_N_m"])), rel=1e-4
    )
    assert effort["max_ratio"] <= 1.0


def test_kappa_sets_the_human_imitation_weight_relative_to_the_neighbours_cost(runs):
    from pinsts.library import default_library, load_library
    from pinsts.plan import LAMBDA_ROBOT, demonstration_cost
    from pinsts.tasks.human import Situation

    _, output, code, stdout, stderr = runs["kappa"]
    assert code == 0, stderr
    meta = load(output).meta
    from pinsts.models import human
    from pinsts.plan import choose_neighbour
    from pinsts.scene import Scene
    from pinsts.tasks.human import human_problem

    subject = Situation(80.0, 1.8, (1.0, 1.0, 1.0))
    library = load_library(default_library(subject))
    body = Scene().human(80.0, 1.8)
    # the neighbour: of all the library's demonstrations, the cheapest warm start for this problem
    demo = choose_neighbour(human_problem(subject, agent=body), body, library.demos)
    assert meta["lambda"][0] == pytest.approx(0.8 * demonstration_cost(demo), rel=1e-9)
    assert meta["lambda"][1] == LAMBDA_ROBOT and meta["kappa_human"] == 0.8
    summary = json.loads(stdout)
    assert summary["human"]["converged"] is True
    # --json says which neighbour and which imitation weights were used
    assert summary["library"] == default_library(subject)
    index = library.demos.index(demo)
    assert summary["neighbour"]["index"] == index and summary["neighbour"]["weights"] == list(
        demo.situation.weights
    )
    assert summary["imitation"] == {
        "kappa_human": 0.8,
        "lambda_human": meta["lambda"][0],
        "lambda_robot": LAMBDA_ROBOT,
    }


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_fails_with_one_line_and_writes_nothing(runs, case):
    folder, _output, code, stdout, stderr = runs[case]
    assert code != 0
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], stderr
    assert BAD[case][2] in lines[0], lines[0]
    assert sorted(p.name for p in folder.iterdir()) == PREPARED, "something was written"
    assert list((folder / "existing_folder").iterdir()) == []
    assert "nan" not in stdout.lower()


def test_robust_reports_its_race_and_takes_at_most_stds_iterations(runs):
    """``--method robust``: each problem's summary says which start was kept and how the other ended; the
    human's iterations are at most the std run's (the same subject, the same problem)."""
    _, output, code, stdout, stderr = runs["robust"]
    assert code == 0, stderr
    robust, std = json.loads(stdout), json.loads(runs["good"][3])
    for problem in ("human", "robot"):
        race = robust[problem]["race"]
        assert race["kept"] in ("cold", "memory") and set(race["runs"]) == {"cold", "memory"}
        assert race["runs"][race["kept"]]["iterations"] == robust[problem]["iterations"]
        assert robust[problem]["converged"] is True
        assert load(output).meta[problem]["race"] == race
    assert robust["human"]["iterations"] <= std["human"]["iterations"]
    assert robust["library"] is not None and robust["neighbour"] is not None
