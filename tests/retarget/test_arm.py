"""Arm IK plugin geofik (GeoFIK + q7 search) on franka_xhand: reaches poses, respects limits, tracks
smoothly, holds on failure."""

from __future__ import annotations

import math

import geofikpy
import numpy as np
import pinocchio as pin
import pytest

from levr_log.embodiment import load_embodiment
from levr_log.log.pb import levr_pb2 as pb
from levr_log.models import franka, paths, xhand
from levr_log.retarget.frames import rotation_angle
from levr_log.retarget.ik.geofik.geofik import GeofikIK, _Target
from levr_log.retarget.params import ArmParams, RetargetParams
from levr_log.retarget.pipeline import RetargetPipeline

HOME = np.asarray(franka.Q_HOME_RAD)
ROBOT = load_embodiment("franka_xhand")
Q_MIN, Q_MAX = ROBOT.arm_limits.q_min, ROBOT.arm_limits.q_max


@pytest.fixture(scope="module")
def ik() -> GeofikIK:
    return GeofikIK(ROBOT, ArmParams())


@pytest.fixture(scope="module")
def composite():
    """Pinocchio on the authored arm+hand URDF: an FK independent of GeoFIK."""
    model = pin.buildModelFromUrdf(str(paths.model_path("franka_xhand.urdf")))
    return model, model.createData(), model.getFrameId(xhand.BASE_LINK)


def _fk_hand_base(composite, q_arm: np.ndarray) -> np.ndarray:
    model, data, fid = composite
    q = pin.neutral(model)
    for name, v in zip(franka.JOINT_NAMES, q_arm, strict=True):
        q[model.joints[model.getJointId(name)].idx_q] = v
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[fid].homogeneous


def test_tool_frame_is_the_xhand_base_of_the_composite_model(ik, composite):
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = Q_MIN + (Q_MAX - Q_MIN) * rng.random(7)
        assert np.allclose(ik.fk_tool(q), _fk_hand_base(composite, q), atol=1e-9)
    # and GeoFIK's E is reached through the explicit conversion T_O,E = T_O,tool · T_tool,E
    q = HOME
    assert np.allclose(ik.fk_tool(q) @ ik.T_tool_E, geofikpy.franka_fk(q.tolist(), "E"), atol=1e-12)


def test_random_reachable_poses_are_reached_within_limits(ik, composite):
    rng = np.random.default_rng(0)
    for _ in range(300):
        q_true = Q_MIN + (Q_MAX - Q_MIN) * rng.random(7)
        T = ik.fk_tool(q_true)
        s = ik.solve(T, HOME, cold=True)  # cold start: grid, then refine
        assert s.hold == pb.HOLD_NONE, f"no solution for a pose reached by {q_true.round(4).tolist()}"
        assert np.all(s.q >= Q_MIN) and np.all(s.q <= Q_MAX)
        T_got = _fk_hand_base(composite, s.q)
        assert np.linalg.norm(T_got[:3, 3] - T[:3, 3]) <= 1e-3
        assert math.degrees(rotation_angle(T_got[:3, :3], T[:3, :3])) <= 0.5
        assert s.position_error_m <= 1e-3 and math.degrees(s.orientation_error_rad) <= 0.5


def test_candidates_missing_the_pose_are_discarded(ik):
    # At q7 = -0.9512 GeoFIK returns four "valid" solutions of this pose that all miss it by 1.3 mm
    # (a singular branch, q5 = pi/2); the search must never pick them.
    q_true = np.array([-1.310454, 0.71447, 2.571652, -2.691095, 2.113744, 0.20668, -0.690887])
    T = ik.fk_tool(q_true)
    T_E = T @ ik.T_tool_E
    sols, n = geofikpy.franka_ik_q7(T_E[:3, 3].tolist(), T_E[:3, :3].ravel().tolist(), -0.9511613588199204)
    raw = [np.linalg.norm(geofikpy.franka_fk(list(x), "E")[:3, 3] - T_E[:3, 3]) for x in sols[:n]
           if not np.isnan(x).any()]
    assert raw and min(raw) > 1e-3
    s = ik.solve(T, HOME, cold=True)
    assert s.hold == pb.HOLD_NONE and s.position_error_m < 1e-6


