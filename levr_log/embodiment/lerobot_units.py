"""LeRobot's own arms in LeRobot's units: URDF radians ↔ raw servo ticks ↔ LeRobot's normalised units.

LeRobot drives an SO-100/SO-101 follower with `<motor>.pos` actions whose units depend on that
individual arm's calibration file (`{motor: {id, drive_mode, homing_offset, range_min, range_max}}`,
written by `lerobot-calibrate`) and on `use_degrees`. The Feetech bus turns them into raw ticks of
the 12-bit encoder (0…4095, `Goal_Position`) with `FeetechMotorsBus._normalize`/`_unnormalize`
(lerobot 0.6.1, lerobot/motors/motors_bus.py). This module does the same maths, vectorised, plus
levr's link from the URDF's joint angles to the ticks — so levr's retargeting (radians of the
embodiment's URDF joints) can emit exactly what the arm's own LeRobot class expects.

Three quantities per motor, arrays shaped (..., n_motors) in the arm's motor order:
- **radians** of the URDF joint of the same name (example-robot-data's `so101.urdf` names its joints
  after LeRobot's motors: shoulder_pan, shoulder_lift, elbow_flex, wrist_flex, wrist_roll, gripper);
- **ticks**: the servo's `Present_Position`/`Goal_Position` (after the homing offset);
- **units**: LeRobot's normalised action/observation values — degrees (`use_degrees=True`) or
  −100…100 (`use_degrees=False`) for body joints, 0…100 for the gripper.

Conventions (levr's choice, stated once here):
- **Body joints: the URDF zero is the calibrated mid-range, same direction.** LeRobot's degrees are
  0 at the middle of the calibrated range, `(range_min + range_max) / 2`, and
  `q_rad = deg2rad(degrees)`. This is the convention LeRobot itself uses with the SO-101's URDF
  (`lerobot.model.RobotKinematics` passes `deg2rad(<motor>.pos)` to the URDF joint of the same name),
  and example-robot-data's so101.urdf has the joint limits of that "new calibration" URDF (±110°,
  ±100°, ±96.8°, ±95°, −157…163°, gripper −10…100°). In −100…100 mode the same ticks are used, so
  one joint angle is one arm pose whatever `use_degrees` is: ticks = mid + degrees · 4095 / 360, and
  −100…100 is LeRobot's linear map of [range_min, range_max].
- **Gripper: the URDF joint's range maps linearly onto 0…100** (`lower` → 0, `upper` → 100, the
  embodiment's gripper limits, which a YAML can override), not through the mid-range. LeRobot's
  gripper 0…100 *is* the calibrated range of motion, range_min…range_max, recorded by moving the
  jaw from closed to fully open; the mid-range of that sweep is not a pose the URDF's zero
  (the jaws closed) corresponds to, and the pose the operator held the gripper in while
  calibrating (its homing) differs from arm to arm. Mapping range onto range makes "closed" and
  "open" mean the same on every arm and is independent of the homing.
- **Clipping:** radians → ticks/units clip to the calibrated range [range_min, range_max] (what the
  servo's position limits let it reach); LeRobot's own maths (`ticks_to_units`,
  `units_to_ticks`) clip exactly as LeRobot does (its degree mode does not clip; its range modes do).

Free of I/O except `load_calibration` (a small JSON reader) and `calibration_path` (where LeRobot
keeps an arm's file: the one place LeRobot is imported, for its calibration folder); no serial SDK.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levr_log.errors import UserError

DEGREES, RANGE_M100_100, RANGE_0_100 = "degrees", "range_m100_100", "range_0_100"  # = lerobot.motors.MotorNormMode values
MODEL_RESOLUTION = {"sts3215": 4096}  # = lerobot.motors.feetech.tables.MODEL_RESOLUTION
_MODE_CODE = {DEGREES: 0, RANGE_M100_100: 1, RANGE_0_100: 2}


class CalibrationError(UserError):
    """A LeRobot calibration that is missing or unusable; one sentence naming the file."""


@dataclass(frozen=True)
class MotorCalibration:
    """One motor's entry in LeRobot's calibration file (= `lerobot.motors.MotorCalibration`)."""

    id: int
    drive_mode: int
    homing_offset: int
    range_min: int
    range_max: int


@dataclass(frozen=True)
class LeRobotArm:
    """What levr needs of one of LeRobot's arm classes (its Feetech bus layout)."""

    robot_type: str  # LeRobot's --robot.type
    calibration_name: str  # the Robot class's `name`: LeRobot keeps its files in robots/<name>/<id>.json
    motors: tuple[tuple[str, int, str], ...]  # (name, bus id, servo model), in the bus's order
    gripper: str | None  # the motor normalised 0…100 (the others follow use_degrees)
    apply_drive_mode: bool = True  # FeetechMotorsBus.apply_drive_mode

    @property
    def motor_names(self) -> tuple[str, ...]:
        return tuple(m[0] for m in self.motors)

    @property
    def action_names(self) -> tuple[str, ...]:
        return tuple(f"{m}.pos" for m in self.motor_names)

    def norm_mode(self, motor: str, use_degrees: bool) -> str:
        if motor == self.gripper:
            return RANGE_0_100
        return DEGREES if use_degrees else RANGE_M100_100


