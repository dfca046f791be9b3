"""levr_vr on LeRobot's own SO-101: SO101Follower's keys and units, from the arm's calibration file.

The robot is LeRobot's real `SO101Follower` on the fake Feetech chain (tests/fixtures/feetech.py:
only the serial port is fake, LeRobot's bus code runs); the operator is the stand-in Quest.
"""

from __future__ import annotations

import json
import logging
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from lerobot.robots.so_follower import SO101Follower, SO101FollowerConfig
from lerobot_teleoperator_levr import LevrVR, LevrVRConfig
from lerobot_teleoperator_levr.levr_vr import LevrVRError

from levr_log.capture.sim_quest import hand as H
from levr_log.capture.sim_quest.motion import Keyframe, Motion
from levr_log.capture.sim_quest.stream import DIALECTS, SimQuestConfig, stream_motion
from levr_log.embodiment import load_embodiment
from levr_log.log import LogFile, SessionReader, topics
from levr_log.log.metadata import SESSION_METADATA
from levr_log.retarget import load_params, retarget_session
from tests.fixtures.feetech import (
    SO101_MOTORS,
    FakeFeetechArm,
    fake_feetech_port,
    so101_calibration,
    write_calibration,
)

PORT = "/dev/levr-fake-so101"
ROBOT_ID = "levr_test_arm"
MOTORS = tuple(SO101_MOTORS)


@pytest.fixture
def calibration(tmp_path):
    cal = so101_calibration(seed=1)
    path = write_calibration(tmp_path / "calibration" / f"{ROBOT_ID}.json", cal)
    return cal, path


def _robot_argv(cal_dir: Path, *extra: str) -> list[str]:
    return ["lerobot-teleoperate", "--robot.type=so101_follower", f"--robot.port={PORT}", f"--robot.id={ROBOT_ID}",
            f"--robot.calibration_dir={cal_dir}", *extra]


@pytest.mark.parametrize("use_degrees", [True, False])
def test_levr_vr_action_features_are_so101_followers(calibration, use_degrees, monkeypatch):
    cal, path = calibration
    robot = SO101Follower(SO101FollowerConfig(port=PORT, id=ROBOT_ID, calibration_dir=path.parent,
                                              use_degrees=use_degrees))
    teleop = LevrVR(LevrVRConfig(embodiment="so101", calibration=str(path), use_degrees=use_degrees))
    assert list(teleop.action_features) == list(robot.action_features)
    assert teleop.output.units.use_degrees is use_degrees and teleop.robot_address is None
    # From the command line alone, as lerobot-teleoperate gives it: the robot's id finds the same file.
    monkeypatch.setattr(sys, "argv", _robot_argv(path.parent, f"--robot.use_degrees={str(use_degrees).lower()}"))
    found = LevrVR(LevrVRConfig(embodiment="so101"))
    assert list(found.action_features) == list(robot.action_features)
    assert found.output.calibration_file == path == robot.calibration_fpath
    assert found.output.units.use_degrees is use_degrees


def test_other_robots_keep_radians_and_their_names():
    assert list(LevrVR(LevrVRConfig()).action_features)[:2] == ["arm_joint_0.pos", "arm_joint_1.pos"]
    so101 = LevrVR(LevrVRConfig(embodiment="so101"))  # no LeRobot arm on the command line: levr's robot
    assert so101.output.units is None and so101.robot_address == "127.0.0.1:5000"
    ur5 = LevrVR(LevrVRConfig(embodiment="ur5_allegro", robot="none"))
    robot = load_embodiment("ur5_allegro")
    assert list(ur5.action_features) == [f"{n}.pos" for n in robot.joint_names] and ur5.robot_address is None
    assert ur5.params.name == load_params(robot.spec.params).name


