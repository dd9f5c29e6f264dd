"""The registry of robots (issue 16): the planar Talos is the URDF's robot moving symmetrically, its
solution file rebuilds it, and a missing package or robot is one line."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pinocchio as pin
import pytest
from helpers import run_cli

from pinsts import robots
from pinsts.dynamics import center_of_mass
from pinsts.errors import PinstsError


@pytest.fixture(scope="module")
def talos():
    return robots.build("talos")


def test_the_sagittal_joints_are_found_from_the_axes():
    model = pin.buildModelFromUrdf(robots.package_file(robots.TALOS_URDF))
    found = robots.sagittal_joints(model)
    assert "leg_left_4_joint" in found and "torso_2_joint" in found and "arm_right_4_joint" in found
    assert "leg_left_2_joint" not in found and "torso_1_joint" not in found and "arm_left_1_joint" not in found
    source = robots.talos_source()
    assert set(source["kept_joints"]) <= set(found)
    assert set(source["kept_joints"]).isdisjoint(source["locked"])


def test_planar_talos_is_the_urdf_robot_moving_symmetrically(talos, rng):
    """CoM and kinetic energy of the planar chain equal those of the whole URDF robot (floating base)
    when both sides' joints follow the planar angles; the sole stays on the ground."""
    chain = talos.chain
    free = pin.buildModelFromUrdf(robots.package_file(robots.TALOS_URDF), pin.JointModelFreeFlyer())
    data, planar = free.createData(), talos.model.createData()

    def full_q(q):
        return np.concatenate([pin.SE3ToXYZQUAT(chain.pelvis_placement(pin.SE3.Identity(), q)), chain.full_configuration(q)])

    for _ in range(3):
        q = rng.uniform(-0.4, 0.4, talos.model.nq)
        v = rng.normal(size=talos.model.nv)
        c_full = pin.centerOfMass(free, data, full_q(q))
        c, _ = center_of_mass(talos.model, planar, q)
        assert np.allclose(c, c_full[[0, 2]], atol=1e-9)
        assert abs(c_full[1]) < 2e-3  # the URDF is symmetric to 1.2 mm
        eps = 1e-6
        vf = pin.difference(free, full_q(q - eps * v), full_q(q + eps * v)) / (2 * eps)
        M = pin.crba(free, data, full_q(q))
        M = np.triu(M) + np.triu(M, 1).T
        Mp = pin.crba(talos.model, planar, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        assert v @ Mp @ v == pytest.approx(vf @ M @ vf, rel=1e-6)
        pin.framesForwardKinematics(free, data, full_q(q))
        sole = data.oMf[free.getFrameId("left_sole_link")].translation
        assert abs(sole[2]) < 1e-9
    assert pin.computeTotalMass(talos.model) + talos.model.inertias[0].mass == pytest.approx(
        pin.computeTotalMass(free) + free.inertias[0].mass
    )


def test_effort_limits_are_the_urdfs_summed_over_both_sides(talos):
    urdf = pin.buildModelFromUrdf(robots.package_file(robots.TALOS_URDF))
    limit = {urdf.names[j]: urdf.effortLimit[urdf.joints[j].idx_v] for j in range(1, urdf.njoints)}
    for k, (name, joints) in enumerate(robots.TALOS_CHAIN):
        assert talos.model.names[k + 1] == name
        assert talos.model.effortLimit[k] == pytest.approx(sum(limit[j] for j in joints))


def test_a_missing_package_or_robot_is_one_line(monkeypatch):
    with pytest.raises(PinstsError, match="unknown robot 'nao'"):
        robots.build("nao")

    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(PinstsError, match="example-robot-data package, which is not installed") as e:
        robots.robots_folder()
    assert "\n" not in str(e.value)


@pytest.fixture(scope="module")
def talos_solution(tmp_path_factory):
    """The must-show situation planned with Talos, written and read back."""
    from pinsts.plan import plan
    from pinsts.scene import Scene
    from pinsts.situation import Situation
    from pinsts.solution import load, save

    scene = Scene(base_distance=robots.REGISTRY["talos"].base_distance, assistant="talos")
    p = plan(Situation(75.0, 1.75, (10.0, 300.0, 30.0)), scene=scene)
    path = tmp_path_factory.mktemp("talos") / "talos.npz"
    save(path, p.to_solution())
    return p, load(path)


def test_the_solution_file_rebuilds_talos_and_aba_replays_its_motion(talos_solution):
    """From the file alone: rebuild the reduced Talos (package, URDF, kept joints, locked
    configuration), then step pin.aba from each stored state with the stored torques and -F' at the
    end-effector: every next state to 1e-6."""
    _, s = talos_solution
    meta = s.meta
    assert meta["assistant"]["name"] == "talos" and meta["assistant"]["package"] == "example-robot-data"
    r = robots.rebuild(meta["assistant"], s.robot_base, damping=meta["robot_damping"])
    # the robot placed in the world as the plan placed it (its base composed onto its first joint)
    model = pin.appendModel(pin.Model(), r.model, 0, r.base)
    data = model.createData()
    ee = model.getFrameId(r.model.frames[r.tip].name)
    dt = meta["dt"]
    err = []
    for t in range(s.T):  # each step from the stored state: -F' at the end-effector as J^T (-F')
        q, v = s.robot_q[t], s.robot_v[t]
        J = pin.computeFrameJacobian(model, data, q, ee, pin.LOCAL_WORLD_ALIGNED)[[0, 2]]
        tau = s.robot_tau[t] - model.damping * v + (-s.robot_force[t]) @ J
        v_next = v + dt * pin.aba(model, data, q, v, tau)
        q_next = q + dt * v_next
        err.append(max(np.max(np.abs(q_next - s.robot_q[t + 1])), np.max(np.abs(v_next - s.robot_v[t + 1]))))
    # step by step: the stored torques alone, integrated open loop over the 100 steps, amplify the
    # rounding by about 1.4 per step (the robot is stable only under its controller's feedback)
    assert max(err) < 1e-6


def test_talos_plan_holds_the_hand_and_reports_torque_beyond_its_limits(talos_solution):
    p, s = talos_solution
    assert p.robot.converged and p.human.converged
    plant = p.robot_ocp.plant
    data = plant.model.createData()
    hand, ee = plant.force_points[0][0], plant.force_points[1][0]
    gaps = []
    for x in p.robot.X:
        pin.framesForwardKinematics(plant.model, data, x[: plant.nv])
        gaps.append(np.linalg.norm(data.oMf[hand].translation - data.oMf[ee].translation))
    assert max(gaps) < 0.01
    tau = p.robot.U[:, plant.layout.robot_tau]
    beyond = np.abs(tau) > plant.model.effortLimit[plant.layout.robot_tau]
    reported = {v["joint"] for v in s.meta["effort_violations"]}
    assert reported == {robots.TALOS_CHAIN[j][0] for j in np.flatnonzero(beyond.any(axis=0))}
    if beyond.any():
        assert not p.outcome.ok
        assert sum("torque exceeds" in reason for reason in p.outcome.reasons) == len(reported)
    for v in s.meta["effort_violations"]:
        j = [n for n, _ in robots.TALOS_CHAIN].index(v["joint"])
        assert v["peak_N_m"] == pytest.approx(np.abs(tau[:, j]).max())
        assert v["excess_N_m"] == pytest.approx(v["peak_N_m"] - plant.model.effortLimit[plant.layout.robot_tau][j])


def test_pinsts_robots_lists_both(tmp_path):
    import json

    out = run_cli("robots", "--json")
    assert out.returncode == 0, out.stderr
    listed = {r["name"]: r for r in json.loads(out.stdout)["robots"]}
    assert listed["anthropometric"]["default"] and listed["talos"]["available"]
    assert listed["talos"]["joints"] == [n for n, _ in robots.TALOS_CHAIN]


@pytest.mark.parametrize(
    "extra, word", [(["--robot", "nao"], "unknown robot"), (["--robot", "talos", "--method", "warm"], "std")]
)
def test_solve_with_a_bad_robot_is_one_line_and_writes_nothing(tmp_path, extra, word):
    out = tmp_path / "out.npz"
    r = run_cli("solve", "--mass", "75", "--height", "1.75", "--weights", "10,300,30", *extra, "--output", str(out))
    assert r.returncode == 2 and word in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_robot_rollout_that_diverges_exits_3_and_writes_the_prediction(tmp_path):
    """Talos for a person disabled in every joint (R = 3000): its robot problem's first rollout is not
    finite. The plan does not hold (exit 3, one line naming the divergence), and the file is still
    written: the human prediction, no robot arrays, its meta saying why; it loads and replays."""
    from pinsts.solution import load

    out = tmp_path / "t.npz"
    run = run_cli("solve", "--mass", "80", "--height", "1.8", "--weights", "3000,3000,3000", "--robot", "talos",
               "--output", str(out))
    assert run.returncode == 3, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "the robot problem's rollout diverged" in lines[0], run.stderr
    s = load(out)
    assert not s.meta["ok"] and "diverged" in s.meta["robot_motion"]
    assert s.robot_q is None and np.all(np.isfinite(s.human_q))
    assert run_cli("replay", str(out), "--html", str(tmp_path / "t.html")).returncode == 0
