"""The reference embodiment on real hardware: the FER through franky plus the XHand through
RobotEra's SDK (`xhand_controller`, shipped by RobotEra with the hand, not on PyPI) over RS485.

Hardware conventions stay here, never on the wire: the SDK takes degrees and the reference
flips the sign of the index abduction (`index_bend`). The hand is commanded at the SDK's rate
(~100 Hz) from the smoothed 1 kHz setpoints. Not testable here (no hand); kept to a thin layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from levr_log.errors import UserError
from levr_log.models import xhand
from levr_log.robot.backends.base import Backend, BackendConfig, Reading, register_backend
from levr_log.robot.backends.franka.franka import FrankaBackend, FrankaConfig
from levr_log.robot.limits import JointLimits, hand_limits

INSTALL_HINT = "install RobotEra's xhand_controller wheel (it ships with the XHand SDK)"
SIGN = np.array([-1.0 if n.endswith("index_bend_joint") else 1.0 for n in xhand.JOINT_NAMES])


def import_sdk():
    try:
        from xhand_controller import xhand_control  # type: ignore[import-not-found]
    except ImportError:
        raise UserError(f"the xhand backend needs RobotEra's SDK, which is not installed: {INSTALL_HINT}") from None
    return xhand_control


@dataclass(frozen=True)
class XHandConfig(BackendConfig):
    name = "xhand"
    robot_ip: str = "172.16.0.2"
    serial_port: str = "/dev/ttyUSB0"
    baud_rate: int = 3_000_000
    hand_id: int = 0
    command_every: int = 10  # control ticks between hand commands (1 kHz / 10 = 100 Hz)


@register_backend(XHandConfig)
class XHandBackend(Backend):
    smooths_arm = True
    effort_unit = "mA"
    embodiment_name = "franka_xhand"

    def __init__(self, config: XHandConfig | None = None) -> None:
        self.config = config or XHandConfig()
        self._sdk = import_sdk()
        self._arm = FrankaBackend(FrankaConfig(robot_ip=self.config.robot_ip))
        self._dev = None
        self._tick = 0
        n = len(xhand.JOINT_NAMES)
        self._hand = (np.zeros(n), np.zeros(n), np.zeros(n))

    @property
    def hand_dof(self) -> int:
        return len(xhand.JOINT_NAMES)

    def limits(self) -> tuple[JointLimits, JointLimits]:
        arm, _ = self._arm.limits()
        return arm, hand_limits(*xhand.hardware_limits_rad())

    def start(self) -> Reading:
        dev = self._sdk.XHandControl()
        err = dev.open_serial(self.config.serial_port, self.config.baud_rate)
        if getattr(err, "error_code", 0) != 0:
            raise UserError(f"cannot open the XHand on {self.config.serial_port} ({getattr(err, 'error_message', err)})")
        self._dev = dev
        self._read_hand()
        return self._merge(self._arm.start())

    def apply_limits(self, arm: JointLimits) -> None:
        self._arm.apply_limits(arm)

    def set_arm_target(self, q_arm, slow: bool = False) -> None:
        self._arm.set_arm_target(q_arm, slow)

    def command(self, q_arm, dq_arm, q_hand, dq_hand) -> None:
        self._tick += 1
        if self._tick % self.config.command_every:
            return
        cmd = self._sdk.HandCommand_t()
        for i, q in enumerate(np.degrees(SIGN * q_hand)):
            cmd.finger_command[i].id = i
            cmd.finger_command[i].kp = 100
            cmd.finger_command[i].ki = 0
            cmd.finger_command[i].kd = 0
            cmd.finger_command[i].position = float(q)
            cmd.finger_command[i].tor_max = 300
            cmd.finger_command[i].mode = 3
        self._dev.send_command(self.config.hand_id, cmd)

    def _read_hand(self) -> None:
        err, state = self._dev.read_state(self.config.hand_id, False)
        if getattr(err, "error_code", 0) != 0:
            return  # keep the last reading; a missed RS485 read is not a reason to stop the arm
        q = np.radians([f.position for f in state.finger_state]) * SIGN
        effort = np.array([f.torque for f in state.finger_state], dtype=float)
        self._hand = (q, (q - self._hand[0]) * 1000.0 / self.config.command_every, effort)

    def step(self) -> Reading:
        reading = self._arm.step()
        if self._tick % self.config.command_every == 0:
            self._read_hand()
        return self._merge(reading)

    def _merge(self, r: Reading) -> Reading:
        q, dq, e = self._hand
        return Reading(r.q, r.dq, r.tau, r.T_base_ee, q, dq, e, r.t_ns)

    def close(self) -> None:
        self._arm.close()
        if self._dev is not None:
            self._dev.close_device()
