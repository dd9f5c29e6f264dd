import numpy as np

from pinsts.models import human


def test_human_model_loads_five_revolute_joints():
    h = human(80.0, 1.8)
    assert h.model.nq == 5 and h.model.nv == 5
    assert [h.model.names[j] for j in range(1, 6)] == ["ankle", "knee", "hip", "shoulder", "elbow"]
    assert np.isclose(h.anthro.total_mass, 0.9136 * 80.0)
