"""levr's robots for LeRobot's CLIs: `--robot.type=levr --robot.embodiment=NAME` (any embodiment behind
`levr serve-robot`), and `--robot.type=levr_franka_xhand`, the Franka + XHand."""

from lerobot_robot_levr.config_levr import LevrFrankaXHandConfig, LevrRobotConfig
from lerobot_robot_levr.levr import LevrFrankaXHand, LevrRobot

__all__ = ["LevrFrankaXHand", "LevrFrankaXHandConfig", "LevrRobot", "LevrRobotConfig"]
