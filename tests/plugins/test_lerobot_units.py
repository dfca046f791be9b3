"""levr_log.embodiment.lerobot_units: URDF radians ↔ ticks ↔ LeRobot units, against LeRobot's own maths."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from levr_log.embodiment import load_embodiment
from levr_log.embodiment.lerobot_units import (
    LEROBOT_ARMS,
    CalibrationError,
    LeRobotUnits,
    MotorCalibration,
    calibration_path,
    load_calibration,
    parse_calibration,
)

ARM = LEROBOT_ARMS["so101_follower"]
GRIP = (-0.174533, 1.74533)  # so101.urdf's gripper limits


def _bus(calibration: dict[str, MotorCalibration], use_degrees: bool):
    """LeRobot's own FeetechMotorsBus for these motors (never connected: only its maths runs)."""
    from lerobot.motors import Motor, MotorNormMode
    from lerobot.motors import MotorCalibration as LeRobotCalibration
    from lerobot.motors.feetech import FeetechMotorsBus

    motors = {n: Motor(i, model, MotorNormMode(ARM.norm_mode(n, use_degrees))) for n, i, model in ARM.motors}
    cal = {n: LeRobotCalibration(**vars(c)) for n, c in calibration.items()}
    return FeetechMotorsBus(port="/dev/levr-unused", motors=motors, calibration=cal)


@st.composite
def calibrations(draw, drive_modes=(0,)):
    out = {}
    for name, motor_id, _ in ARM.motors:
        lo = draw(st.integers(0, 3000))
        hi = draw(st.integers(lo + 50, 4095))
        out[name] = MotorCalibration(motor_id, draw(st.sampled_from(drive_modes)), draw(st.integers(-2047, 2047)), lo, hi)
    return out


def _units(cal, use_degrees: bool) -> LeRobotUnits:
    return LeRobotUnits(ARM, cal, use_degrees=use_degrees, gripper_range_rad=GRIP)


# -- a hand-computed example, checked against LeRobot's _normalize / _unnormalize ------------------------
HAND_CAL = {n: MotorCalibration(i, 0, 0, 1000, 3000) for n, i, _ in ARM.motors[:5]} | {
    "gripper": MotorCalibration(6, 0, 0, 2000, 3200)}


@pytest.mark.parametrize("use_degrees", [True, False])
def test_a_hand_computed_example_matches_lerobots_own_normalisation(use_degrees):
    u = _units(HAND_CAL, use_degrees)
    bus = _bus(HAND_CAL, use_degrees)
    # 2500 ticks: 500 above the mid-range 2000 → 500·360/4095 = 43.956…°, or 50 on −100…100;
    # the gripper's 2600 is half way through 2000…3200 → 50.
    ticks = np.array([2500, 2500, 2500, 2500, 2500, 2600])
    body = 500 * 360 / 4095 if use_degrees else 50.0
    expected = np.array([body] * 5 + [50.0])
    np.testing.assert_allclose(u.ticks_to_units(ticks), expected, rtol=0, atol=1e-12)
    lerobot = bus._normalize({i: int(t) for i, t in zip(range(1, 7), ticks, strict=True)})
    np.testing.assert_array_equal(u.ticks_to_units(ticks), [lerobot[i] for i in range(1, 7)])
    # 45° of the URDF joint is 2000 + 45·4095/360 = 2511.875 ticks: 45.0°, or 51.1875 on −100…100;
    # the gripper half way through its URDF range (−10°…100°) is half way through its ticks: 50.
    q = np.array([math.pi / 4] * 5 + [(GRIP[0] + GRIP[1]) / 2])
    np.testing.assert_allclose(u.rad_to_ticks(q), [2511.875] * 5 + [2600.0], rtol=0, atol=1e-9)
    body = 45.0 if use_degrees else 51.1875
    np.testing.assert_allclose(u.rad_to_units(q), [body] * 5 + [50.0], rtol=0, atol=1e-9)
    # What the bus writes for those units: int(45·4095/360 + 2000) = 2511, as LeRobot truncates.
    written = bus._unnormalize({i: float(v) for i, v in zip(range(1, 7), u.rad_to_units(q), strict=True)})
    assert u.units_to_ticks(u.rad_to_units(q)).tolist() == [written[i] for i in range(1, 7)] == [2511] * 5 + [2600]


