"""Hand branch on synthetic hands of known geometry: pinches, fingertip directions, limits, mirror."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from levr_log.capture.sim_quest import hand as H
from levr_log.embodiment import load_embodiment
from levr_log.log.pb import levr_pb2 as pb
from levr_log.models import paths, xhand
from levr_log.retarget.ee.hand import hand
from levr_log.retarget.ee.hand.hand import HandBranch
from levr_log.retarget.params import HandParams

POSES = {
    "open": H.OPEN,
    "relaxed": H.RELAXED,
    "fist": H.fist_pose(),
    **{f"pinch_{f}": H.pinch_pose(f) for f in H.FINGERS},
}


@pytest.fixture(scope="module")
def model():
    """The embodiment the hand branch retargets onto (the XHand of franka_xhand)."""
    return load_embodiment("franka_xhand")


def _settle(branch: HandBranch, landmarks: np.ndarray, pinky_shifted: bool = False, frames: int = 15):
    out = None
    for _ in range(frames):  # a held pose: the EMA and the warm start converge
        out = branch.step(landmarks, pinky_shifted)
    return out


def _vectors(branch: HandBranch, landmarks: np.ndarray):
    p = branch.p
    P = hand.preprocess(landmarks, side="right", scale=p.scale, wrist_frame=p.wrist_frame, pinky=None)
    v_human = hand.human_vectors(P, branch.human_origin, branch.human_task)
    v_robot = branch.solver.objective.robot_vectors(branch._q_filt)
    return v_human, v_robot


@pytest.mark.parametrize("name", list(POSES))
def test_fingertip_directions_follow_the_human_hand(model, name):
    b = HandBranch(HandParams(), "right", model)
    out = _settle(b, H.landmarks(POSES[name]))
    assert out.hold == pb.HOLD_NONE
    v_h, v_r = _vectors(b, H.landmarks(POSES[name]))
    # wrist → fingertip directions (vectors 10..14) agree to within ~13°
    cos = np.einsum("ij,ij->i", v_h[10:], v_r[10:]) / np.linalg.norm(v_h[10:], axis=1) / np.linalg.norm(v_r[10:], axis=1)
    assert cos.min() > 0.97, cos
    q = out.q
    assert np.all(q >= xhand.Q_MIN_RAD) and np.all(q <= xhand.Q_MAX_RAD)


@pytest.mark.parametrize("finger", H.FINGERS)
def test_pinches_close_the_right_pair(model, finger):
    b = HandBranch(HandParams(), "right", model)
    lm = H.landmarks(POSES[f"pinch_{finger}"])
    out = _settle(b, lm)
    k = H.FINGERS.index(finger)
    v_h, v_r = _vectors(b, lm)
    d_human = np.linalg.norm(v_h[:4], axis=1)
    d_robot = np.linalg.norm(v_r[:4], axis=1)
    assert d_human[k] < 0.03  # the synthetic thumb pad touches the fingertip pad (12–15 mm apart)
    assert out.projected_pairs >= 1 and b.solver.references.projected[k]
    # the robot closes the pinch much tighter than the landmark distance (η1 = 0.1 mm target);
    # the XHand thumb barely reaches the little finger, so that pair gets the loosest bound
    assert d_robot[k] < (0.003 if finger != "little" else 0.013)
    assert d_robot[k] < 0.8 * d_human[k]
    others = [j for j in range(4) if j != k]
    assert np.all(d_robot[others] > 0.03)  # and no other finger is pinched
    assert abs(out.pinch_error_mm[k]) == pytest.approx((d_robot[k] - b.p.eta1_m) * 1e3, abs=1e-6)


def test_open_hand_keeps_the_human_thumb_finger_distances(model):
    b = HandBranch(HandParams(), "right", model)
    out = _settle(b, H.landmarks(H.OPEN))
    v_h, v_r = _vectors(b, H.landmarks(H.OPEN))
    assert out.projected_pairs == 0
    assert np.abs(np.linalg.norm(v_r[:4], axis=1) - np.linalg.norm(v_h[:4], axis=1)).max() < 0.025


def test_fist_flexes_every_finger_and_open_extends_them(model):
    names = list(xhand.JOINT_NAMES)
    flex = [names.index(xhand.PREFIX + n) for n in ("index_joint1", "mid_joint1", "ring_joint1", "pinky_joint1")]
    fist = _settle(HandBranch(HandParams(), "right", model), H.landmarks(H.fist_pose())).q
    opened = _settle(HandBranch(HandParams(), "right", model), H.landmarks(H.OPEN)).q
    assert np.all(fist[flex] > 1.2)
    assert np.all(opened[flex] < 0.2)


def test_outputs_are_mapped_by_joint_name(model):
    b = HandBranch(HandParams(filter_alpha=1.0), "right", model)
    out = b.step(H.landmarks(H.pinch_pose("middle")), False)
    solver_q = b.solver.q_prev  # pinocchio (alphabetical) order
    assert b.model.joint_names != xhand.JOINT_NAMES
    assert model.ee_joints == xhand.JOINT_NAMES
    for i, name in enumerate(xhand.JOINT_NAMES):
        assert out.q[i] == solver_q[b.model.joint_names.index(name)]


def test_joint_limits_come_from_the_authored_urdf(model):
    urdf = pin.buildModelFromUrdf(str(paths.model_path("xhand_right.urdf")))
    kin = HandBranch(HandParams(), "right", model).model
    for name in xhand.JOINT_NAMES:
        j = urdf.joints[urdf.getJointId(name)]
        k = kin.joint_names.index(name)
        assert kin.lower[k] == urdf.lowerPositionLimit[j.idx_q]
        assert kin.upper[k] == urdf.upperPositionLimit[j.idx_q]


def test_one_ema_filter_with_alpha(model):
    b = HandBranch(HandParams(filter_alpha=0.6), "right", model)
    first = b.step(H.landmarks(H.OPEN), False)
    assert np.allclose(first.q, first.q_raw)  # the filter starts at the first solution
    second = b.step(H.landmarks(H.fist_pose()), False)
    assert np.allclose(second.q, 0.6 * second.q_raw + 0.4 * first.q)


@pytest.mark.parametrize("name", ["open", "fist", "pinch_index", "pinch_ring"])
def test_a_left_hand_is_retargeted_as_the_mirror_of_the_right(model, name):
    right = _settle(HandBranch(HandParams(), "right", model), H.landmarks(POSES[name], side="right"))
    left = _settle(HandBranch(HandParams(), "left", model), H.landmarks(POSES[name], side="left"))
    assert np.allclose(left.q, right.q, atol=1e-6)


def test_pinky_compensation_honours_the_shifted_flag(model):
    shifted = H.landmarks(H.OPEN, pinky_shifted=True)
    pinky = [list(xhand.JOINT_NAMES).index(xhand.PREFIX + n) for n in ("pinky_joint1", "pinky_joint2")]
    off = _settle(HandBranch(HandParams(pinky_compensation="off"), "right", model), shifted, True).q
    auto = _settle(HandBranch(HandParams(pinky_compensation="auto"), "right", model), shifted, True).q
    # the shifted little finger is a joint short; stretched, the robot's (longer) pinky stays open
    assert auto[pinky].sum() < 0.5 * off[pinky].sum()
    # unshifted frames are left alone under "auto", and "on" applies it regardless of the flag
    true = H.landmarks(H.OPEN)
    p = HandParams()
    rng = ((0.03, 0.10), (1.2, 2.2))
    assert HandBranch(p, "right", model)._pinky_for(False) is None
    assert HandBranch(HandParams(pinky_compensation="on"), "right", model)._pinky_for(False) == rng
    stretched = hand.compensate_pinky(hand.unity_to_right_handed(true), *rng)
    assert np.allclose(stretched[:18], hand.unity_to_right_handed(true)[:18])
    assert np.linalg.norm(stretched[20] - stretched[17]) > np.linalg.norm(true[20] - true[17])


def test_invalid_and_missing_landmarks_hold_the_last_targets():
    from levr_log.retarget.params import RetargetParams
    from levr_log.retarget.pipeline import RetargetPipeline

    pipe = RetargetPipeline(RetargetParams(version=1, name="t"))
    msg = pb.HandTracking(side=pb.RIGHT, has_wrist=True, wrist=pb.UnityPose(x=0.1, y=1.0, z=0.3, qw=1.0))
    msg.landmarks.extend(H.landmarks(H.OPEN).ravel().tolist())
    good = pipe.step("/vr/right_hand", msg, 0)[1][1]
    bad = pb.HandTracking()
    bad.CopyFrom(msg)
    bad.landmarks[5] = float("nan")
    held = pipe.step("/vr/right_hand", bad, 1)[1][1]
    assert held.hold == pb.HOLD_INVALID_INPUT and list(held.position) == list(good.position)
    del bad.landmarks[:]
    lost = pipe.step("/vr/right_hand", bad, 2)[1][1]
    assert lost.hold == pb.HOLD_TRACKING_LOST and list(lost.position) == list(good.position)
    # before any frame was solved a hold repeats the XHand home pose, never zeros
    fresh = RetargetPipeline(RetargetParams(version=1, name="t")).step("/vr/right_hand", bad, 0)[1][1]
    assert np.allclose(fresh.position, xhand.Q_HOME_RAD) and any(v != 0 for v in fresh.position)


@settings(max_examples=50, deadline=None)
@given(curl=st.lists(st.floats(0, 1), min_size=4, max_size=4), spread=st.floats(0, 1),
       thumb=st.lists(st.floats(-0.3, 1.2), min_size=4, max_size=4))
def test_wrist_frame_is_a_rotation_close_to_the_app_axes(curl, spread, thumb):
    pts = hand.unity_to_right_handed(H.landmarks(H.HandPose(tuple(curl), spread, tuple(thumb))))
    R = hand.wrist_frame_svd(pts)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    svd = hand.to_mano(pts, "right", "svd")
    local = hand.to_mano(pts, "right", "local")
    # both frames put the fingers along +z and the thumb towards +y
    assert svd[9, 2] > 0.08 and local[9, 2] > 0.08
    assert svd[2, 1] > 0 and local[2, 1] > 0
    # points 0/5/9 define the frame, so they agree with the app's axes to within ~8°
    c = svd[9] @ local[9] / np.linalg.norm(svd[9]) / np.linalg.norm(local[9])
    assert c > np.cos(np.radians(8))


def _reference_svd_frame(p: np.ndarray) -> np.ndarray:
    """The reference's wrist frame: the plane normal from an SVD of the centred points 0/5/9."""
    pts = p[[0, 5, 9]]
    x = pts[0] - pts[2]
    n = np.linalg.svd(pts - pts.mean(axis=0))[2][2]
    x = x - (x @ n) * n
    x /= np.linalg.norm(x)
    z = np.cross(x, n)
    if z @ (pts[1] - pts[2]) < 0:
        n, z = -n, -z
    return np.stack([x, n, z], axis=1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-0.1, 0.1), min_size=63, max_size=63))
