"""Unity → robot base conversion of the operator's hand."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from levr_log.capture.sim_quest.motion import M_UNITY_TO_ROBOT
from levr_log.export import operator
from levr_log.viz import geometry as G

quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)
vecs = st.lists(st.floats(-2, 2), min_size=3, max_size=3)


def test_axes_map_as_the_reference_says():
    A = G.T_base_vr()[0]
    # Unity z (forward) → base x, Unity x (right) → base −y, Unity y (up) → base z
    np.testing.assert_allclose(G.points_to_base(np.eye(3), A, np.zeros(3)), [[0, -1, 0], [0, 0, 1], [1, 0, 0]])
    np.testing.assert_array_equal(A, M_UNITY_TO_ROBOT)  # the stand-in Quest uses the same matrix


@given(quats, vecs, quats, st.lists(vecs, min_size=21, max_size=21))
@settings(max_examples=100)
def test_points_and_orientations_transform_consistently(q_cal, t_cal, q_wrist, local):
    R_cal = Rotation.from_quat(q_cal).as_matrix()
    A, t = G.T_base_vr(R_cal)[0], np.asarray(t_cal)
    p_w = np.array([[0.1, 1.0, 0.3]])
    q = np.asarray([q_wrist])
    local = np.asarray(local)[None] * 0.1
    lm = operator.landmarks_base(p_w, q, local, A, t)[0]
    qb = operator.q_base(q, A)[0]
    assert qb[3] >= 0 and abs(np.linalg.norm(qb) - 1) < 1e-9
    R_b = Rotation.from_quat(qb).as_matrix()
    assert np.linalg.det(R_b) > 0.999  # a proper rotation despite the handedness flip
    # world landmark in base = wrist in base + R_base · (M · local)
    expect = G.points_to_base(p_w, A, t)[0] + (R_b @ (G.M_VR_TO_BASE @ local[0].T)).T
    np.testing.assert_allclose(lm, expect, atol=1e-9)