# -- LeRobot's maths, reproduced exactly ---------------------------------------------------------------
@settings(max_examples=60)
@given(cal=calibrations(drive_modes=(0, 1)), use_degrees=st.booleans(),
       ticks=st.lists(st.integers(-500, 4600), min_size=6, max_size=6),
       units=st.lists(st.floats(-400, 400, allow_nan=False), min_size=6, max_size=6))
def test_ticks_and_units_convert_exactly_as_lerobots_feetech_bus(cal, use_degrees, ticks, units):
    u, bus = _units(cal, use_degrees), _bus(cal, use_degrees)
    ids = [i for _, i, _ in ARM.motors]
    lerobot = bus._normalize(dict(zip(ids, ticks, strict=True)))
    assert u.ticks_to_units(ticks).tolist() == [lerobot[i] for i in ids]
    raw = bus._unnormalize(dict(zip(ids, units, strict=True)))
    assert u.units_to_ticks(units).tolist() == [raw[i] for i in ids]


# -- levr's link to the URDF -------------------------------------------------------------------------
@st.composite
def inside(draw, cal):
    """Joint angles (rad) inside the calibrated range, from where they sit in it."""
    f = np.array(draw(st.lists(st.floats(0, 1), min_size=6, max_size=6)))
    lo = np.array([cal[n].range_min for n in ARM.motor_names], float)
    hi = np.array([cal[n].range_max for n in ARM.motor_names], float)
    q = np.deg2rad((lo + f * (hi - lo) - (lo + hi) / 2) * 360 / 4095)
    q[-1] = GRIP[0] + f[-1] * (GRIP[1] - GRIP[0])
    return q