def test_cross_product_wrist_frame_equals_the_reference_svd(values):
    p = np.array(values).reshape(21, 3)
    a, b = p[5] - p[0], p[9] - p[0]
    # skip degenerate triangles (coincident or collinear points have no plane)
    if np.linalg.norm(np.cross(a, b)) < 1e-4 * max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12) or \
            np.linalg.norm(b) < 1e-3 or np.linalg.norm(a) < 1e-3:
        return
    assert np.allclose(hand.wrist_frame_svd(p), _reference_svd_frame(p), atol=1e-8)


def test_an_optimizer_failure_holds_the_last_targets(model, monkeypatch):
    b = HandBranch(HandParams(), "right", model)
    good = b.step(H.landmarks(H.OPEN), False)
    nan = float("nan")
    monkeypatch.setattr(b.solver.objective, "gauss_newton",
                        lambda q: (nan, np.full(b.model.nq, nan), np.full((b.model.nq, b.model.nq), nan)))
    out = b.step(H.landmarks(H.fist_pose()), False)
    assert out.hold == pb.HOLD_OPTIMIZER_FAILED
    assert np.array_equal(out.q, good.q) and np.array_equal(out.q_raw, good.q_raw)
    monkeypatch.undo()
    assert b.step(H.landmarks(H.fist_pose()), False).hold == pb.HOLD_NONE  # and it recovers
