"""The fake Feetech chain (tests/fixtures/feetech.py) behaves as LeRobot's FeetechMotorsBus expects a
real SO-101 to: LeRobot's own bus and SO101Follower run on it unchanged."""

from __future__ import annotations

import pytest
from lerobot.motors import Motor, MotorNormMode
from lerobot.motors.feetech import FeetechMotorsBus
from lerobot.robots.so_follower import SO101Follower, SO101FollowerConfig
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from tests.fixtures.feetech import SO101_MOTORS, FakeFeetechArm, calibrated_so101, fake_feetech_port

PORT = "/dev/levr-fake-so101"


@pytest.fixture
def calibrated(monkeypatch, tmp_path):
    with calibrated_so101(monkeypatch, tmp_path / "cal", PORT) as (arm, cal):
        yield arm, cal, tmp_path / "cal"


def test_so101_follower_connects_without_a_prompt_and_moves(calibrated, monkeypatch):
    arm, cal, cal_dir = calibrated
    monkeypatch.setattr("builtins.input", lambda *a: pytest.fail("connect() asked on the keyboard"))
    robot = SO101Follower(SO101FollowerConfig(port=PORT, id="arm", calibration_dir=cal_dir))
    assert not robot.is_connected
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()
    robot.connect()
    try:
        assert robot.is_connected and robot.is_calibrated
        with pytest.raises(DeviceAlreadyConnectedError):
            robot.connect()
        assert all(arm.torque().values()), "configure() re-enables the torque"
        obs = robot.get_observation()
        assert list(obs) == list(robot.action_features)
        # The fake starts each joint at its calibrated mid-range: 0° (±½ tick) and a half-open gripper.
        assert all(abs(obs[f"{m}.pos"]) < 0.1 for m in SO101_MOTORS if m != "gripper")
        assert obs["gripper.pos"] == pytest.approx(50, abs=0.1)
        sent = robot.send_action({"shoulder_pan.pos": 30.0, "elbow_flex.pos": -20.0, "gripper.pos": 80.0})
        assert sent == {"shoulder_pan.pos": 30.0, "elbow_flex.pos": -20.0, "gripper.pos": 80.0}
        (goal,) = arm.goal_writes
        c = cal["shoulder_pan"]
        assert goal["shoulder_pan"] == int(30.0 * 4095 / 360 + (c["range_min"] + c["range_max"]) / 2)
        obs = robot.get_observation()
        assert obs["shoulder_pan.pos"] == pytest.approx(30.0, abs=360 / 4095)
        assert obs["elbow_flex.pos"] == pytest.approx(-20.0, abs=360 / 4095)
        assert obs["gripper.pos"] == pytest.approx(80.0, abs=0.1)
        # Beyond the servo's position limit the shaft stops at the limit.
        robot.send_action({"shoulder_pan.pos": 400.0})
        assert arm.present()["shoulder_pan"] == c["range_max"]
    finally:
        robot.disconnect()
    assert not robot.is_connected and not any(arm.torque().values()), "disconnect disables the torque"
    with pytest.raises(DeviceNotConnectedError):
        robot.send_action({"shoulder_pan.pos": 0.0})


def test_the_bus_reads_writes_and_calibrates_through_lerobots_normalisation(calibrated):
    arm, cal, _ = calibrated
    from lerobot.motors import MotorCalibration

    motors = {n: Motor(i, "sts3215", MotorNormMode.RANGE_M100_100) for n, i in SO101_MOTORS.items()}
    calibration = {n: MotorCalibration(**c) for n, c in cal.items()}
    bus = FeetechMotorsBus(PORT, motors, calibration)
    bus.connect()
    try:
        assert bus.is_calibrated
        assert bus.read_calibration() == calibration
        raw = bus.sync_read("Present_Position", normalize=False)
        assert raw == arm.present()
        assert bus.read("Present_Position", "wrist_flex") == bus._normalize({4: raw["wrist_flex"]})[4]
        assert not any(arm.torque().values())
        bus.enable_torque()
        bus.sync_write("Goal_Position", {"wrist_flex": 100.0, "gripper": -100.0})
        assert arm.goal_writes[-1] == {"wrist_flex": cal["wrist_flex"]["range_max"],
                                       "gripper": cal["gripper"]["range_min"]}
        assert bus.sync_read("Present_Position", ["wrist_flex", "gripper"]) == {"wrist_flex": 100.0, "gripper": -100.0}
        bus.disable_torque("elbow_flex")
        assert not arm.torque()["elbow_flex"] and arm.torque()["wrist_flex"]
        bus.sync_write("Goal_Position", {"elbow_flex": 50.0})
        assert bus.read("Present_Position", "elbow_flex") == pytest.approx(0.0, abs=0.2), "no torque, no motion"
        # A calibration written to the servos is what they report afterwards.
        moved = {n: MotorCalibration(c.id, 0, c.homing_offset + 10, c.range_min + 5, c.range_max - 5)
                 for n, c in calibration.items()}
        bus.write_calibration(moved)
        assert bus.read_calibration() == moved and bus.is_calibrated
    finally:
        bus.disconnect()
    with pytest.raises(DeviceNotConnectedError):
        bus.sync_read("Present_Position")


def test_no_arm_on_the_port_and_a_missing_servo_fail_as_lerobot_says(monkeypatch, tmp_path):
    bus = FeetechMotorsBus("/dev/levr-nothing-here", {"a": Motor(1, "sts3215", MotorNormMode.DEGREES)})
    with fake_feetech_port(monkeypatch, FakeFeetechArm(PORT, {"a": 1})):
        with pytest.raises(ConnectionError, match="Could not connect on port '/dev/levr-nothing-here'"):
            bus.connect()
    five = {n: i for n, i in SO101_MOTORS.items() if n != "gripper"}
    with fake_feetech_port(monkeypatch, FakeFeetechArm(PORT, five)):
        robot = SO101Follower(SO101FollowerConfig(port=PORT, id="x", calibration_dir=tmp_path))
        with pytest.raises(RuntimeError, match="Missing motor IDs"):
            robot.bus.connect()
