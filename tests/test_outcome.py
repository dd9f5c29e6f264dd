"""Honest outcomes: a plan holds only when both problems converged and the person ends standing;
`pinsts solve` writes a plan that does not hold, says why on one line and exits 3."""

from __future__ import annotations

import json

import numpy as np
from helpers import run_cli

from pinsts.ilqr import ILQRResult
from pinsts.outcome import STILL, UPRIGHT_DEG, assess, segments_from_vertical_deg


def _result(X: np.ndarray, status: str = "converged") -> ILQRResult:
    T = X.shape[0] - 1
    return ILQRResult(
        w=np.zeros(1), X=X, U=np.zeros((T, 7)), iterations=7, converged=status == "converged",
        status=status, time_s=0.0, cost=1.0, costs=np.ones(8), total_cost=1.0,
    )


def _human_states(q_final_deg, v_final) -> np.ndarray:
    X = np.zeros((3, 10))
    X[-1, :5] = np.radians(q_final_deg)
    X[-1, 5:] = v_final
    return X


def test_segments_from_vertical_are_the_cumulative_joint_angles():
    # ankle 10, knee -25, hip 20 deg: shank 10, thigh -15, trunk 5 deg from vertical
    np.testing.assert_allclose(segments_from_vertical_deg(np.radians([10, -25, 20, 90, -30])), [10, 15, 5])


def test_a_converged_standing_still_plan_holds():
    X = _human_states([1.0, -1.5, 0.8, 170, -60], np.full(5, 0.9 * STILL))
    outcome = assess(_result(X), None)
    assert outcome.ok and outcome.reasons == ()
    np.testing.assert_allclose(outcome.segments_deg, [1.0, 0.5, 0.3], atol=1e-12)


def test_each_failed_criterion_gives_its_reason():
    leaning = _human_states([0, 0, UPRIGHT_DEG + 0.5, 0, 0], np.zeros(5))  # trunk 3.5 deg
    moving = _human_states([0, 0, 0, 0, 0], np.array([0, 0, 0, 0, -1.5 * STILL]))
    cases = {
        "lean": (assess(_result(leaning), None), ["does not end standing"]),
        "moving": (assess(_result(moving), None), ["still moving"]),
        "capped": (assess(_result(_human_states([0] * 5, np.zeros(5)), "max_iterations"), None), ["human problem"]),
    }
    for label, (outcome, words) in cases.items():
        assert not outcome.ok, label
        assert len(outcome.reasons) == len(words), (label, outcome.reasons)
        assert all(w in r for w, r in zip(words, outcome.reasons)), (label, outcome.reasons)


def test_the_robot_controllers_executed_human_decides_when_there_is_one():
    standing = _human_states([0] * 5, np.zeros(5))
    coupled = np.zeros((3, 20))  # [q_H, q_R, v_H, v_R]: the executed human ends seated
    coupled[-1, :3] = np.radians([0, -90, 90])
    coupled[-1, 15:] = 10.0  # the robot's own joints may move: only the person is judged
    outcome = assess(_result(standing), _result(coupled))
    assert not outcome.ok
    assert len(outcome.reasons) == 1 and "does not end standing" in outcome.reasons[0]
    np.testing.assert_allclose(outcome.segments_deg, [0, 90, 0], atol=1e-9)


def test_solve_exits_3_and_still_writes_a_plan_that_does_not_hold(tmp_path):
    out = tmp_path / "capped.npz"
    args = ["solve", "--mass", "75", "--height", "1.75", "--weights", "10,300,30", "--method", "std",
            "--max-iter", "2", "--json", "--output", str(out)]
    run = run_cli(*args, timeout=300)
    assert run.returncode == 3, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not hold" in lines[0] and "Traceback" not in run.stderr
    summary = json.loads(run.stdout)
    assert summary["ok"] is False
    assert any("did not converge (max_iterations, 2 iterations)" in r for r in summary["reasons"])
    with np.load(out) as z:
        meta = json.loads(str(z["meta"]))
    assert meta["ok"] is False and meta["reasons"] == summary["reasons"]
    assert meta["human"]["iterations"] == 2 and meta["robot"]["iterations"] == 2
