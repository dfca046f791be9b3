"""A replay's own log is a session: `levr export` turns it into a LeRobot dataset that loads."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from levr_log.replay import load_actions, replay_mujoco


@pytest.mark.slow
def test_replay_log_exports_to_a_loadable_lerobot_dataset(tmp_path, quest_session):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    session, derived = quest_session
    log = tmp_path / "replay.mcap"
    actions = load_actions(session, derived)
    replay_mujoco(actions, log=log)
    root = tmp_path / "ds"
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "export", str(log), "--repo-id", "test/replay",
                        "--root", str(root), "--preset", "lefranx"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    ds = LeRobotDataset("test/replay", root=root, video_backend="pyav")
    assert ds.num_episodes == 1 and 58 <= ds.num_frames <= 61  # 2 s of actions at 30 fps, ending at the last
    item = ds[0]
    for cam in ("overhead", "tpv", "wrist"):  # lefranx calls the third-person camera tpv
        assert item[f"observation.images.{cam}"].shape == (3, 240, 320)
    np.testing.assert_allclose(item["action"].numpy()[:7], actions.q_arm[0], atol=1e-6)
