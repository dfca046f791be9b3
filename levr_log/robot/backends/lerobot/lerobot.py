"""One of LeRobot's own arms (SO-100/SO-101 follower) as a levr backend, through LeRobot's robot class.

The arm's class does the bus I/O (`get_observation` → `<motor>.pos`, `send_action`), in the units of
that arm's calibration; `levr_log.embodiment.lerobot_units` turns them into the radians of the
embodiment's URDF joints and back. The control loop runs at the bus's pace (`rate_hz`, 50 by
default: one sync read and one sync write of six Feetech servos a period), its Ruckig keeps the
embodiment's velocity/acceleration/jerk limits, and LeRobot's own `max_relative_target` is set to
twice the step those limits allow in one period, a second net below Ruckig: a tracking glitch
cannot throw the arm.

The robot config file (YAML) holds the LeRobot config's fields: `port`, `id`, `calibration_dir`,
`use_degrees`, the PID gains... The calibration must exist (`lerobot-calibrate` writes it): levr
never starts LeRobot's interactive calibration. Cameras belong to `levr teleop --camera` (recorded
raw with the session), not to this file.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levr_log import config as levr_config
from levr_log.embodiment import Robot, load_embodiment
from levr_log.embodiment.lerobot_units import (
    LeRobotUnits,
    MotorCalibration,
    calibration_path,
    lerobot_arm,
)
from levr_log.errors import UserError
from levr_log.robot.backends.base import BackendConfig, EmbodiedBackend, Pacer, Reading, register_backend

INSTALL_HINT = "pip install 'lerobot[feetech]'"
RELATIVE_MARGIN = 2.0  # max_relative_target = this × the largest step Ruckig allows in one period


@dataclass(frozen=True)
class LeRobotBackendConfig(BackendConfig):
    name = "lerobot"
    embodiment: str = "so101"
    robot_type: str = ""  # LeRobot's --robot.type; default: the embodiment's robot_type
    robot_config: str = ""  # YAML of that LeRobot config's fields (port, id, calibration_dir, use_degrees, ...)
    rate_hz: float = 50.0


def robot_config_fields(path: str, robot_type: str) -> dict:
    if not path:
        raise UserError(f"the lerobot backend needs --robot-config FILE: a YAML of {robot_type}'s fields "
                        "(port, id; see docs/embodiments.md)")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{p}: cannot read the robot config ({type(e).__name__})") from None
    data = levr_config.load_yaml(text, str(p), UserError) or {}
    if not isinstance(data, dict):
        raise UserError(f"{p}: the robot config must be a YAML mapping of {robot_type}'s fields")
    data.pop("type", None)
    if data.get("cameras"):
        raise UserError(f"{p}: cameras: give them to `levr teleop --camera` (levr records them raw with the "
                        "session), not to the robot config")
    return data


def make_lerobot_robot(robot_type: str, module: str, fields: dict, source: str):
    """LeRobot's robot class for `robot_type` (its config registered by `lerobot.robots.<module>`),
    built from `fields` the way its CLIs build it."""
    try:
        import importlib

        import draccus
        from lerobot.robots import RobotConfig, make_robot_from_config

        importlib.import_module(f"lerobot.robots.{module}")  # registers its config types, as the CLIs' imports do
    except ImportError as e:
        raise UserError(f"the lerobot backend needs LeRobot with its Feetech support ({e.name} is missing): "
                        f"{INSTALL_HINT}") from None
    try:
        cls = RobotConfig.get_choice_class(robot_type)
    except (KeyError, ValueError):
        raise UserError(f"LeRobot has no robot type {robot_type!r}") from None
    try:
        cfg = draccus.decode(cls, fields)
    except Exception as e:  # noqa: BLE001 — draccus raises several types; the user needs one sentence
        raise UserError(f"{source}: not a valid {robot_type} config ({str(e).splitlines()[0]})") from None
    try:
        return make_robot_from_config(cfg)
    except ImportError as e:
        raise UserError(f"{robot_type} needs {e.name}, which is not installed: {INSTALL_HINT}") from None


@register_backend(LeRobotBackendConfig)
class LeRobotBackend(EmbodiedBackend):
    effort_unit = "lerobot"  # no effort is read: the hand_effort channel stays zero

    def __init__(self, config: LeRobotBackendConfig | None = None, robot: Robot | None = None) -> None:
        self.config = config or LeRobotBackendConfig()
        cfg = self.config
        self.robot = robot if robot is not None else load_embodiment(cfg.embodiment)
        e = self.robot
        self.robot_type = cfg.robot_type or e.spec.robot_type
        self.arm = lerobot_arm(self.robot_type)
        joints = e.arm_joints + e.ee_joints
        if set(joints) != set(self.arm.motor_names):
            raise UserError(f"embodiment {e.name} names its joints {', '.join(joints)}, but {self.robot_type}'s motors "
                            f"are {', '.join(self.arm.motor_names)}")
        if not cfg.rate_hz > 0:
            raise UserError(f"the lerobot backend's rate must be above 0 Hz, not {cfg.rate_hz}")
        self.rate_hz = float(cfg.rate_hz)
        fields = robot_config_fields(cfg.robot_config, self.robot_type)
        self.lerobot = make_lerobot_robot(self.robot_type, self.arm.calibration_name, fields, cfg.robot_config)
        if not self.lerobot.calibration:
            where = calibration_path(self.arm, self.lerobot.id, getattr(self.lerobot.config, "calibration_dir", None))
            raise UserError(f"{self.robot_type} {self.lerobot.id!r} has no calibration file ({where}): make it with "
                            f"`lerobot-calibrate --robot.type={self.robot_type} --robot.port=PORT "
                            f"--robot.id={self.lerobot.id}`")
        calibration = {m: MotorCalibration(c.id, c.drive_mode, c.homing_offset, c.range_min, c.range_max)
                       for m, c in self.lerobot.calibration.items()}
        g = self.arm.gripper
        g_range = None
        if g is not None:
            i = e.ee_joints.index(g) if g in e.ee_joints else None
            lim = e.ee_limits if i is not None else e.arm_limits
            k = i if i is not None else e.arm_joints.index(g)
            g_range = (float(lim.q_min[k]), float(lim.q_max[k]))
        self.units = LeRobotUnits(self.arm, calibration, use_degrees=bool(getattr(self.lerobot.config, "use_degrees", True)),
                                  gripper_range_rad=g_range)
        # Embodiment order (arm joints, then end effector) ↔ the bus's motor order.
        motors = self.arm.motor_names
        self._to_motor = np.array([joints.index(m) for m in motors])
        self._from_motor = np.array([motors.index(j) for j in joints])
        # levr's net under Ruckig, or the user's own where it is tighter (a number or per motor).
        ours, theirs = self._max_relative_target(), self.lerobot.config.max_relative_target
        if theirs is not None:
            per_motor = theirs if isinstance(theirs, dict) else dict.fromkeys(ours, theirs)
            ours = {m: min(v, float(per_motor.get(m, v))) for m, v in ours.items()}
        self.lerobot.config.max_relative_target = ours
        self._pacer = Pacer(1.0 / self.rate_hz)
        self._goal: np.ndarray | None = None  # embodiment order, rad
        self._last: tuple[np.ndarray, int] | None = None
        self.sent = 0

    def _max_relative_target(self) -> dict[str, float]:
        """Per motor, in the arm's units: RELATIVE_MARGIN × one period at the joint's top speed,
        measured around home (the maps are linear, so anywhere gives the same step)."""
        e = self.robot
        v = np.concatenate([e.arm_limits.v_max, e.ee_limits.v_max])[self._to_motor]
        home = np.concatenate([e.home_arm, e.home_ee])[self._to_motor]
        lo, hi = np.concatenate([e.arm_limits.q_min, e.ee_limits.q_min]), np.concatenate([e.arm_limits.q_max, e.ee_limits.q_max])
        step = RELATIVE_MARGIN * v / self.rate_hz
        mid = ((lo + hi) / 2)[self._to_motor]
        a = self.units.rad_to_units(np.where(np.isfinite(mid), mid, home))
        b = self.units.rad_to_units(np.where(np.isfinite(mid), mid, home) + step)
        return {m: float(abs(d)) for m, d in zip(self.arm.motor_names, b - a, strict=True)}

    # -- the loop ---------------------------------------------------------------------------------
    def start(self) -> Reading:
        r = self.lerobot
        try:
            r.connect(calibrate=False)  # LeRobot's calibration is interactive; the file is required above
            if not r.is_calibrated:
                # What LeRobot does when its prompt is answered with ENTER: the file's calibration
                # goes to the motors, so the bus and this backend share one set of units.
                r.bus.write_calibration(r.calibration)
        except UserError:
            raise
        except Exception as e:  # noqa: BLE001 — the bus raises many types; the user needs one sentence
            raise UserError(f"cannot connect to the {self.robot_type} ({type(e).__name__}: {e})") from None
        self._pacer.reset()
        reading = self.read()
        self._goal = np.concatenate([reading.q, reading.hand_q])  # hold where the arm is
        return reading

    def command(self, q_arm: np.ndarray, dq_arm: np.ndarray, q_hand: np.ndarray, dq_hand: np.ndarray) -> None:
        self._goal = np.concatenate([q_arm, q_hand])

    def step(self) -> Reading:
        self._pacer.wait()
        if self._goal is not None:
            units = self.units.rad_to_units(self._goal[self._to_motor])
            self.lerobot.send_action({f"{m}.pos": float(u) for m, u in zip(self.arm.motor_names, units, strict=True)})
            self.sent += 1
        return self.read()

    def read(self) -> Reading:
        obs = self.lerobot.get_observation()
        units = np.array([float(obs[f"{m}.pos"]) for m in self.arm.motor_names])
        q_all = self.units.units_to_rad(units)[self._from_motor]
        now = time.monotonic_ns()
        na = self.robot.arm_dof
        q, qh = q_all[:na], q_all[na:]
        dq_all = np.zeros_like(q_all)
        if self._last is not None and now > self._last[1]:
            dq_all = (q_all - self._last[0]) / ((now - self._last[1]) / 1e9)
        self._last = (q_all, now)
        return Reading(q=q, dq=dq_all[:na], tau=np.zeros(na), T_base_ee=self.robot.T_base_flange(q),
                       hand_q=qh, hand_dq=dq_all[na:], hand_effort=np.zeros(len(qh)), t_ns=now)

    def close(self) -> None:
        if self.lerobot.is_connected:
            self.lerobot.disconnect()  # LeRobot's own: torque off if its config says so
