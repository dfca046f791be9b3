"""Write a `--policy.path` directory for the replay baseline: config.json, an (empty)
model.safetensors and the pre/post-processor files `lerobot-eval` loads from a policy path."""

from __future__ import annotations

from pathlib import Path

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    RenameObservationsProcessorStep,
)
from lerobot.processor.factory import make_policy_processor_pipelines
from lerobot.utils.constants import ACTION

from lerobot_policy_levr_replay.configuration_levr_replay import LevrReplayConfig
from lerobot_policy_levr_replay.modeling_levr_replay import LevrReplayPolicy, dataset_episodes


def make_policy_dir(repo_id: str, root: str | Path | None, out: str | Path, first_episode: int = 0) -> Path:
    out = Path(out)
    root_s = None if root is None else str(Path(root).resolve())
    if root_s is not None and not (Path(root_s) / "meta" / "info.json").is_file():
        raise ValueError(f"{root}: no LeRobot dataset there (no meta/info.json)")
    episodes = dataset_episodes(repo_id, root_s)
    if not episodes:
        raise ValueError(f"{repo_id}: the dataset has no episodes to replay")
    cfg = LevrReplayConfig(dataset_repo_id=repo_id, dataset_root=root_s, first_episode=first_episode,
                           device="cpu", push_to_hub=False,
                           output_features={ACTION: PolicyFeature(FeatureType.ACTION, (episodes[0].shape[1],))})
    LevrReplayPolicy(cfg).save_pretrained(out)
    pre, post = make_policy_processor_pipelines(
        input_steps=[RenameObservationsProcessorStep(rename_map={}), AddBatchDimensionProcessorStep(),
                     DeviceProcessorStep(device="cpu")],
        output_steps=[DeviceProcessorStep(device="cpu")],
    )
    pre.save_pretrained(out)
    post.save_pretrained(out)
    return out
