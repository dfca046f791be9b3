"""`levr teleop --robot lerobot:so101_follower`: LeRobot's real SO101Follower class, its real
FeetechMotorsBus and the Feetech SDK, on a fake servo chain behind the serial port
(tests/fixtures/feetech.py) — stand-in Quest → teleop → levr server → SO101Follower → servos."""

from __future__ import annotations

import numpy as np
import pytest

from levr_log.embodiment import load_embodiment
from levr_log.embodiment.lerobot_units import LeRobotUnits, lerobot_arm, parse_calibration
from levr_log.errors import UserError
from levr_log.log import topics
from levr_log.retarget import load_params, retarget_session
from levr_log.robot import build_server
from tests.fixtures.feetech import SO101_MOTORS, calibrated_so101
from tests.live.helpers import assert_accounted, read, run_live
from tests.live.test_any_embodiment import reach_and_pinch
from tests.live.test_teleop import assert_commands_are_outputs

PORT = "/dev/ttyFAKE0"


@pytest.fixture
def so101(tmp_path, monkeypatch):
    """A calibrated SO-101 on the fake port; its robot config file for levr."""
    cfg = tmp_path / "so101.yaml"
    cfg.write_text(f"port: {PORT}\nid: arm1\ncalibration_dir: {tmp_path / 'calib'}\nuse_degrees: true\n")
    with calibrated_so101(monkeypatch, tmp_path / "calib", PORT, robot_id="arm1") as (arm, cal):
        yield arm, cal, cfg


def units_of(cal) -> LeRobotUnits:
    robot = load_embodiment("so101")
    return LeRobotUnits(lerobot_arm("so101_follower"), parse_calibration(cal, lerobot_arm("so101_follower")),
                        use_degrees=True, gripper_range_rad=(float(robot.ee_limits.q_min[0]), float(robot.ee_limits.q_max[0])))


@pytest.mark.slow
def test_teleop_drives_lerobots_so101_class_and_records_it(tmp_path, so101):
    arm, cal, cfg = so101
    robot = load_embodiment("so101")
    run = run_live(tmp_path / "so101.mcap", 0, reach_and_pinch(), seconds=2.0,
                   robot="lerobot:so101_follower", robot_config=str(cfg))
    assert_accounted(run.summary.counters, 140)
    # The servos were driven: goal positions written, all inside each motor's calibrated range,
    # moving over the run (the arm followed the operator, the gripper closed).
    goals = np.array([[w[m] for m in SO101_MOTORS] for w in arm.goal_writes], dtype=float)
    assert len(goals) > 20
    lo = np.array([cal[m]["range_min"] for m in SO101_MOTORS])
    hi = np.array([cal[m]["range_max"] for m in SO101_MOTORS])
    assert (goals >= lo).all() and (goals <= hi).all()
    assert np.ptp(goals[:, :5], axis=0).max() > 20 and np.ptp(goals[:, 5]) > 100
    # Rate-limited: between two bus periods no joint moves more than Ruckig's top speed allows
    # (plus one tick of rounding), so a tracking glitch cannot throw the arm.
    u = units_of(cal)
    q = u.ticks_to_rad(goals)
    v_max = np.concatenate([robot.arm_limits.v_max, robot.ee_limits.v_max])
    step_max = v_max / 50.0 + 2 * (2 * np.pi / 4096)
    assert (np.abs(np.diff(q, axis=0)) <= step_max).all()
    # Recorded as with levr's server: commands, the arm's measured state, and the recording
    # re-retargets offline to exactly the targets that were sent.
    states = read(run.out, topics.ROBOT_ARM_STATE)
    assert len(states) > 50 and list(states[0][1].names) == list(robot.arm_joints)
    derived = tmp_path / "offline.retarget.mcap"
    retarget_session(run.out, load_params(robot.spec.params), derived)
    assert_commands_are_outputs(run.out, derived)
    # The arm ends where it was last sent (the fake servos go to their goal at once).
    q_meas = np.array([list(m.position) for _, m in states])
    q_cmd = np.array([list(m.position) for _, m in read(run.out, topics.ROBOT_ARM_COMMAND)])
    assert np.abs(q_meas[-1] - q_cmd[-1]).max() < 0.05
    # Closing disconnected the arm the way LeRobot does (torque off).
    assert not any(arm.torque().values())


def test_a_missing_calibration_is_one_sentence_and_nothing_moves(tmp_path, so101):
    arm, _, _ = so101
    cfg = tmp_path / "nocal.yaml"
    cfg.write_text(f"port: {PORT}\nid: other_arm\ncalibration_dir: {tmp_path / 'calib'}\n")
    with pytest.raises(UserError, match="'other_arm' has no calibration file .*other_arm.json.*lerobot-calibrate"):
        build_server("lerobot", port=0, embodiment="so101", robot_config=str(cfg))
    assert arm.goal_writes == []


@pytest.mark.parametrize("text, match", [
    ("port: /dev/x\nid: a\ncameras: {front: {type: opencv, index_or_path: 0}}\n", "give them to `levr teleop --camera`"),
    ("port: /dev/x\nid: a\nno_such_field: 1\n", "not a valid so101_follower config"),
    ("- a list\n", "must be a YAML mapping"),
])
def test_a_bad_robot_config_is_one_sentence(tmp_path, text, match):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    with pytest.raises(UserError, match=match):
        build_server("lerobot", port=0, embodiment="so101", robot_config=str(cfg))


def test_an_embodiment_without_a_lerobot_backend_is_refused(tmp_path):
    with pytest.raises(UserError, match="embodiment ur5_allegro has no lerobot backend"):
        build_server("lerobot", port=0, embodiment="ur5_allegro", robot_config=str(tmp_path / "x.yaml"))


def test_max_relative_target_is_set_below_ruckig(tmp_path, so101):
    _, cal, cfg = so101
    server = build_server("lerobot", port=0, embodiment="so101", robot_config=str(cfg))
    try:
        b = server.loop.backend
        limit = b.lerobot.config.max_relative_target
        assert set(limit) == set(SO101_MOTORS)
        # Twice one period at top speed, in the arm's own units (degrees here).
        v = np.rad2deg(load_embodiment("so101").arm_limits.v_max[0]) / 50.0
        assert limit["shoulder_pan"] == pytest.approx(2 * v, rel=0.02)
        assert server.info.embodiment == "so101" and server.info.rate_hz == 50.0
    finally:
        server.close()


def test_a_tighter_max_relative_target_of_the_users_is_kept(tmp_path, so101):
    _, _, cfg = so101
    cfg.write_text(cfg.read_text() + "max_relative_target: {shoulder_pan: 0.5}\n")
    server = build_server("lerobot", port=0, embodiment="so101", robot_config=str(cfg))
    try:
        limit = server.loop.backend.lerobot.config.max_relative_target
        assert limit["shoulder_pan"] == 0.5 and limit["elbow_flex"] > 0.5  # the others keep levr's
    finally:
        server.close()
