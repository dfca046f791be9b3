"""`--env.type=levr_cube`: the dataset's features, declared for LeRobot from the embodiment."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from levr_log.embodiment import DEFAULT, load_embodiment
from levr_log.export.presets import ENV_STATE_NAMES, preset
from levr_log.render.views import SCENE_CAMERAS
from levr_log.sim.collect import TASK

PACKAGE = "lerobot_env_levr"
TASK_ID = "LevrCube-v0"
GYM_ID = f"{PACKAGE}/{TASK_ID}"


@EnvConfig.register_subclass("levr_cube")
@dataclass
class LevrCubeEnvConfig(EnvConfig):
    """The orange-cube scene of a levr embodiment, stepped like `levr serve-robot`'s sim (1 kHz,
    Ruckig-smoothed) for 1/fps per action; observations and actions are those of a dataset
    `levr export` (levr preset) makes of that embodiment's sim sessions."""

    task: str | None = TASK_ID  # the gym id's task part (LeRobot's convention), not the instruction
    fps: int = 30  # the export's default: one step is one dataset frame
    embodiment: str = DEFAULT  # a built-in (`levr embodiments`) or an embodiment YAML file
    episode_length: int = 600  # steps; reaching it without success is a failure (20 s at 30 fps)
    observation_height: int = 240
    observation_width: int = 320
    task_text: str = TASK  # the instruction a language-conditioned policy gets
    render_mode: str = "rgb_array"
    # Append one JSON line per ended episode here (seed, outcome and its reason, sim time, refused
    # actions, the cube's final position): lerobot-eval itself keeps only success per episode.
    episode_log: str | None = None
    # What the policy observes, as the dataset it was trained on holds it: `cameras=false` for a
    # `levr export --state-only` dataset (nothing is rendered), `environment_state=true` for one
    # exported with `--environment-state` (the cube's pose; privileged, so off by default).
    cameras: bool = True
    environment_state: bool = False
    # How an action moves the robot: "path" (linear from action to action, the path the dataset's
    # action describes, as the recorded robot followed it) or "limited" (each one reached at rest, as
    # `levr serve-robot` does with positions). levr_log/sim/env.py says more.
    control: str = "path"
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        robot = load_embodiment(self.embodiment)
        p = preset("levr", robot)
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(robot.arm_dof + robot.ee_dof,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(p.state_names),)),
        }
        self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE}
        if self.environment_state:
            self.features["environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=(len(ENV_STATE_NAMES),))
            self.features_map["environment_state"] = OBS_ENV_STATE
        for cam in SCENE_CAMERAS if self.cameras else ():
            key = f"pixels/{cam}"
            self.features[key] = PolicyFeature(type=FeatureType.VISUAL,
                                               shape=(self.observation_height, self.observation_width, 3))
            self.features_map[key] = f"{OBS_IMAGES}.{cam}"

    @property
    def package_name(self) -> str:
        return PACKAGE

    @property
    def gym_kwargs(self) -> dict:
        return {
            "embodiment": self.embodiment,
            "fps": self.fps,
            "width": self.observation_width,
            "height": self.observation_height,
            "episode_length": self.episode_length,
            "task_text": self.task_text,
            "render_mode": self.render_mode,
            "episode_log": self.episode_log,
            "cameras": self.cameras,
            "environment_state": self.environment_state,
            "control": self.control,
            "max_episode_steps": self.episode_length,
        }