def test_bad_settings_are_one_sentence(calibration, monkeypatch, tmp_path):
    cal, path = calibration

    def error(cfg: LevrVRConfig, argv: list[str]) -> str:
        monkeypatch.setattr(sys, "argv", argv)
        with pytest.raises(LevrVRError) as e:
            LevrVR(cfg)
        msg = str(e.value)
        assert "\n" not in msg and e.value.code == msg  # a SystemExit that prints just this
        return msg

    no_id = ["lerobot-teleoperate", "--robot.type=so101_follower", f"--robot.port={PORT}"]
    assert "needs that arm's LeRobot calibration: give --robot.id=ID" in error(LevrVRConfig(embodiment="so101"), no_id)
    msg = error(LevrVRConfig(embodiment="so101"), [*no_id, "--robot.id=ghost", f"--robot.calibration_dir={tmp_path}"])
    assert f"{tmp_path / 'ghost.json'}: no such LeRobot calibration file; make it with `lerobot-calibrate " \
           "--robot.type=so101_follower" in msg
    assert "must agree" in error(LevrVRConfig(embodiment="so101", use_degrees=True),
                                 _robot_argv(path.parent, "--robot.use_degrees=false"))
    assert "franka_xhand's joints" in error(LevrVRConfig(), _robot_argv(path.parent))
    assert "units only for so100_follower, so101_follower, not 'franka_fer_xhand'" in \
        error(LevrVRConfig(units="lerobot"), ["x"])
    assert "no such embodiment file" in error(LevrVRConfig(embodiment="no_such_robot"), ["x"])
    assert "--teleop.units=degrees is not auto" in error(LevrVRConfig(units="degrees"), ["x"])


def test_lerobot_teleoperate_ends_with_the_sentence_not_a_traceback(tmp_path, monkeypatch, capsys):
    """LeRobot's CLIs wrap a teleoperator's Exception into a ValueError with a traceback; levr_vr's
    error is a SystemExit, which passes through and ends the process printing just its sentence."""
    from lerobot.scripts import lerobot_teleoperate

    monkeypatch.setattr(sys, "argv", ["lerobot-teleoperate", "--robot.type=so101_follower", f"--robot.port={PORT}",
                                      "--robot.id=ghost", f"--robot.calibration_dir={tmp_path}",
                                      "--teleop.type=levr_vr", "--teleop.embodiment=so101"])
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level  # LeRobot's init_logging replaces them
    try:
        with pytest.raises(SystemExit) as e:
            lerobot_teleoperate.main()  # LeRobot's entry point: plugin discovery, parsing, teleoperate
    finally:
        root.handlers[:], root.level = handlers, level
    assert isinstance(e.value, LevrVRError)
    assert e.value.code == f"levr_vr: {tmp_path / 'ghost.json'}: no such LeRobot calibration file; make it with " \
        "`lerobot-calibrate --robot.type=so101_follower --robot.port=PORT --robot.id=ID`"
    assert "Traceback" not in capsys.readouterr().err


def test_without_a_levr_server_it_holds_at_home_before_the_first_frame(calibration, tmp_path):
    cal, path = calibration
    teleop = LevrVR(LevrVRConfig(embodiment="so101", calibration=str(path), tcp_port=0, udp_port=None,
                                 log_dir=str(tmp_path / "raw")))
    teleop.connect()
    try:
        action = teleop.get_action()
    finally:
        teleop.disconnect()
    robot = teleop.robot
    home = teleop.output.units.rad_to_units(np.r_[robot.home_arm, robot.home_ee])
    assert list(action) == [f"{m}.pos" for m in MOTORS]
    np.testing.assert_array_equal(list(action.values()), home)
    assert np.abs(home).max() > 1, "home, not zeros"
    (session,) = (tmp_path / "raw").glob("session-*/session.mcap")
    with LogFile(session) as f:
        meta = f.metadata()[SESSION_METADATA]
    assert meta["action_units"] == "lerobot:so101_follower:degrees" and meta["robot_server"] == "none"


# -- lerobot-teleoperate, end to end ---------------------------------------------------------------------
def reach_and_grasp() -> Motion:
    """The first half of the orange-cube pick in 3 s: reach forward and down, close the grasp."""
    return Motion([Keyframe(0.0, (0.0, 0.0, 0.0), 0.0, H.OPEN),
                   Keyframe(0.4, (0.0, 0.0, 0.0), 0.0, H.OPEN),
                   Keyframe(1.8, (0.16, 0.0, -0.20), 0.0, H.OPEN),
                   Keyframe(2.6, (0.16, 0.0, -0.20), 0.0, H.grasp_pose()),
                   Keyframe(3.0, (0.16, 0.0, -0.20), 0.0, H.grasp_pose())])


