"""Every built-in embodiment against independent implementations of its kinematics, and what
`levr embodiments check` proves for it (Pinocchio vs MuJoCo, IK round trips, tracking, the sim).

References: GeoFIK's own FK for the Franka family; Universal Robots' DH table for the UR5; franky-sim's
fr3.urdf (another URDF, another parser) for the FR3; MuJoCo's URDF import for all of them.
"""

from __future__ import annotations

import math
from pathlib import Path

import geofikpy
import numpy as np
import pinocchio as pin
import pytest

from levr_log.embodiment import builtin_names, load_embodiment
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget.check import check_embodiment
from levr_log.retarget.ik import make_ik
from levr_log.retarget.ik.numeric import NumericIK
from levr_log.retarget.params import load_params

ALL = builtin_names()


def _q(robot, rng, n=30, margin=0.05):
    lo, hi = robot.arm_limits.q_min, robot.arm_limits.q_max
    return lo + (hi - lo) * (margin + (1 - 2 * margin) * rng.random((n, robot.arm_dof)))


def test_the_five_builtins_are_there():
    assert set(ALL) >= {"franka_xhand", "fr3_xhand", "panda_gripper", "ur5_allegro", "so101"}


@pytest.mark.parametrize("name", ALL)
def test_check_passes(name):
    rep = check_embodiment(load_embodiment(name), samples=30)
    assert rep.ok, "\n".join(f"{i.name}: {i.detail}" for i in rep.items if not i.ok)
    assert {i.name for i in rep.items} == {"limits", "kinematics", "reach", "ik cold", "ik tracking", "end effector", "sim"}


@pytest.mark.parametrize("name", ["franka_xhand", "fr3_xhand", "panda_gripper"])
def test_franka_family_flange_is_geofiks(name):
    r = load_embodiment(name)
    rng = np.random.default_rng(1)
    # FR3 joint ranges go beyond the FER's on j4/j6; GeoFIK's FK is plain kinematics, valid anywhere
    worst = max(float(np.abs(r.T_base_flange(q) - geofikpy.franka_fk(q.tolist(), "F")).max()) for q in _q(r, rng))
    assert worst < 1e-9


def _ur5_dh(q):
    # Universal Robots' CB-series UR5 table (spec/embodiments.md), standard DH
    d = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
    a = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
    alpha = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
    T = np.eye(4)
    for qi, di, ai, al in zip(q, d, a, alpha, strict=True):
        ct, st, ca, sa = math.cos(qi), math.sin(qi), math.cos(al), math.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, ai * ct], [st, ct * ca, -ct * sa, ai * st], [0, sa, ca, di], [0, 0, 0, 1]])
    return T


def test_ur5_flange_is_the_dh_table():
    r = load_embodiment("ur5_allegro")
    Rz_pi = np.diag([-1.0, -1.0, 1.0, 1.0])  # ROS's base_link is the DH base turned by π about z
    rng = np.random.default_rng(2)
    worst = max(float(np.abs(r.T_base_flange(q) - Rz_pi @ _ur5_dh(q)).max()) for q in _q(r, rng))
    assert worst < 1e-9


def test_fr3_matches_franky_sims_urdf():
    import franky_sim

    model = pin.buildModelFromUrdf(str(Path(franky_sim.__file__).parent / "assets" / "fr3.urdf"))
    data = model.createData()
    f8, f0 = model.getFrameId("fr3_link8"), model.getFrameId("fr3_link0")
    r = load_embodiment("fr3_xhand")
    rng = np.random.default_rng(3)
    names = [model.names[i] for i in range(1, model.njoints)]
    worst = 0.0
    for q in _q(r, rng):
        qf = pin.neutral(model)
        for k in range(7):
            qf[model.joints[model.getJointId(names[k])].idx_q] = q[k]
        pin.framesForwardKinematics(model, data, qf)
        T = np.linalg.inv(data.oMf[f0].homogeneous) @ data.oMf[f8].homogeneous
        worst = max(worst, float(np.abs(r.T_base_flange(q) - T).max()))
    assert worst < 1e-9
    lim = r.arm_limits  # and its limits are the FR3's, not the FER's
    assert lim.q_max[3] == pytest.approx(-0.1169, abs=1e-4) and lim.q_max[5] == pytest.approx(4.6216, abs=1e-4)


