"""levr's simulated orange-cube task for LeRobot's CLIs: `lerobot-eval --env.type=levr_cube`.

Importing the package registers the `levr_cube` env config and its gym id
(`lerobot_env_levr/LevrCube-v0`)."""

import gymnasium as gym

from lerobot_env_levr.config import GYM_ID, LevrCubeEnvConfig

if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point="lerobot_env_levr.env:LevrCubeGymEnv")

__all__ = ["GYM_ID", "LevrCubeEnvConfig"]
