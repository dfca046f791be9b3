"""The replay policy: a dataset's recorded actions, episode by episode, open loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_policy_levr_replay.configuration_levr_replay import LevrReplayConfig


def dataset_episodes(repo_id: str, root: str | None) -> list[np.ndarray]:
    """Every episode's actions, float32 [frames, dim], in episode and frame order. A local dataset
    is read straight from its Parquet files (LeRobotDataset's checks cost seconds and images are
    not needed); without a root, LeRobot fetches it from the Hub."""
    if root is None:
        from lerobot.datasets import LeRobotDataset

        root = str(LeRobotDataset(repo_id, video_backend="pyav").root)
    import pyarrow.parquet as pq

    files = sorted((Path(root) / "data").glob("**/*.parquet"))
    if not files:
        raise ValueError(f"{root}: the dataset has no data files")
    tables = [pq.read_table(f, columns=["action", "episode_index", "frame_index"]) for f in files]
    actions = np.concatenate([np.asarray(t.column("action").to_pylist(), dtype=np.float32) for t in tables])
    ep = np.concatenate([t.column("episode_index").to_numpy() for t in tables]).astype(np.int64)
    frame = np.concatenate([t.column("frame_index").to_numpy() for t in tables]).astype(np.int64)
    order = np.lexsort((frame, ep))
    actions, ep = actions[order], ep[order]
    return [actions[ep == e] for e in np.unique(ep)]


class LevrReplayPolicy(PreTrainedPolicy):
    """Episode k of an evaluation (its k-th `reset`; with a batch of B envs, env i of batch b is
    episode b·B + i, as `lerobot-eval` seeds them) gets dataset episode `first_episode + k`, one
    action per step; after its last frame the last action is held. An evaluation episode beyond
    the dataset's is an error, not a silent repeat."""

    config_class = LevrReplayConfig
    name = "levr_replay"

    def __init__(self, config: LevrReplayConfig, **kwargs) -> None:
        super().__init__(config)
        self.episodes = dataset_episodes(config.dataset_repo_id, config.dataset_root)
        dim = self.episodes[0].shape[1] if self.episodes else 0
        want = config.action_feature.shape[0] if config.action_feature is not None else dim
        if dim != want:
            raise ValueError(f"levr_replay: the dataset's actions have {dim} values, the environment takes {want}")
        self._resets = -1  # reset() is called once before every batch of episodes
        self._step = 0
        self._current: list[np.ndarray] | None = None

    def get_optim_params(self) -> dict:
        return {}

    def reset(self) -> None:
        self._resets += 1
        self._step = 0
        self._current = None

    def _episodes_for(self, batch_size: int) -> list[np.ndarray]:
        first = self.config.first_episode + max(self._resets, 0) * batch_size
        idx = list(range(first, first + batch_size))
        if idx[-1] >= len(self.episodes):
            raise ValueError(f"levr_replay: evaluation episode needs dataset episode {idx[-1]}, but "
                             f"{self.config.dataset_repo_id} has {len(self.episodes)} episodes")
        return [self.episodes[i] for i in idx]

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.predict_action_chunk(batch)[:, 0]

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        n = _batch_size(batch)
        if self._current is None or len(self._current) != n:
            self._current = self._episodes_for(n)
        rows = [ep[min(self._step, len(ep) - 1)] for ep in self._current]
        self._step += 1
        return torch.from_numpy(np.stack(rows))[:, None, :]

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict | None]:
        raise NotImplementedError("levr_replay replays recorded actions; there is nothing to train")


def _batch_size(batch: dict[str, Tensor]) -> int:
    if OBS_STATE in batch:
        return int(batch[OBS_STATE].shape[0])
    for k, v in batch.items():
        if isinstance(v, Tensor) and k != ACTION:
            return int(v.shape[0])
    return 1
