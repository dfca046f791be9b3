"""Live on every built-in: stand-in Quest → teleop → `serve-robot --embodiment` sim, recording on.

For each robot the server says which one it runs (HELLO), teleop retargets for it without being
told, the recording re-retargets offline to exactly the commands sent, and the server's logged
1 kHz setpoints keep that robot's Ruckig limits."""

from __future__ import annotations

import numpy as np
import pytest

from levr_log.capture.sim_quest import hand as H
from levr_log.capture.sim_quest.motion import Keyframe, Motion
from levr_log.embodiment import builtin_names, load_embodiment
from levr_log.embodiment.session import session_embodiment
from levr_log.errors import UserError
from levr_log.live.run import embodiment_for
from levr_log.log import SessionReader, topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import load_params, retarget_session
from levr_log.robot import build_server
from levr_log.robot import protocol as P
from levr_log.robot.client import RobotClient
from tests.live.helpers import assert_accounted, read, run_live
from tests.live.test_teleop import assert_commands_are_outputs

DT = 1e-3


def reach_and_pinch() -> Motion:
    """2 s: reach forward and down with the hand opening, pinch (thumb to index), lift to the side."""
    k = [Keyframe(0.0, (0.0, 0.0, 0.0), 0.0, H.RELAXED), Keyframe(0.8, (0.06, 0.0, -0.05), 0.0, H.OPEN),
         Keyframe(1.3, (0.06, 0.0, -0.05), 0.0, H.pinch_pose("index")),
         Keyframe(2.0, (0.03, -0.05, 0.0), -15.0, H.pinch_pose("index"))]
    return Motion(k)