def _taken(teleop) -> int:
    c = dict(teleop.counters)
    return c.get("offered", 0) + c.get("failed/retarget", 0)


def _positions(path: Path, topic: str) -> np.ndarray:
    with SessionReader([path]) as r:
        return np.array([list(m.msg.position) for m in r.messages([topic])])


@pytest.mark.parametrize("use_degrees", [True, False])
def test_lerobot_teleoperate_drives_the_so101_follower_in_its_units(calibration, use_degrees, monkeypatch, tmp_path):
    """`lerobot-teleoperate --robot.type=so101_follower --teleop.type=levr_vr --teleop.embodiment=so101`,
    in process (LeRobot's own entry point), stopped with a Ctrl-C once the stand-in's motion is all
    retargeted: the goal positions are SO101Follower's units of the retargeted joint targets."""
    from lerobot.scripts.lerobot_teleoperate import teleoperate

    cal, path = calibration
    arm = FakeFeetechArm(PORT, SO101_MOTORS, cal)
    box: dict = {}
    connected = threading.Event()
    real_connect = LevrVR.connect

    def connect(self, calibrate: bool = True) -> None:
        real_connect(self, calibrate)
        box["teleop"] = self
        connected.set()

    def stream() -> None:
        if connected.wait(120):
            port = box["teleop"].quest.tcp_address[1]
            box["report"] = stream_motion(SimQuestConfig(port=port, dialect=DIALECTS["hts"], hands=("right", "left")),
                                          reach_and_grasp(), 3.0)

    def all_retargeted() -> bool:
        t, report = box.get("teleop"), box.get("report")
        return report is not None and t._seg is not None and _taken(t._seg.teleop) >= report.packets["right"]

    seen = [False]

    def ctrl_c() -> bool:  # at the goal write after the one at which every frame had been retargeted
        fire, seen[0] = seen[0], all_retargeted()
        return fire

    arm.stop_when = ctrl_c
    monkeypatch.setattr(LevrVR, "connect", connect)
    monkeypatch.setattr(sys, "argv", _robot_argv(
        path.parent, f"--robot.use_degrees={str(use_degrees).lower()}", "--teleop.type=levr_vr",
        "--teleop.embodiment=so101", "--teleop.tcp_port=0", "--teleop.udp_port=null",
        f"--teleop.log_dir={tmp_path / 'raw'}", "--fps=30", "--teleop_time_s=600"))  # the time: a backstop only
    streamer = threading.Thread(target=stream, daemon=True)
    streamer.start()
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level  # LeRobot's init_logging replaces them
    try:
        with fake_feetech_port(monkeypatch, arm):
            teleoperate()
    finally:
        root.handlers[:], root.level = handlers, level
        connected.set()
    streamer.join(60)
    assert "report" in box, "the stand-in Quest did not stream"
    assert seen[0], "lerobot-teleoperate ended before every frame was retargeted"
    teleop = box["teleop"]
    units, robot = teleop.output.units, teleop.robot
    assert units.use_degrees is use_degrees

    # What the bus wrote, in SO101Follower's units: within the arm's range, and moving.
    writes = np.array([[w[m] for m in MOTORS] for w in arm.goal_writes])
    lo = np.array([cal[m]["range_min"] for m in MOTORS])
    hi = np.array([cal[m]["range_max"] for m in MOTORS])
    assert len(writes) > 10 and (writes >= lo).all() and (writes <= hi).all()
    sent = units.ticks_to_units(writes)
    if use_degrees:
        assert (np.abs(sent[:, :5]) <= 180).all()
    else:
        assert (np.abs(sent[:, :5]) <= 100).all()
    assert ((sent[:, 5] >= 0) & (sent[:, 5] <= 100)).all()
    assert np.ptp(writes[:, :4], axis=0).max() > 40, "the arm moved (> 3.5° on some joint)"
    assert np.ptp(writes[:, 5]) > 40, "the gripper closed with the grasp"
    np.testing.assert_array_equal(list(arm.present().values()), writes[-1], "the servos went there")

    # Each goal is the hold at home or one of the retargeted targets, in order, converted by lerobot_units.
    (session,) = (tmp_path / "raw").glob("session-*/session.mcap")
    live_arm, live_grip = _positions(session, topics.RETARGET_ARM), _positions(session, topics.RETARGET_HAND)
    targets = np.concatenate([live_arm, live_grip], axis=1)
    assert len(targets) == box["report"].packets["right"], "every tracking frame was retargeted"
    expected = units.units_to_ticks(units.rad_to_units(targets))
    home = units.units_to_ticks(units.rad_to_units(np.r_[robot.home_arm, robot.home_ee]))
    k = -1
    for i, w in enumerate(writes):
        later = np.flatnonzero((expected[max(k, 0):] == w).all(axis=1))
        if later.size:
            k = max(k, 0) + int(later[0])
        else:
            assert k < 0 and (w == home).all(), f"goal {i} is neither the home hold nor a retargeted target"
    # The last goal is the last target (a target repeated at rest, as retargeting within the limits
    # ends, is matched at its first copy, so compare values rather than the index).
    assert k >= 0 and (expected[k] == expected[-1]).all(), "the last goal is the last target"

    # The raw MCAP re-retargets offline to the same radians, anchored at home (no levr server).
    with SessionReader([session]) as r:
        anchors = [m.msg for m in r.messages([topics.SESSION_EVENTS]) if m.msg.kind == m.msg.ANCHOR]
    assert len(anchors) == 1 and np.allclose(anchors[0].values, robot.home_arm)
    derived = retarget_session(session, load_params("so101"), tmp_path / "again.mcap")
    np.testing.assert_array_equal(_positions(derived.output, topics.RETARGET_ARM), live_arm)
    np.testing.assert_array_equal(_positions(derived.output, topics.RETARGET_HAND), live_grip)
    with LogFile(session) as f:
        assert json.loads(f.attachment("lerobot_calibration.json")) == cal