@pytest.mark.parametrize("name", ["ur5_allegro", "so101", "franka_xhand"])
def test_numeric_ik_reaches_random_reachable_poses(name):
    r = load_embodiment(name)
    ik = NumericIK(r, load_params(r.spec.params).arm)  # the numeric plugin on every arm, the Franka too
    rng = np.random.default_rng(4)
    worst_p = worst_r = 0.0
    for q in _q(r, rng, 40, 0.15):
        T = r.T_base_tool(q)
        s = ik.solve(T, r.home_arm, True)
        assert s.q is not None and s.hold == pb.HOLD_NONE
        assert np.all(s.q >= r.arm_limits.q_min) and np.all(s.q <= r.arm_limits.q_max)
        T2 = r.T_base_tool(s.q)
        worst_p = max(worst_p, float(np.linalg.norm(T2[:3, 3] - T[:3, 3])))
        worst_r = max(worst_r, math.degrees(float(np.linalg.norm(pin.log3(T[:3, :3] @ T2[:3, :3].T)))))
    assert worst_p <= 1e-3 and worst_r <= 0.5, (worst_p, worst_r)


@pytest.mark.parametrize("name", ["ur5_allegro", "so101"])
def test_numeric_ik_tracks_a_smooth_path_smoothly_and_holds_the_unreachable(name):
    r = load_embodiment(name)
    ik = make_ik(r, load_params(r.spec.params).arm)
    T0 = r.T_base_tool(r.home_arm)
    q = np.asarray(r.home_arm, float)
    steps = []
    for k in range(200):  # a 6 cm circle around home in the base's xy plane, 1 mm steps
        a = 2 * math.pi * k / 200
        T = T0.copy()
        T[:2, 3] += 0.03 * np.array([math.cos(a), math.sin(a)])
        s = ik.solve(T, q, k == 0)
        assert s.q is not None, f"frame {k} held"
        steps.append(float(np.abs(s.q - q).max()))
        q = s.q
    assert max(steps[1:]) < 0.05  # no jumps: ≤ 0.05 rad per 1 mm of tool motion
    far = T0.copy()
    far[:3, 3] = [5.0, 0.0, 0.5]  # metres beyond any of these arms' reach
    s = ik.solve(far, q, False)
    assert s.q is None and s.hold == pb.HOLD_NO_IK_SOLUTION


def test_a_five_joint_arm_puts_the_tool_where_asked_and_reports_the_orientation_it_cannot_follow():
    r = load_embodiment("so101")
    ik = make_ik(r, load_params(r.spec.params).arm)
    T = r.T_base_tool(r.home_arm)
    T[:3, :3] = T[:3, :3] @ pin.exp3(np.array([0.0, 0.0, 0.0]))
    T_bad = T.copy()
    T_bad[:3, :3] = pin.exp3(np.array([0.0, 0.0, 0.6])) @ T[:3, :3]  # a yaw about the base's z a 5-DOF wrist cannot add
    T_bad[:3, 3] += [0.02, 0.03, 0.0]
    s = ik.solve(T_bad, r.home_arm, True)
    assert s.q is not None
    assert np.linalg.norm(r.T_base_tool(s.q)[:3, 3] - T_bad[:3, 3]) <= 1e-3  # position first
    assert s.orientation_error_rad > math.radians(1)  # reported, not hidden


def test_mimic_followers_are_not_actions_and_follow_in_the_sim():
    import mujoco

    from levr_log.embodiment.sim import scene_xml

    r = load_embodiment("panda_gripper")
    assert r.ee_joints == ("panda_finger_joint1",)  # finger 2 mimics finger 1 in the URDF
    assert "panda_finger_joint2" not in r.joint_names
    model = mujoco.MjModel.from_xml_string(scene_xml(r))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.ctrl[model.actuator("panda_finger_joint1").id] = 0.01
    for _ in range(1500):
        mujoco.mj_step(model, data)
    q1 = data.qpos[model.jnt_qposadr[model.joint("panda_finger_joint1").id]]
    q2 = data.qpos[model.jnt_qposadr[model.joint("panda_finger_joint2").id]]
    assert q1 == pytest.approx(0.01, abs=2e-3) and q2 == pytest.approx(q1, abs=1e-3)