_SO_MOTORS = (("shoulder_pan", 1, "sts3215"), ("shoulder_lift", 2, "sts3215"), ("elbow_flex", 3, "sts3215"),
              ("wrist_flex", 4, "sts3215"), ("wrist_roll", 5, "sts3215"), ("gripper", 6, "sts3215"))
# lerobot 0.6.1 lerobot/robots/so_follower/so_follower.py (tests/plugins check these against the class).
LEROBOT_ARMS: dict[str, LeRobotArm] = {
    t: LeRobotArm(t, "so_follower", _SO_MOTORS, "gripper") for t in ("so101_follower", "so100_follower")
}


def lerobot_arm(robot_type: str) -> LeRobotArm:
    try:
        return LEROBOT_ARMS[robot_type]
    except KeyError:
        raise CalibrationError(f"levr knows LeRobot's units only for {', '.join(sorted(LEROBOT_ARMS))}, "
                               f"not {robot_type!r}") from None


# -- the calibration file --------------------------------------------------------------------------------
def calibration_path(arm: LeRobotArm, robot_id: str | None, calibration_dir: str | os.PathLike[str] | None = None) -> Path:
    """The file LeRobot's robot class reads for `--robot.id=robot_id`:
    `<calibration_dir or $HF_LEROBOT_CALIBRATION/robots/<class name>>/<id>.json`."""
    if calibration_dir is None:
        # Resolved from the environment exactly as LeRobot resolves it.
        from lerobot.utils.constants import HF_LEROBOT_CALIBRATION

        calibration_dir = HF_LEROBOT_CALIBRATION / "robots" / arm.calibration_name
    return Path(calibration_dir).expanduser() / f"{robot_id}.json"


def load_calibration(path: str | os.PathLike[str], arm: LeRobotArm) -> dict[str, MotorCalibration]:
    """Read a LeRobot calibration JSON for `arm`; a problem is one sentence naming the file."""
    p = Path(path).expanduser()
    hint = f"make it with `lerobot-calibrate --robot.type={arm.robot_type} --robot.port=PORT --robot.id=ID`"
    if not p.is_file():
        raise CalibrationError(f"{p}: no such LeRobot calibration file; {hint}")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CalibrationError(f"{p}: is not a readable LeRobot calibration JSON ({type(e).__name__}); {hint}") from None
    return parse_calibration(data, arm, source=str(p))


def parse_calibration(data, arm: LeRobotArm, source: str = "<calibration>") -> dict[str, MotorCalibration]:
    if not isinstance(data, dict):
        raise CalibrationError(f"{source}: a LeRobot calibration is a JSON object of motors")
    missing = [m for m in arm.motor_names if m not in data]
    if missing:
        raise CalibrationError(f"{source}: has no entry for motor {missing[0]!r} of {arm.robot_type} "
                               f"(it names {', '.join(map(str, data)) or 'none'})")
    out = {}
    for name in arm.motor_names:
        entry = data[name]
        fields = ("id", "drive_mode", "homing_offset", "range_min", "range_max")
        if not isinstance(entry, dict) or any(not isinstance(entry.get(f), int) or isinstance(entry.get(f), bool)
                                              for f in fields):
            raise CalibrationError(f"{source}: motor {name!r} needs integer {', '.join(fields)}")
        cal = MotorCalibration(**{f: entry[f] for f in fields})
        if cal.range_max <= cal.range_min:
            raise CalibrationError(f"{source}: motor {name!r} has range_max {cal.range_max} ≤ range_min "
                                   f"{cal.range_min}; calibrate it again with lerobot-calibrate")
        out[name] = cal
    return out


def calibration_json(calibration: dict[str, MotorCalibration]) -> str:
    """The calibration as LeRobot writes it (draccus JSON, indent 4)."""
    return json.dumps({m: vars(c) for m, c in calibration.items()}, indent=4)


