"""Honest outcomes: a plan holds only when both problems converged, the person ends standing, both
agents stay within their joint ranges and the robot within its effort limits; `pinsts solve` writes a
plan that does not hold, says why on one line and exits 3. Each threshold is tested just inside (the
plan holds) and just outside (it fails, with its phrase), so that a threshold changed by mistake fails."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from helpers import run_cli

from pinsts.errors import PinstsError
from pinsts.ilqr import ILQRResult
from pinsts.models import human
from pinsts.outcome import (
    RANGE_TOL_DEG,
    STILL,
    UPRIGHT_DEG,
    assess,
    effort_violations,
    range_violations,
    segments_from_vertical_deg,
)
from pinsts.plan import plan
from pinsts.tasks.human import Situation

JOINTS = ("ankle", "knee", "hip", "shoulder", "elbow")
# the documented thresholds (docs/file-formats.md, meta ``ok``), written here and not imported, so that a
# threshold of pinsts.outcome changed by mistake moves a boundary these tests hold it to
UPRIGHT = 3.0  # shank, thigh and trunk from vertical at T [deg]
SPEED = 0.05  # every joint of the person slower than this at T [rad/s]
RANGE_TOL = 0.5  # every joint within its URDF range to within this [deg]
EPS_DEG = 0.01  # how far inside or outside a boundary the two sides are taken [deg]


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


# the joint angles [deg] that put one segment (shank, thigh, trunk) at a from vertical, the others at 0
SEGMENT_ALONE = {
    "shank": lambda a: [a, -a, 0, 0, 0],
    "thigh": lambda a: [0, a, -a, 0, 0],
    "trunk": lambda a: [0, 0, a, 0, 0],
}


@pytest.mark.parametrize("segment", list(SEGMENT_ALONE))
@pytest.mark.parametrize("sign", [1, -1], ids=["forward", "backward"])
def test_standing_angle_boundary(segment, sign):
    """Each segment just within 3 deg of vertical holds, just beyond does not."""
    inside = _human_states(SEGMENT_ALONE[segment](sign * (UPRIGHT - EPS_DEG)), np.zeros(5))
    outside = _human_states(SEGMENT_ALONE[segment](sign * (UPRIGHT + EPS_DEG)), np.zeros(5))
    held = assess(_result(inside), None)
    assert held.ok, held.reasons
    assert max(held.segments_deg) == pytest.approx(UPRIGHT - EPS_DEG)
    failed = assess(_result(outside), None)
    assert not failed.ok and len(failed.reasons) == 1
    assert "does not end standing" in failed.reasons[0] and "at most 3)" in failed.reasons[0]


@pytest.mark.parametrize("joint", range(5), ids=JOINTS)
@pytest.mark.parametrize("sign", [1, -1], ids=["positive", "negative"])
def test_final_speed_boundary(joint, sign):
    """Every joint of the person just slower than 0.05 rad/s at T holds, just faster does not."""
    v = np.zeros(5)
    v[joint] = sign * SPEED * (1 - 1e-3)
    held = assess(_result(_human_states([0] * 5, v)), None)
    assert held.ok, held.reasons
    v[joint] = sign * SPEED * (1 + 1e-3)
    failed = assess(_result(_human_states([0] * 5, v)), None)
    assert not failed.ok and len(failed.reasons) == 1
    assert "still moving" in failed.reasons[0] and "at most 0.05)" in failed.reasons[0]


LOWER = np.radians([-45.0, -140.0, -20.0, -50.0, -150.0])  # the human URDF's ranges [rad]
UPPER = np.radians([30.0, 5.0, 125.0, 180.0, 5.0])


def _excursion(joint: int, side: str, excess_deg) -> np.ndarray:
    """Q (11, 5) [rad] mid-range but for ``joint``: beyond its ``side`` limit by ``excess_deg`` [deg]
    at knots 4, 5, 6, by half the tolerance at knot 2 (beyond the range, within the tolerance), at the
    limit itself at knots 3 and 7."""
    Q = np.tile((LOWER + UPPER) / 2, (11, 1))
    limit, out = (UPPER[joint], 1.0) if side == "upper" else (LOWER[joint], -1.0)
    Q[3:8, joint] = limit
    Q[2, joint] = limit + out * np.radians(RANGE_TOL / 2)
    Q[4:7, joint] = limit + out * np.radians(excess_deg)
    return Q


@pytest.mark.parametrize("joint", range(5), ids=JOINTS)
@pytest.mark.parametrize("side", ["lower", "upper"])
def test_joint_range_boundary(joint, side):
    """A joint just within 0.5 deg of its range holds; just beyond it is named with its
    excess and when: the peak knot, the first and last knots beyond the tolerance."""
    dt = 0.02
    tol = RANGE_TOL
    inside = range_violations(_excursion(joint, side, [tol - 2 * EPS_DEG, tol - EPS_DEG, tol - 2 * EPS_DEG]),
                              LOWER, UPPER, JOINTS, dt)
    assert inside == []
    peak = tol + 2 * EPS_DEG
    Q = _excursion(joint, side, [tol + EPS_DEG, peak, tol + EPS_DEG])
    found = range_violations(Q, LOWER, UPPER, JOINTS, dt, agent="robot")
    assert len(found) == 1
    v = found[0]
    assert (v.agent, v.joint, v.knots) == ("robot", JOINTS[joint], 3)  # not knot 2, within the tolerance
    assert v.excess_deg == pytest.approx(peak)
    assert (v.peak_time_s, v.first_s, v.last_s) == pytest.approx((5 * dt, 4 * dt, 6 * dt))
    assert (v.lower_deg, v.upper_deg) == pytest.approx(np.degrees([LOWER[joint], UPPER[joint]]))
    phrase = v.phrase()
    assert phrase.startswith(f"the robot's {JOINTS[joint]} passes its range")
    assert f"by {peak:.1f} deg at t = 0.10 s (beyond it from 0.08 to 0.12 s)" in phrase
    standing = _result(_human_states([0] * 5, np.zeros(5)))
    assert assess(standing, None, ranges=inside).ok
    failed = assess(standing, None, ranges=found)
    assert not failed.ok and failed.reasons == (phrase,)


def test_joint_range_tolerance_is_an_argument_and_bad_shapes_are_refused():
    Q = _excursion(2, "upper", [0.3, 0.3, 0.3])
    assert range_violations(Q, LOWER, UPPER, JOINTS, 0.02) == []  # within the default 0.5 deg
    assert [v.joint for v in range_violations(Q, LOWER, UPPER, JOINTS, 0.02, tol_deg=0.2)] == ["hip"]
    with pytest.raises(PinstsError, match="range_violations needs Q"):
        range_violations(Q[:, :4], LOWER, UPPER, JOINTS, 0.02)


@pytest.mark.parametrize("sign", [1, -1], ids=["positive", "negative"])
def test_robot_effort_limit_boundary(sign):
    """A robot torque at its effort limit holds; just beyond it is named with its excess and when."""
    limit = np.array([400.0, 300.0, 200.0, 100.0, 50.0])
    names = [f"robot_{j}" for j in JOINTS]
    tau = np.zeros((10, 5))
    tau[3:6, 1] = sign * limit[1]
    assert effort_violations(tau, limit, names, 0.02) == []
    tau[4, 1] = sign * limit[1] * (1 + 1e-3)
    found = effort_violations(tau, limit, names, 0.02)
    assert len(found) == 1 and found[0].joint == "robot_knee" and found[0].steps == 1
    assert found[0].excess_N_m == pytest.approx(1e-3 * limit[1])
    standing = _result(_human_states([0] * 5, np.zeros(5)))
    assert assess(standing, None, violations=[]).ok
    failed = assess(standing, None, violations=found)
    assert not failed.ok and len(failed.reasons) == 1
    assert failed.reasons[0].startswith("the robot's robot_knee torque exceeds its 300 N m limit by 0.3 N m")
    assert "at t = 0.08 s (beyond it from 0.08 to 0.08 s)" in failed.reasons[0]


@pytest.fixture(scope="module")
def held_plan():
    """A plan that holds (80 kg, 1.8 m, a healthy person, ``std``: about 0.2 s)."""
    p = plan(Situation(80.0, 1.8, (1.0, 1.0, 1.0)), "std")
    assert p.outcome.ok and p.range_violations == [], p.outcome.reasons
    return p


def test_a_plan_checks_the_predicted_and_executed_person_and_the_robot_against_their_urdf_ranges(held_plan):
    """``Plan.range_violations`` reads the human problem's X against the human plant's limits and the
    robot problem's X against the coupled plant's, with each agent's joint names."""
    p = held_plan
    hp, rp = p.human_ocp.plant, p.robot_ocp.plant
    Xh, Xr = p.human.X.copy(), p.robot.X.copy()
    hip, knee = hp.layout.human_q.start + 2, rp.layout.robot_q.start + 1  # the person's hip, the robot's knee
    Xh[20, hip] = hp.model.upperPositionLimit[hip] + np.radians(RANGE_TOL + 0.2)
    Xr[30, knee] = rp.model.lowerPositionLimit[knee] - np.radians(RANGE_TOL + 0.3)
    Xr[31, 0] = rp.model.upperPositionLimit[0] + np.radians(RANGE_TOL + 0.4)  # the executed ankle
    bent = replace(p, human=replace(p.human, X=Xh), robot=replace(p.robot, X=Xr))
    found = [(v.agent, v.joint, round(v.excess_deg, 6), v.peak_time_s) for v in bent.range_violations]
    dt = hp.dt
    assert found == [
        ("predicted person", "hip", RANGE_TOL + 0.2, pytest.approx(20 * dt)),
        ("person", "ankle", RANGE_TOL + 0.4, pytest.approx(31 * dt)),
        ("robot", "knee", RANGE_TOL + 0.3, pytest.approx(30 * dt)),
    ]
    outcome = bent.outcome
    assert not outcome.ok and len(outcome.reasons) == 3
    assert outcome.reasons[0].startswith("the predicted person's hip passes its range [-20, 125] deg")
    summary = bent.summary()
    assert [v["joint"] for v in summary["range_violations"]] == ["hip", "ankle", "knee"]
    assert summary["ok"] is False and bent.to_solution().meta["range_violations"] == summary["range_violations"]
    # just within the tolerance: the same plan holds
    Xh[20, hip] = hp.model.upperPositionLimit[hip] + np.radians(RANGE_TOL - EPS_DEG)
    Xr[30, knee] = rp.model.lowerPositionLimit[knee] - np.radians(RANGE_TOL - EPS_DEG)
    Xr[31, 0] = rp.model.upperPositionLimit[0] + np.radians(RANGE_TOL - EPS_DEG)
    within = replace(p, human=replace(p.human, X=Xh), robot=replace(p.robot, X=Xr))
    assert within.outcome.ok and within.range_violations == []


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


