"""LeRobot's own arms (SO-100/SO-101 follower) through LeRobot's robot classes."""

from levr_log.robot.backends.lerobot.lerobot import LeRobotBackend, LeRobotBackendConfig

__all__ = ["LeRobotBackend", "LeRobotBackendConfig"]
