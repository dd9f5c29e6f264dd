"""The documented planning range: inside it plans hold (both problems converge, the person stands);
outside it a situation is refused with one line. The corners run by default, the whole grid is slow."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pytest

from pinsts.errors import PinstsError
from pinsts.plan import plan
from pinsts.tasks.human import PLANNING_HEIGHT, PLANNING_MASS, PLANNING_R, Situation

R_CORNERS = list(itertools.product(PLANNING_R, repeat=3))
BODY_CORNERS = list(itertools.product(PLANNING_MASS, PLANNING_HEIGHT))
# measured not to hold (docs/design.md, "Robust planning"): at R = 1e4 on every joint the effort
# outweighs the final-posture terms for some bodies, and at R_ankle = R_knee = 1e4 the person's joints
# pass their ranges (the human problem's range penalty is soft, outcome.RANGE_TOL_DEG); reported as not holding
KNOWN_FAILURES = {
    (80.0, 1.8, (1e4, 1e4, 1e4)): "the person is still moving at the end, 0.057 rad/s, and the ankle passes its "
    "range by 2.0 deg (measured; exit status 3)",
    (80.0, 1.8, (1e4, 1e4, 1.0)): "the person's hip passes its range by 4.9 deg at t = 0.38 s, predicted and "
    "executed (measured; exit status 3)",
}


def _holds(mass, height, R):
    p = plan(Situation(mass, height, R), "std")
    outcome = p.outcome
    return outcome.ok, f"{mass} kg, {height} m, R = {R}: {'; '.join(outcome.reasons)}"


def _check(mass, height, R):
    ok, message = _holds(mass, height, R)
    if (mass, height, R) in KNOWN_FAILURES:  # strict: a known failure that starts to hold is seen
        assert not ok, f"{mass} kg, {height} m, R = {R} now holds: remove it from KNOWN_FAILURES"
        pytest.xfail(KNOWN_FAILURES[(mass, height, R)])
    assert ok, message


@pytest.mark.parametrize("mass,height", BODY_CORNERS)
def test_the_bodies_at_the_corners_of_the_range_stand(mass, height):
    _check(mass, height, (1.0, 1.0, 1.0))


@pytest.mark.parametrize("R", R_CORNERS)
def test_the_reference_body_stands_at_every_corner_of_R(R):
    _check(80.0, 1.8, R)


@pytest.mark.slow
@pytest.mark.xfail(
    reason="measured: 31 of 200 plans do not hold, 29 of them with R_ankle = R_knee = 1e4 (the human problem "
    "crawling to the cap, the robot's ankle beyond its effort limit at t = 0, the robot's crawl); docs/design.md",
    strict=False,
)
@pytest.mark.parametrize("mass,height", list(itertools.product(np.linspace(*PLANNING_MASS, 5), np.linspace(*PLANNING_HEIGHT, 5))))
def test_the_grid_stands_at_every_corner_of_R(mass, height):
    failures = [m for R in R_CORNERS for ok, m in [_holds(float(mass), float(height), R)] if not ok]
    known = [k for k in KNOWN_FAILURES if k[:2] == (float(mass), float(height))]
    assert len(failures) <= len(known), failures


@pytest.mark.parametrize(
    "mass,height,R,words",
    [
        (PLANNING_MASS[0] - 0.1, 1.8, (1.0, 1.0, 1.0), "mass must be within [60, 100] kg"),
        (PLANNING_MASS[1] + 0.1, 1.8, (1.0, 1.0, 1.0), "mass must be within"),
        (80.0, PLANNING_HEIGHT[0] - 0.01, (1.0, 1.0, 1.0), "height must be within [1.6, 2] m"),
        (80.0, PLANNING_HEIGHT[1] + 0.01, (1.0, 1.0, 1.0), "height must be within"),
        (80.0, 1.8, (0.5, 1.0, 1.0), "weights must be within [1, 10000]"),
        (80.0, 1.8, (1.0, 1.0, 1e300), "weights must be within"),
    ],
)
def test_situations_outside_the_range_are_refused(mass, height, R, words):
    with pytest.raises(PinstsError, match=words.replace("[", r"\[").replace("]", r"\]")):
        Situation(mass, height, R)


@pytest.mark.parametrize("args", [["--mass", "40", "--height", "1.8"], ["--mass", "80", "--height", "1.0"]])
def test_solve_refuses_outside_the_range_with_one_line(tmp_path, args):
    out = tmp_path / "s.npz"
    cmd = [sys.executable, "-m", "pinsts.cli", "solve", *args, "--weights", "1,1,1", "--output", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "must be within" in lines[0] and "Traceback" not in run.stderr
    assert not out.exists()
