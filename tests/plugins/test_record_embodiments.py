"""`lerobot-record` with levr's robot and teleoperator on other embodiments than the Franka + XHand:
two episodes each, through the real CLI, a real `levr serve-robot --embodiment` process and the
stand-in Quest; the datasets load and carry that robot's joint names."""

from __future__ import annotations

import numpy as np
import pytest

from levr_log.embodiment import load_embodiment
from levr_log.export.presets import preset

from .conftest import BIN, Server, free_port, run_cli

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", ["ur5_allegro", "so101"])
def test_lerobot_record_on_an_embodiment(tmp_path, name):
    from lerobot.datasets import LeRobotDataset

    robot = load_embodiment(name)
    server = Server(tmp_path, embodiment=name)
    try:
        port = free_port()
        root = tmp_path / "dataset"
        repo = f"local/levr_{name}"
        res = run_cli([str(BIN / "lerobot-record"), "--robot.type=levr", f"--robot.embodiment={name}",
                       f"--robot.port={server.port}", "--robot.camera_width=160", "--robot.camera_height=120",
                       "--teleop.type=levr_vr", f"--teleop.embodiment={name}", f"--teleop.tcp_port={port}",
                       "--teleop.udp_port=null", f"--teleop.robot=127.0.0.1:{server.port}",
                       f"--dataset.repo_id={repo}", f"--dataset.root={root}", "--dataset.num_episodes=2",
                       "--dataset.episode_time_s=3", "--dataset.reset_time_s=1", "--dataset.single_task=reach",
                       "--dataset.push_to_hub=false", "--play_sounds=false", "--display_data=false"],
                      quest_port=port, quest_seconds=40, log=tmp_path / "record.log")
    finally:
        server.stop()
    assert res.returncode == 0, res.stdout[-3000:]
    ds = LeRobotDataset(repo, root=root, video_backend="pyav")
    assert ds.meta.total_episodes == 2 and ds.meta.robot_type == robot.spec.robot_type
    f = ds.meta.features
    joints = robot.arm_joints + robot.ee_joints
    assert f["action"]["names"] == [f"{j}.pos" for j in joints]
    assert f["observation.state"]["names"] == list(preset("levr", robot).state_names)
    assert {k for k in f if k.startswith("observation.images.")} == {
        "observation.images.overhead", "observation.images.third_person", "observation.images.wrist"}
    assert ds[0]["observation.images.wrist"].shape == (3, 120, 160)
    actions = np.stack([ds[i]["action"].numpy() for i in range(len(ds))])
    assert np.isfinite(actions).all() and np.ptp(actions[:, :robot.arm_dof], axis=0).max() > 0.01  # the arm moved
    # The raw MCAP of each episode exists beside the dataset, for re-retargeting later.
    (folder,) = (root.parent / f"{root.name}_levr_raw").glob("session-*")
    assert sorted(p.name for p in folder.glob("episode_*.mcap")) == ["episode_000000.mcap", "episode_000001.mcap"]
