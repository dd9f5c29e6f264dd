"""Table I (paper Section III-A) by hand: lengths L_ratio h, masses M_ratio m, CoM at CoM_ratio of the
length, inertias I (m/80)(h/1.8)^2, mass and inertia doubled for every segment but the trunk."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinsts.anthropometry import SubjectError, anthropometry

# Table I as printed in the paper: L_ratio, M_ratio, I [kg m^2], CoM_ratio (none for the foot)
PAPER_TABLE_I = {
    "foot": (0.042, 0.0145, 0.0038, None),
    "shank": (0.250, 0.0465, 0.0505, 0.532),
    "thigh": (0.240, 0.0988, 0.1502, 0.500),
    "trunk": (0.300, 0.5080, 1.3080, 0.530),
    "upper_arm": (0.183, 0.0270, 0.0213, 0.430),
    "forearm": (0.160, 0.0160, 0.0760, 0.410),
}
FOOT_LENGTH = 0.152  # foot length / h (Winter), documented in models/urdf/README.md
ANKLE_FROM_HEEL = 0.25  # of the foot length

SUBJECTS = [(60.0, 1.6), (80.0, 1.8), (100.0, 2.0), (73.5, 1.72)]


@pytest.mark.parametrize("mass, height", SUBJECTS)
def test_segments_follow_table_i(mass, height):
    anthro = anthropometry(mass, height)
    assert [s.name for s in anthro.segments] == list(PAPER_TABLE_I)
    for seg in anthro.segments:
        l_ratio, m_ratio, inertia, com_ratio = PAPER_TABLE_I[seg.name]
        pair = 1 if seg.name == "trunk" else 2
        assert seg.length == pytest.approx(l_ratio * height, rel=1e-12), seg.name
        assert seg.mass == pytest.approx(pair * m_ratio * mass, rel=1e-12), seg.name
        assert seg.inertia == pytest.approx(pair * inertia * (mass / 80.0) * (height / 1.8) ** 2, rel=1e-12)
        if com_ratio is not None:
            assert seg.com == pytest.approx(com_ratio * l_ratio * height, rel=1e-12), seg.name
    foot = anthro.segment("foot")
    assert foot.com == pytest.approx(
        (0.5 - ANKLE_FROM_HEEL) * FOOT_LENGTH * height
    )  # mid-foot, from the ankle
    assert anthro.foot_length == pytest.approx(FOOT_LENGTH * height)
    assert anthro.heel_x == pytest.approx(-ANKLE_FROM_HEEL * FOOT_LENGTH * height)
    assert anthro.toe_x - anthro.heel_x == pytest.approx(anthro.foot_length)
    assert anthro.ankle_height == pytest.approx(0.042 * height)


@pytest.mark.parametrize("mass, height", SUBJECTS)
def test_total_mass_is_what_table_i_sums_to(mass, height):
    """Table I has no head and no hands: doubled it sums to 2 (0.0145 + 0.0465 + 0.0988 + 0.027 + 0.016)
    + 0.508 = 0.9136 of the body mass."""
    assert anthropometry(mass, height).total_mass == pytest.approx(0.9136 * mass, rel=1e-12)


def test_reference_subject_inertias_are_table_i_doubled():
    anthro = anthropometry(80.0, 1.8)
    assert anthro.segment("trunk").inertia == pytest.approx(1.3080)
    assert anthro.segment("thigh").inertia == pytest.approx(2 * 0.1502)
    assert anthro.segment("forearm").inertia == pytest.approx(2 * 0.0760)


def test_inertia_override_is_scaled_like_the_others():
    anthro = anthropometry(60.0, 1.6, inertia_override={"forearm": 0.0113})
    assert anthro.segment("forearm").inertia == pytest.approx(2 * 0.0113 * (60 / 80) * (1.6 / 1.8) ** 2)
    assert anthro.segment("trunk").inertia == pytest.approx(1.3080 * (60 / 80) * (1.6 / 1.8) ** 2)
    with pytest.raises(SubjectError):
        anthropometry(80.0, 1.8, inertia_override={"head": 0.1})


def test_robot_has_mechanical_limits():
    human, robot = anthropometry(80.0, 1.8, "human"), anthropometry(80.0, 1.8, "robot")
    assert human.segments == robot.segments
    assert set(human.limits_deg) == set(robot.limits_deg) == {"ankle", "knee", "hip", "shoulder", "elbow"}
    for lo, hi in (*human.limits_deg.values(), *robot.limits_deg.values()):
        assert lo < 0.0 < hi  # the upright posture q = 0 lies inside every range
    with pytest.raises(SubjectError):
        anthropometry(80.0, 1.8, "cyborg")


@pytest.mark.parametrize(
    "mass, height",
    [(-1.0, 1.8), (0.0, 1.8), (math.nan, 1.8), (math.inf, 1.8), (80.0, 0.0), (80.0, 4.0), (80.0, math.nan)],
)
def test_bad_subjects_raise_subject_error(mass, height):
    with pytest.raises(SubjectError, match="mass|height"):
        anthropometry(mass, height)


def test_numpy_scalars_are_accepted():
    """Experiment 2 draws masses from a list with numpy: an np.int64 or np.float64 is a valid subject."""
    rng = np.random.default_rng(0)
    mass = rng.choice([60, 70, 80, 90, 100])
    anthro = anthropometry(mass, np.float64(1.7))
    assert anthro.total_mass == pytest.approx(0.9136 * float(mass))