def test_the_thresholds_are_the_documented_ones():
    assert (UPRIGHT_DEG, STILL, RANGE_TOL_DEG) == (UPRIGHT, SPEED, RANGE_TOL)


def test_solve_exits_3_when_the_persons_hip_passes_its_range(tmp_path):
    """A real plan beyond a joint range (97 kg, 1.97 m, R = (1, 1e4, 1e4), ``combined``: one of the
    subjects of issue 33 that exited 0 before the check; both problems converge and the person stands):
    exit 3, the hip named in the reasons, and the excess the file's own trajectory shows."""
    out = tmp_path / "beyond.npz"
    run = run_cli("solve", "--mass", "97", "--height", "1.97", "--weights", "1,10000,10000", "--method", "combined",
                  "--json", "--output", str(out), timeout=300)
    assert run.returncode == 3, run.stderr
    summary = json.loads(run.stdout)
    assert summary["human"]["converged"] and summary["robot"]["converged"]
    assert any("hip passes its range" in r for r in summary["reasons"]), summary["reasons"]
    assert all("range" in r for r in summary["reasons"]), summary["reasons"]  # range is its only failure
    with np.load(out) as z:
        meta = json.loads(str(z["meta"]))
        Q = {"predicted person": z["human_q"], "person": z["executed_human_q"]}
    assert meta["ok"] is False and meta["reasons"] == summary["reasons"]
    model = human(97.0, 1.97).model  # the URDF's ranges, read independently of the plan
    excess = {k: np.degrees(np.maximum(model.lowerPositionLimit - q, 0) + np.maximum(q - model.upperPositionLimit, 0))
              for k, q in Q.items()}
    hips = [v for v in meta["range_violations"] if v["joint"] == "hip"]
    assert hips and {v["agent"] for v in meta["range_violations"]} <= set(Q)
    for v in meta["range_violations"]:
        e = excess[v["agent"]][:, JOINTS.index(v["joint"])]
        assert v["excess_deg"] == pytest.approx(e.max()) and e.max() > RANGE_TOL
        assert v["knots"] == int(np.sum(e > RANGE_TOL))
    named = {(v["agent"], v["joint"]) for v in meta["range_violations"]}
    for agent, e in excess.items():  # every joint beyond the tolerance is named, no other
        assert {(agent, JOINTS[j]) for j in np.flatnonzero(e.max(axis=0) > RANGE_TOL)} <= named