# -- the maths --------------------------------------------------------------------------------------------
class LeRobotUnits:
    """Conversions for one calibrated arm, vectorised over arrays shaped (..., n_motors) in
    `arm.motor_names` order. See the module docstring for the conventions.

    `gripper_range_rad`: the URDF range (lower, upper) of the gripper joint that maps onto 0…100.
    """

    def __init__(self, arm: LeRobotArm, calibration: dict[str, MotorCalibration], *, use_degrees: bool,
                 gripper_range_rad: tuple[float, float] | None = None) -> None:
        self.arm, self.use_degrees, self.calibration = arm, use_degrees, calibration
        names = arm.motor_names
        missing = [m for m in names if m not in calibration]
        if missing:
            raise CalibrationError(f"the calibration has no entry for motor {missing[0]!r}")
        cal = [calibration[m] for m in names]
        self.min = np.array([c.range_min for c in cal], dtype=float)
        self.max = np.array([c.range_max for c in cal], dtype=float)
        if not (self.max > self.min).all():
            raise CalibrationError("a motor's calibrated range_max is not above its range_min")
        self.mid = (self.min + self.max) / 2
        self.max_res = np.array([MODEL_RESOLUTION[m[2]] - 1 for m in arm.motors], dtype=float)
        self.drive = np.array([bool(arm.apply_drive_mode and c.drive_mode) for c in cal])
        self.modes = tuple(arm.norm_mode(m, use_degrees) for m in names)
        code = np.array([_MODE_CODE[m] for m in self.modes])
        self._deg, self._m100, self._r100 = code == 0, code == 1, code == 2
        self._gripper = np.array([m == arm.gripper for m in names])
        lo, hi = gripper_range_rad if gripper_range_rad is not None else (0.0, 1.0)
        if self._gripper.any() and not hi > lo:
            raise CalibrationError(f"the gripper's URDF range ({lo}, {hi}) is empty")
        self.g_lo, self.g_hi = float(lo), float(hi)

    @property
    def names(self) -> tuple[str, ...]:
        return self.arm.motor_names

    @property
    def action_names(self) -> tuple[str, ...]:
        return self.arm.action_names

    def units_range(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) units of each motor over its calibrated range: what `rad_to_units` stays within."""
        a, b = self.ticks_to_units(self.min), self.ticks_to_units(self.max)
        return np.minimum(a, b), np.maximum(a, b)

    # -- LeRobot's FeetechMotorsBus maths, vectorised (same operations in the same order) -------
    def ticks_to_units(self, ticks) -> np.ndarray:
        """`FeetechMotorsBus._normalize`: raw ticks → LeRobot units (range modes clip to the
        calibrated range, degrees do not)."""
        t = np.asarray(ticks, dtype=float)
        bounded = np.minimum(self.max, np.maximum(self.min, t))
        m100 = (((bounded - self.min) / (self.max - self.min)) * 200) - 100
        r100 = ((bounded - self.min) / (self.max - self.min)) * 100
        deg = (t - self.mid) * 360 / self.max_res
        out = np.where(self._m100, np.where(self.drive, -m100, m100), 0.0)
        out = np.where(self._r100, np.where(self.drive, 100 - r100, r100), out)
        return np.where(self._deg, deg, out)

    def units_to_ticks(self, units) -> np.ndarray:
        """`FeetechMotorsBus._unnormalize`: LeRobot units → the integer ticks the bus writes
        (range modes clip, then truncate towards zero as Python's int() does)."""
        return np.trunc(self._unnorm(units)).astype(np.int64)

    # -- levr's link to the URDF ------------------------------------------------------------------------
    def rad_to_ticks(self, q) -> np.ndarray:
        """URDF radians → ticks (float, not yet rounded), clipped to the calibrated range."""
        q = np.asarray(q, dtype=float)
        body = self.mid + np.rad2deg(q) * self.max_res / 360
        g = np.clip((q - self.g_lo) / (self.g_hi - self.g_lo), 0.0, 1.0)  # the gripper's place in its range
        g = np.where(self.drive, 1.0 - g, g)
        grip = self.min + g * (self.max - self.min)
        return np.clip(np.where(self._gripper, grip, body), self.min, self.max)

    def ticks_to_rad(self, ticks) -> np.ndarray:
        """Ticks → URDF radians (the inverse of `rad_to_ticks` within the calibrated range)."""
        t = np.asarray(ticks, dtype=float)
        body = np.deg2rad((t - self.mid) * 360 / self.max_res)
        g = np.clip((t - self.min) / (self.max - self.min), 0.0, 1.0)
        g = np.where(self.drive, 1.0 - g, g)
        return np.where(self._gripper, self.g_lo + g * (self.g_hi - self.g_lo), body)

    def rad_to_units(self, q) -> np.ndarray:
        """URDF radians → LeRobot units, within the calibrated range: what `levr_vr` emits."""
        return self.ticks_to_units(self.rad_to_ticks(q))

    def units_to_rad(self, units) -> np.ndarray:
        """LeRobot units → URDF radians (no rounding to ticks; LeRobot's range modes clip)."""
        return self.ticks_to_rad(self._unnorm(units))

    def _unnorm(self, units) -> np.ndarray:
        """`_unnormalize` before its truncation to integers."""
        u = np.asarray(units, dtype=float)
        m = np.clip(np.where(self.drive, -u, u), -100.0, 100.0)
        r = np.clip(np.where(self.drive, 100 - u, u), 0.0, 100.0)
        m100 = ((m + 100) / 200) * (self.max - self.min) + self.min
        r100 = (r / 100) * (self.max - self.min) + self.min
        deg = (u * self.max_res / 360) + self.mid
        return np.where(self._deg, deg, np.where(self._m100, m100, r100))

    def describe(self) -> str:
        body = "degrees from the calibrated mid-range" if self.use_degrees else "−100…100 over the calibrated range"
        return f"{self.arm.robot_type} units: body joints in {body}, gripper 0…100"


def tick_in_rad(arm: LeRobotArm) -> float:
    """One encoder tick of a body joint, in radians (the quantisation of a goal position)."""
    return 2 * math.pi / (MODEL_RESOLUTION[arm.motors[0][2]] - 1)