def derivatives(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.diff(q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    return v, a, np.diff(a, axis=0) / DT


def setpoints(path, topic) -> np.ndarray:
    with SessionReader([path]) as r:
        msgs = [m.msg for m in r.messages([topic])]
    assert np.all(np.diff([m.tick for m in msgs]) == 1), "a 1 kHz setpoint is missing from the log"
    return np.array([list(m.position) for m in msgs])


def assert_within(q_sp: np.ndarray, limits) -> None:
    v, a, j = derivatives(q_sp)
    assert (q_sp >= limits.q_min - 1e-9).all() and (q_sp <= limits.q_max + 1e-9).all()
    assert (np.abs(v) <= limits.v_max * (1 + 1e-6)).all()
    assert (np.abs(a) <= limits.a_max * (1 + 1e-6)).all()
    assert (np.abs(j) <= limits.j_max * (1 + 1e-4)).all()


@pytest.mark.slow
@pytest.mark.parametrize("name", builtin_names())
def test_teleop_any_builtin_live_and_offline_agree(tmp_path, name):
    robot = load_embodiment(name)
    log = tmp_path / "robot.mcap"
    server = build_server("sim", port=0, embodiment=name, log_path=str(log)).start()
    try:
        info = server.info
        assert info.embodiment == name and info.arm_dof == robot.arm_dof and info.hand_dof == robot.ee_dof
        assert info.joints == robot.arm_joints + robot.ee_joints
        run = run_live(tmp_path / "live.mcap", server.port, reach_and_pinch(), seconds=2.0)
    finally:
        server.close()
    assert_accounted(run.summary.counters, 140)
    # Teleop was not told the robot: it took the server's, and recorded it.
    assert session_embodiment(run.out).hash == robot.hash
    anchors = [m for _, m in read(run.out, topics.SESSION_EVENTS) if m.kind == pb.SessionEvent.ANCHOR]
    assert anchors and all(len(m.values) == robot.arm_dof for m in anchors)
    cmds = [m for _, m in read(run.out, topics.ROBOT_ARM_COMMAND)]
    assert all(c.reply == "OK" and list(c.names) == list(robot.arm_joints) for c in cmds)
    hand_cmds = [m for _, m in read(run.out, topics.ROBOT_HAND_COMMAND)]
    assert len(hand_cmds) == len(cmds) and all(list(c.names) == list(robot.ee_joints) for c in hand_cmds)
    # The commands move the robot: the arm travels, and the pinch closes the hand or gripper.
    arm = np.array([c.position for c in cmds])
    assert np.ptp(arm, axis=0).max() > 0.05
    ee = np.array([c.position for c in hand_cmds])
    assert (np.ptp(ee, axis=0) / (robot.ee_limits.q_max - robot.ee_limits.q_min)).max() > 0.3
    # Offline re-retargeting of the recording gives exactly the live outputs and commands.
    derived = tmp_path / "offline.retarget.mcap"
    retarget_session(run.out, load_params(robot.spec.params), derived)
    for topic in (topics.RETARGET_ARM, topics.RETARGET_HAND):
        live = [(t, list(m.position), m.hold) for t, m in read(run.out, topic)]
        off = [(t, list(m.position), m.hold) for t, m in read(derived, topic)]
        assert len(live) == len(off) > 0 and live == off
    assert_commands_are_outputs(run.out, derived)
    # The server's 1 kHz setpoints keep this robot's limits.
    assert_within(setpoints(log, topics.ROBOT_ARM_SETPOINT), robot.arm_limits)
    assert_within(setpoints(log, topics.ROBOT_HAND_SETPOINT), robot.ee_limits)


@pytest.mark.parametrize("name", ["so101", "ur5_allegro"])
def test_protocol_carries_any_joint_count(name):
    """SET_ALL, LIMITS, GET_STATE, GET_HAND_STATE and STREAM work with the embodiment's counts; a
    7-joint Franka target is refused by a 5- or 6-joint arm, with the count in the reason."""
    robot = load_embodiment(name)
    server = build_server("sim", port=0, embodiment=name).start()
    try:
        c = RobotClient("127.0.0.1", server.port)
        try:
            assert c.arm_dof == robot.arm_dof and c.info.embodiment == name
            lim = c.limits()
            np.testing.assert_allclose(lim.arm_min, robot.arm_limits.q_min, atol=1e-6)
            np.testing.assert_allclose(lim.hand_max, robot.ee_limits.q_max, atol=1e-6)
            assert c.set_all(robot.home_arm, robot.ee_limits.q_min + 0.01).line() == "OK"
            assert c.get_state().q.shape == (robot.arm_dof,)
            assert c.get_hand_state().q.shape == (robot.ee_dof,)
            with c.subscribe(100) as sub:
                sample = next(iter(sub))
            assert sample.q.shape == (robot.arm_dof,) and sample.hand_q.shape == (robot.ee_dof,)
            reply = c.request(P.request_line("SET_POSITION", np.zeros(7)))
            assert reply == f"ERROR wrong count: SET_POSITION takes {robot.arm_dof} numbers, got 7"
        finally:
            c.close()
    finally:
        server.close()


def test_teleop_refuses_a_robot_the_server_does_not_run():
    info = P.ServerInfo(1, 5, 1, 1000.0, "sim", False, frozenset(P.CAPS), "so101",
                        load_embodiment("so101").arm_joints + ("gripper",))
    assert embodiment_for(None, info).name == "so101"  # the server's, when not told
    with pytest.raises(UserError, match="runs so101, not franka_xhand: pass --embodiment so101"):
        embodiment_for("franka_xhand", info)
    # A reference server (a FER, no hand over the wire) takes any 7-joint arm.
    assert embodiment_for(None, P.ServerInfo.reference()).name == "franka_xhand"
    with pytest.raises(UserError, match="has 7 arm and 0 hand joints; embodiment so101 has 5 and 1"):
        embodiment_for("so101", P.ServerInfo.reference())
    unknown = P.ServerInfo(1, 6, 2, 1000.0, "sim", False, frozenset(), "my_arm")
    with pytest.raises(UserError, match="not a built-in: pass its YAML file with --embodiment"):
        embodiment_for(None, unknown)


def test_serve_robot_refuses_a_backend_the_embodiment_does_not_have():
    with pytest.raises(UserError, match="embodiment ur5_allegro has no franka backend"):
        build_server("franka", port=0, embodiment="ur5_allegro")


@pytest.mark.parametrize("arm_dof, hand_dof", [(5, 1), (6, 16), (7, 12), (7, 0)])
def test_hello_round_trips_embodiment_and_joints(arm_dof, hand_dof):
    joints = tuple(f"j{i}" for i in range(arm_dof + hand_dof))
    info = P.ServerInfo(1, arm_dof, hand_dof, 1000.0, "sim", True, frozenset(P.CAPS), "robot_x", joints)
    assert P.parse_hello(info.line()) == info
    # An older levr server says neither: the fields stay empty.
    old = info.line().split(" embodiment=")[0]
    assert P.parse_hello(old).embodiment == "" and P.parse_hello(old).joints == ()