@settings(max_examples=80)
@given(data=st.data(), cal=calibrations(drive_modes=(0, 1)), use_degrees=st.booleans())
def test_radians_to_units_and_back_is_the_identity_inside_the_calibrated_range(data, cal, use_degrees):
    u = _units(cal, use_degrees)
    q = data.draw(inside(cal))
    np.testing.assert_allclose(u.units_to_rad(u.rad_to_units(q)), q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(u.ticks_to_rad(u.rad_to_ticks(q)), q, rtol=0, atol=1e-9)
    if use_degrees:  # degrees are the URDF angle itself (the URDF zero is the calibrated mid-range)
        np.testing.assert_allclose(u.rad_to_units(q)[:5], np.rad2deg(q[:5]), rtol=0, atol=1e-9)
    # the integer ticks the bus writes are the angle to within one tick (truncation)
    written = u.units_to_ticks(u.rad_to_units(q))
    assert np.all(np.abs(written - u.rad_to_ticks(q)) < 1 + 1e-9)


@settings(max_examples=80)
@given(cal=calibrations(drive_modes=(0, 1)), use_degrees=st.booleans(),
       q=st.lists(st.floats(-10, 10, allow_nan=False), min_size=6, max_size=6))
def test_any_angle_gives_units_within_the_arms_range(cal, use_degrees, q):
    u = _units(cal, use_degrees)
    lo, hi = u.units_range()
    out = u.rad_to_units(q)
    assert np.all(out >= lo - 1e-9) and np.all(out <= hi + 1e-9)
    if not use_degrees:
        assert np.all(np.abs(out[:5]) <= 100 + 1e-9)
    assert 0 - 1e-9 <= out[5] <= 100 + 1e-9
    ticks = u.rad_to_ticks(q)
    assert np.all(ticks >= u.min) and np.all(ticks <= u.max)
    # clipping is idempotent: a clipped target converts back to the angle that gives it
    again = u.rad_to_units(u.units_to_rad(out))
    np.testing.assert_allclose(again, out, rtol=0, atol=1e-7)


def test_the_gripper_maps_its_urdf_range_onto_0_to_100_and_drive_mode_inverts_the_ticks():
    cal = dict(HAND_CAL)
    u = _units(cal, True)
    assert u.rad_to_units(np.r_[np.zeros(5), GRIP[0]])[5] == 0.0
    assert u.rad_to_units(np.r_[np.zeros(5), GRIP[1]])[5] == pytest.approx(100.0)
    assert u.rad_to_units(np.r_[np.zeros(5), 5.0])[5] == pytest.approx(100.0)  # clipped
    inverted = cal | {"gripper": MotorCalibration(6, 1, 0, 2000, 3200)}
    v = _units(inverted, True)
    q = np.r_[np.zeros(5), GRIP[0]]
    assert v.rad_to_units(q)[5] == pytest.approx(0.0) and v.rad_to_ticks(q)[5] == 3200.0


# -- the table of LeRobot's arms and the calibration file ------------------------------------------------
def test_the_arm_table_is_lerobots_so101_follower(tmp_path):
    from lerobot.motors import MotorNormMode
    from lerobot.motors.feetech.tables import MODEL_RESOLUTION
    from lerobot.robots.so_follower import SO101Follower, SO101FollowerConfig

    for use_degrees in (True, False):
        r = SO101Follower(SO101FollowerConfig(port="/dev/levr-unused", id="a", calibration_dir=tmp_path,
                                              use_degrees=use_degrees))
        assert tuple((n, m.id, m.model) for n, m in r.bus.motors.items()) == ARM.motors
        assert {n: MotorNormMode(ARM.norm_mode(n, use_degrees)) for n in ARM.motor_names} == \
            {n: m.norm_mode for n, m in r.bus.motors.items()}
        assert tuple(r.action_features) == ARM.action_names
        assert r.bus.apply_drive_mode == ARM.apply_drive_mode
        assert r.name == ARM.calibration_name
        assert calibration_path(ARM, "a", tmp_path) == r.calibration_fpath
    assert MODEL_RESOLUTION["sts3215"] == 4096
    # The so101 embodiment's joints are the motors, one by one (example-robot-data's so101.urdf).
    assert load_embodiment("so101").joint_names == ARM.motor_names


def test_a_calibration_lerobot_saved_loads_unchanged(tmp_path):
    from lerobot.motors import MotorCalibration as LeRobotCalibration
    from lerobot.robots.so_follower import SO101Follower, SO101FollowerConfig

    r = SO101Follower(SO101FollowerConfig(port="/dev/levr-unused", id="mine", calibration_dir=tmp_path))
    r.calibration = {n: LeRobotCalibration(i, 0, 100 * i - 300, 700 + i, 3300 - i) for n, i, _ in ARM.motors}
    r._save_calibration()
    loaded = load_calibration(calibration_path(ARM, "mine", tmp_path), ARM)
    assert {n: vars(c) for n, c in loaded.items()} == {n: vars(c) for n, c in r.calibration.items()}


def test_a_bad_calibration_is_one_sentence_naming_the_file(tmp_path):
    with pytest.raises(CalibrationError, match=r"nope\.json: no such LeRobot calibration file; make it with "
                                               r"`lerobot-calibrate --robot.type=so101_follower"):
        load_calibration(tmp_path / "nope.json", ARM)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match="bad.json: is not a readable LeRobot calibration JSON"):
        load_calibration(bad, ARM)
    good = {n: {"id": i, "drive_mode": 0, "homing_offset": 0, "range_min": 10, "range_max": 4000}
            for n, i, _ in ARM.motors}
    with pytest.raises(CalibrationError, match="no entry for motor 'gripper'"):
        parse_calibration({k: v for k, v in good.items() if k != "gripper"}, ARM, "f.json")
    with pytest.raises(CalibrationError, match="'elbow_flex' has range_max 10 ≤ range_min 10"):
        parse_calibration(good | {"elbow_flex": good["elbow_flex"] | {"range_max": 10}}, ARM, "f.json")
    with pytest.raises(CalibrationError, match="'wrist_roll' needs integer"):
        parse_calibration(good | {"wrist_roll": good["wrist_roll"] | {"range_min": 1.5}}, ARM, "f.json")
    (tmp_path / "ok.json").write_text(json.dumps(good))
    assert load_calibration(tmp_path / "ok.json", ARM)["gripper"].range_max == 4000