def test_without_a_server_each_episode_file_anchors_where_the_last_one_left_the_arm(calibration, tmp_path):
    """lerobot-record's phases start a new raw file: with no robot to measure, it anchors on the last
    target (not home, which would throw the arm back), and re-retargets to its own radians."""
    from tests.fixtures.wait import wait_until

    cal, path = calibration
    teleop = LevrVR(LevrVRConfig(embodiment="so101", calibration=str(path), tcp_port=0, udp_port=None,
                                 log_dir=str(tmp_path / "raw")))
    teleop.connect()
    box: dict = {}

    def on_update(k: int) -> None:
        if k == 110:  # the arm is on its way by now
            old = teleop._seg
            teleop._on_phase("Recording episode 0")  # what lerobot-record logs
            box["before"] = _taken(old.teleop)

    try:
        report = stream_motion(SimQuestConfig(port=teleop.quest.tcp_address[1], dialect=DIALECTS["hts"],
                                              hands=("right", "left")), reach_and_grasp(), 2.5, on_update=on_update)
        frames = report.packets["right"]
        assert wait_until(lambda: box["before"] + _taken(teleop._seg.teleop) >= frames)
    finally:
        teleop.disconnect()
    folder = teleop.folder
    session, episode = folder / "session.mcap", folder / "episode_000000.mcap"
    before, after = _positions(session, topics.RETARGET_ARM), _positions(episode, topics.RETARGET_ARM)
    assert len(before) == box["before"] and len(before) + len(after) == frames
    with SessionReader([episode]) as r:
        (anchor,) = [m.msg for m in r.messages([topics.SESSION_EVENTS]) if m.msg.kind == m.msg.ANCHOR]
    np.testing.assert_array_equal(anchor.values, before[-1])
    assert np.abs(before[-1] - teleop.robot.home_arm).max() > 0.05, "the arm had left home"
    assert np.abs(after[0] - before[-1]).max() < 0.05, "no jump at the file boundary"
    derived = retarget_session(episode, load_params("so101"), tmp_path / "ep.mcap")
    np.testing.assert_array_equal(_positions(derived.output, topics.RETARGET_ARM), after)
