"""``pinsts urdf`` end to end (docs/file-formats.md): a URDF that Pinocchio loads, or on bad input a one-line
error on stderr, a non-zero exit, no traceback and nothing written (not even a temporary file).

Every case runs in its own process; the processes are started together to keep the suite fast."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from helpers import PREPARED, run_cli_cases

GOOD = {
    "human": ["--agent", "human", "--mass", "70", "--height", "1.7"],
    "robot-json": ["--agent", "robot", "--mass", "80", "--height", "1.8", "--json"],
}
BAD_SUBJECTS = {
    "mass -1": ("-1", "1.8"),
    "mass 0": ("0", "1.8"),
    "mass nan": ("nan", "1.8"),
    "mass inf": ("inf", "1.8"),
    "height 0": ("80", "0"),
    "height 4": ("80", "4"),
}
BAD_PATHS = {  # output path relative to the case's folder (None: an absolute path given below)
    "missing folder": "missing/x.urdf",
    "folder is a regular file": "afile/x.urdf",  # root ignores chmod, a file as a folder blocks anyone
    "output is a folder": "existing_folder",
    "under /proc": None,
}
PROC_PATH = "/proc/pinsts-test-should-not-exist.urdf"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{case: (folder, output, CompletedProcess-like (returncode, stdout, stderr))}, run in parallel."""
    root = tmp_path_factory.mktemp("cli")
    cases = {}
    for name, args in GOOD.items():
        cases[name] = (args, "out.urdf")
    for name, (mass, height) in BAD_SUBJECTS.items():
        cases[name] = (["--agent", "human", "--mass", mass, "--height", height], "out.urdf")
    for name, rel in BAD_PATHS.items():
        cases[name] = (["--agent", "human", "--mass", "80", "--height", "1.8"], rel)
    return run_cli_cases(
        "urdf", cases, root, lambda folder, rel: PROC_PATH if rel is None else str(folder / rel), timeout=120
    )


@pytest.mark.parametrize("case", sorted(GOOD))
def test_urdf_writes_a_model_pinocchio_loads(runs, case):
    folder, output, code, stdout, stderr = runs[case]
    assert code == 0, stderr
    model = pin.buildModelFromUrdf(output)
    assert model.nq == 5
    tip = "end_effector" if case.startswith("robot") else "hand"
    assert model.existFrame(tip)
    # the passive damping the dynamics use is in the file: the plant built from it has the same
    from pinsts.models import HUMAN_DAMPING, ROBOT_DAMPING, human, human_plant, robot

    default = ROBOT_DAMPING if case.startswith("robot") else HUMAN_DAMPING
    assert np.array_equal(model.damping, np.full(5, default))
    agent = robot() if case.startswith("robot") else human(80.0, 1.8)
    plant = human_plant(agent, 0.02) if not case.startswith("robot") else None
    assert np.array_equal(model.damping, agent.model.damping)
    assert plant is None or np.array_equal(plant.damping, model.damping)
    assert "\n    <inertial>" in Path(output).read_text()  # indented, one element per line
    assert sorted(p.name for p in folder.iterdir()) == [
        "afile",
        "existing_folder",
        "out.urdf",
    ]  # no temp file
    if case.endswith("json"):
        summary = json.loads(stdout)
        assert summary == {"agent": "robot", "mass": 80.0, "height": 1.8, "output": output}
    else:
        assert "wrote" in stdout


@pytest.mark.parametrize("case", [*BAD_SUBJECTS, *BAD_PATHS])
def test_bad_input_fails_with_one_line_and_writes_nothing(runs, case):
    folder, _, code, _, stderr = runs[case]
    assert code != 0
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], stderr
    assert sorted(p.name for p in folder.iterdir()) == PREPARED, "something was written"
    assert list((folder / "existing_folder").iterdir()) == []
    assert not Path(PROC_PATH).exists()
    if case in BAD_SUBJECTS:
        assert ("mass" if case.startswith("mass") else "height") in lines[0]
    else:
        assert "cannot write" in lines[0]
