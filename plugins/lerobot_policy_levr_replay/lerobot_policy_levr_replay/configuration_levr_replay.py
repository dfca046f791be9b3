"""`--policy.type=levr_replay`: which dataset's episodes to replay."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig
from lerobot.optim import AdamWConfig


@PreTrainedConfig.register_subclass("levr_replay")
@dataclass
class LevrReplayConfig(PreTrainedConfig):
    dataset_repo_id: str = ""
    dataset_root: str | None = None  # a local dataset directory (None: the Hub cache for the repo id)
    first_episode: int = 0  # the dataset episode replayed on the first evaluation episode

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.dataset_repo_id:
            raise ValueError("levr_replay needs --policy.dataset_repo_id (and usually --policy.dataset_root)")
        if self.first_episode < 0:
            raise ValueError(f"levr_replay: first_episode must be >= 0, not {self.first_episode}")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=0.0)  # nothing to train; LeRobot's interface asks for a preset

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if self.action_feature is None:
            raise ValueError("levr_replay: the environment declares no action feature")