def test_reach_precheck_agrees_with_geofik_and_keeps_stdout_clean(ik, capfd):
    rng = np.random.default_rng(1)
    for _ in range(300):
        q = Q_MIN + (Q_MAX - Q_MIN) * rng.random(7)
        T_E = geofikpy.franka_fk(q.tolist(), "E")
        T_E[:3, 3] += rng.normal(0.0, 0.3, 3)
        t = _Target(T_E, T_E @ np.linalg.inv(franka.T_flange_E()))
        q7 = float(rng.uniform(Q_MIN[6], Q_MAX[6]))
        if t.reachable(q7):
            continue
        _, n = geofikpy.franka_ik_q7(t.r, t.ROE, q7)  # prints to stdout: that is what we avoid
        assert n == 0
    capfd.readouterr()
    far = np.eye(4)
    far[:3, 3] = (2.0, 0.0, 0.5)
    assert ik.solve(far, HOME, cold=True).hold == pb.HOLD_NO_IK_SOLUTION
    assert "unable to assembly" not in capfd.readouterr().out


# -- through the pipeline: trajectories, holds ---------------------------------------------------------

def _frame(p_unity, q_unity=(0.0, 0.0, 0.0, 1.0)) -> pb.HandTracking:
    w = pb.UnityPose(x=p_unity[0], y=p_unity[1], z=p_unity[2], qx=q_unity[0], qy=q_unity[1], qz=q_unity[2],
                     qw=q_unity[3])
    return pb.HandTracking(side=pb.RIGHT, dialect=pb.HTS_V1, has_wrist=True, wrist=w)


def _run(frames, params=None, rate_hz=30.0):
    pipe = RetargetPipeline(params or RetargetParams(version=1, name="t"))
    out = []
    for i, f in enumerate(frames):
        res = pipe.step("/vr/right_hand", f, int(i * 1e9 / rate_hz))
        out.append(res[0][1])
    return out


def _quat_about(axis, angle_rad):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return (*(math.sin(angle_rad / 2) * axis), math.cos(angle_rad / 2))


def test_smooth_30hz_wrist_trajectory_gives_a_smooth_joint_trajectory():
    # 20 s of a figure-eight with 25 cm / 15 cm / 10 cm amplitudes and ±35°/±25° wrist rotations.
    frames = []
    for i in range(600):
        t = i / 30.0
        p = np.array([0.15, 1.0, 0.3]) + [0.15 * math.sin(0.5 * t), 0.10 * math.sin(0.35 * t),
                                          0.12 * math.sin(t)]
        q = _quat_about([0.3 * math.sin(0.4 * t), 1.0, 0.5 * math.cos(0.3 * t)], math.radians(35) * math.sin(0.45 * t))
        frames.append(_frame(p, q))
    out = _run(frames)
    q = np.array([m.position for m in out])
    assert all(m.hold == pb.HOLD_NONE for m in out)
    assert {m.branch for m in out} == {out[0].branch}, "the solution branch changed on smooth motion"
    assert sum(m.grid_search for m in out) == 1  # only the first frame
    assert np.all(q >= Q_MIN) and np.all(q <= Q_MAX)
    steps = np.abs(np.diff(q, axis=0))
    assert steps.max() < 0.05  # rad per 33 ms frame: no jumps
    # second differences stay small too: the trajectory is smooth, not just continuous
    assert np.abs(np.diff(q, n=2, axis=0)).max() < 0.01
    assert max(m.position_error_mm for m in out) < 1e-3


def test_unreachable_targets_hold_the_last_target_and_are_counted():
    home = np.array([0.15, 1.0, 0.3])
    frames = [_frame(home + [0, 0, 0.02 * i]) for i in range(5)]  # reach forward a little
    frames += [_frame(home + [0, 0, 1.5])] * 4  # 1.5 m forward: clamped to 0.75 m, still out of reach
    frames += [_frame(home + [0, 0, 0.08])] * 3  # back in reach
    out = _run(frames)
    holds = [m.hold for m in out]
    assert holds[:5] == [pb.HOLD_NONE] * 5
    assert holds[5:9] == [pb.HOLD_NO_IK_SOLUTION] * 4
    assert holds[9:] == [pb.HOLD_NONE] * 3
    assert all(out[k].clamped for k in range(5, 9))
    for k in range(5, 9):  # fail closed: the previous target, never zeros
        assert list(out[k].position) == list(out[4].position)
        assert any(abs(v) > 0.1 for v in out[k].position)
    assert out[9].grid_search  # after a failure the whole q7 range is searched again
