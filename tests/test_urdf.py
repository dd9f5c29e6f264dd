"""The generated URDFs round-trip: yourdfpy validates them, Pinocchio loads five revolute joints about y
with the tip frame at the forearm's distal end, and the model's inertias are the anthropometry's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from pinsts.anthropometry import JOINTS, MOVING_SEGMENTS, anthropometry
from pinsts.reference_models import REFERENCE_MODELS, reference_urdf
from pinsts.urdf import write_urdf

MODELS_DIR = Path(__file__).resolve().parents[1] / "models" / "urdf"
CASES = [("human", 60.0, 1.6), ("human", 73.5, 1.72), ("human", 100.0, 2.0), ("robot", 80.0, 1.8)]
TIP = {"human": "hand", "robot": "end_effector"}


@pytest.fixture(params=CASES, ids=[f"{a}-{m:g}kg-{h:g}m" for a, m, h in CASES])
def written(request, tmp_path):
    agent, mass, height = request.param
    path = write_urdf(tmp_path / f"{agent}.urdf", agent, mass, height)
    return agent, anthropometry(mass, height, agent), path


def test_yourdfpy_loads_and_validates_the_written_file(written):
    agent, _, path = written
    urdf = yourdfpy.URDF.load(path, build_scene_graph=False, load_meshes=False)
    assert urdf.validate(), urdf.errors
    assert [j.name for j in urdf.robot.joints if j.type == "revolute"] == list(JOINTS)
    assert TIP[agent] in urdf.link_map


def test_pinocchio_loads_five_revolute_joints_about_y(written):
    _, anthro, path = written
    model = pin.buildModelFromUrdf(str(path))
    assert (model.nq, model.nv, model.njoints) == (5, 5, 6)
    assert [model.names[j] for j in range(1, 6)] == list(JOINTS)
    assert [model.joints[j].shortname() for j in range(1, 6)] == ["JointModelRY"] * 5
    assert [model.parents[j] for j in range(1, 6)] == [0, 1, 2, 3, 4]  # a chain, foot at the root
    lo, hi = zip(*(anthro.limits_deg[j] for j in JOINTS))
    np.testing.assert_allclose(model.lowerPositionLimit, np.radians(lo))
    np.testing.assert_allclose(model.upperPositionLimit, np.radians(hi))


def test_tip_frame_is_at_the_distal_end_of_the_forearm(written):
    agent, anthro, path = written
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    assert model.existFrame(TIP[agent])
    frame = model.frames[model.getFrameId(TIP[agent])]
    assert model.names[frame.parentJoint] == "elbow"
    np.testing.assert_allclose(frame.placement.translation, [0.0, 0.0, anthro.segment("forearm").length])
    pin.framesForwardKinematics(model, data, np.zeros(5))
    upright = sum(s.length for s in anthro.segments)  # ankle height + every moving segment
    np.testing.assert_allclose(data.oMf[model.getFrameId(TIP[agent])].translation, [0.0, 0.0, upright])
    for j, seg in zip(range(2, 6), MOVING_SEGMENTS):  # each joint at its proximal segment's length
        np.testing.assert_allclose(
            model.jointPlacements[j].translation, [0.0, 0.0, anthro.segment(seg).length]
        )
    np.testing.assert_allclose(model.jointPlacements[1].translation, [0.0, 0.0, anthro.ankle_height])


def test_model_inertias_equal_the_anthropometry(written):
    _, anthro, path = written
    model = pin.buildModelFromUrdf(str(path))
    for j, name in zip(range(1, 6), MOVING_SEGMENTS):
        seg, body = anthro.segment(name), model.inertias[j]
        assert body.mass == pytest.approx(seg.mass, rel=1e-12), name
        np.testing.assert_allclose(body.lever, [0.0, 0.0, seg.com], atol=1e-15, err_msg=name)
        assert body.inertia[1, 1] == pytest.approx(seg.inertia, rel=1e-12), name  # about the CoM, axis y
    foot = anthro.segment("foot")  # the root link, fixed to the universe
    assert model.inertias[0].mass == pytest.approx(foot.mass, rel=1e-12)
    assert model.inertias[0].inertia[1, 1] == pytest.approx(foot.inertia, rel=1e-12)
    total = model.inertias[0].mass + pin.computeTotalMass(model)
    assert total == pytest.approx(0.9136 * anthro.mass, rel=1e-12)


def test_inertias_are_physically_valid(written):
    _, _, path = written
    model = pin.buildModelFromUrdf(str(path))
    for j in range(model.njoints):
        body = model.inertias[j]
        assert body.mass > 0.0
        inertia = body.inertia
        np.testing.assert_allclose(inertia, inertia.T)
        a, b, c = np.linalg.eigvalsh(inertia)
        assert a > 0.0
        assert a + b >= c and b + c >= a and a + c >= b  # triangle inequality of principal moments


@pytest.mark.parametrize("name", sorted(REFERENCE_MODELS))
def test_committed_reference_models_are_up_to_date(name):
    path = MODELS_DIR / name
    assert path.exists(), f"{path} is missing: run `make urdf`"
    assert path.read_text() == reference_urdf(name), (
        f"{path} differs from what the generator produces now: run `make urdf` and commit models/urdf/"
    )


def test_every_joint_has_the_damping_the_dynamics_use():
    """The plants read the damping from the model (the URDF): a task's damping is the file's."""
    from pinsts.models import coupled_plant, human, robot
    from pinsts.scene import Scene
    from pinsts.tasks.human import HumanTask, Situation, human_problem

    scene = Scene(human_damping=2.0, arm_damping=0.5, robot_damping=1.5)
    ocp = human_problem(Situation(80.0, 1.8, (1.0, 1.0, 1.0)), HumanTask(), scene)
    assert ocp.plant.damping.tolist() == [2.0, 2.0, 2.0, 0.5, 0.5]
    h = human(80.0, 1.8, damping=scene.human_joint_damping)
    r = robot(damping=scene.robot_damping)
    xml = h.urdf
    assert xml.count('<dynamics damping="2.0"') == 3 and xml.count('<dynamics damping="0.5"') == 2
    assert pin.buildModelFromXML(xml).damping.tolist() == ocp.plant.damping.tolist()
    assert coupled_plant(h, r, 0.02).damping.tolist() == [2.0, 2.0, 2.0, 0.5, 0.5] + [1.5] * 5
    with pytest.raises(ValueError, match="differs from the task"):  # an agent of another damping
        human_problem(Situation(80.0, 1.8, (1.0, 1.0, 1.0)), HumanTask(), agent=h)


def test_the_demo_plan_respects_the_robot_effort_limits():
    """`make demo`'s plan (75 kg, 1.75 m, R = 10, 300, 30, combined) within the robot URDF's limits."""
    from pinsts.library import default_library, load_library
    from pinsts.models import robot
    from pinsts.plan import plan
    from pinsts.tasks.human import Situation

    situation = Situation(75.0, 1.75, (10.0, 300.0, 30.0))
    p = plan(situation, "combined", load_library(default_library(situation)).predictor())
    peak, limit = np.abs(p.robot_torques()[1]).max(axis=0), robot().model.effortLimit
    assert np.all(peak <= limit), (peak, limit)
    assert np.array_equal(p.robot_ocp.plant.model.effortLimit[5:], limit)


def test_the_robot_ratings_cover_the_plans_they_are_set_from():
    """The paper's robot's effort limits are the envelope of the plans of ``benchmarks/robot_effort.py``
    (docs/design.md, Robot effort limits): every one of those plans, solved on today's problem, stays
    within the URDF's limits. A change of the problems that asks the robot more fails here until the
    ratings are made again (they were once left at an earlier problem's envelope, 30% short)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from robot_effort import peaks, rating_plans

    from pinsts.engine import executor
    from pinsts.models import robot

    limit = robot().model.effortLimit
    with executor(2) as pool:
        rows = list(pool.map(peaks, rating_plans(10)))
    assert len(rows) == 71
    P = np.array([row[2] for row in rows])
    worst = np.argmax(P / limit, axis=0)
    assert np.all(P <= limit), [(j, P[k, j], limit[j], rows[k][0], rows[k][1]) for j, k in enumerate(worst)]
