"""The open-loop replay baseline: on its k-th episode the policy plays back the actions of episode
`first_episode + k` of a LeRobot dataset, ignoring what it observes. Collected with the seeds
`lerobot-eval --seed S` gives its episodes (S, S+1, ...), it is the ceiling a policy trained on those
demonstrations can reach on them. `python -m lerobot_policy_levr_replay` writes its --policy.path."""

from lerobot_policy_levr_replay.configuration_levr_replay import LevrReplayConfig
from lerobot_policy_levr_replay.make import make_policy_dir
from lerobot_policy_levr_replay.modeling_levr_replay import LevrReplayPolicy

__all__ = ["LevrReplayConfig", "LevrReplayPolicy", "make_policy_dir"]
