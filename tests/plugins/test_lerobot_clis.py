"""levr's LeRobot plugins from LeRobot's own CLIs, offline: teleoperate, record, replay, rollout.

Everything is real: `lerobot-*` processes discover the plugins by distribution name, talk to a
`levr serve-robot --backend sim` process over loopback and listen for the stand-in Quest, which
streams the orange-cube motion over the real wire protocol.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from levr_log.log import SessionReader, topics

from .conftest import BIN, ENV, free_port, run_cli

pytestmark = pytest.mark.slow

REPO_ID = "local/levr_plugins"


def _teleop_args(server, quest_port: int, raw: Path | None = None) -> list[str]:
    args = ["--robot.type=levr_franka_xhand", f"--robot.port={server.port}",
            "--teleop.type=levr_vr", f"--teleop.tcp_port={quest_port}", "--teleop.udp_port=null",
            f"--teleop.robot=127.0.0.1:{server.port}"]
    if raw is not None:
        args.append(f"--teleop.log_dir={raw}")
    return args


def _positions(path: Path, topic: str) -> np.ndarray:
    with SessionReader([path]) as r:
        return np.array([list(m.msg.position) for m in r.messages([topic])])


def test_lerobot_teleoperate_moves_the_sim_robot_and_writes_raw_mcap(sim_server, tmp_path):
    port = free_port()
    raw = tmp_path / "raw"
    res = run_cli([str(BIN / "lerobot-teleoperate"), *_teleop_args(sim_server, port, raw),
                   "--fps=30", "--teleop_time_s=10"], quest_port=port, quest_seconds=12, log=tmp_path / "tel.log")
    assert res.returncode == 0, res.stdout[-3000:]
    (session,) = sorted(raw.glob("session-*/session.mcap"))
    hands = _positions(session, topics.RETARGET_ARM)
    with SessionReader([session]) as r:
        n_right = sum(1 for _ in r.messages([topics.VR_RIGHT_HAND]))
        anchors = [m.msg for m in r.messages([topics.SESSION_EVENTS]) if m.msg.kind == m.msg.ANCHOR]
        q_state = np.array([list(m.msg.position) for m in r.messages([topics.ROBOT_ARM_STATE])])
    # How many frames fit in the CLI's 10 s depends on how soon a busy machine got the stand-in
    # streaming (the CLI's clock starts before its first frame); that each one is retargeted does not.
    assert n_right > 50 and len(hands) == n_right, "every tracking frame is retargeted"
    assert len(anchors) == 1 and len(anchors[0].values) == 7
    assert np.ptp(q_state, axis=0).max() > 0.05, "the sim robot followed the operator"


@pytest.fixture(scope="module")
def recorded(sim_server, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("record")
    port = free_port()
    root = tmp / "dataset"
    res = run_cli([str(BIN / "lerobot-record"), *_teleop_args(sim_server, port),
                   f"--dataset.repo_id={REPO_ID}", f"--dataset.root={root}", "--dataset.num_episodes=2",
                   "--dataset.episode_time_s=6", "--dataset.reset_time_s=2", "--dataset.single_task=pick the orange cube",
                   "--dataset.push_to_hub=false", "--play_sounds=false", "--display_data=false"],
                  quest_port=port, quest_seconds=60, log=tmp / "record.log")
    assert res.returncode == 0, res.stdout[-3000:]
    return root


def test_lerobot_record_gives_a_loadable_two_episode_dataset_in_the_lefranx_layout(recorded):
    from lerobot.datasets import LeRobotDataset

    from levr_log.export.presets import LEFRANX

    ds = LeRobotDataset(REPO_ID, root=recorded, video_backend="pyav")
    assert ds.meta.total_episodes == 2
    assert ds.meta.robot_type == "franka_fer_xhand"
    f = ds.meta.features
    assert f["action"]["names"] == list(LEFRANX.action_names)
    assert f["observation.state"]["names"] == list(LEFRANX.state_names)
    assert {k for k in f if k.startswith("observation.images.")} == {
        "observation.images.overhead", "observation.images.tpv", "observation.images.wrist"}
    item = ds[len(ds) - 1]
    assert item["observation.images.tpv"].shape == (3, 240, 320)
    actions = np.stack([ds[i]["action"].numpy() for i in range(len(ds))])
    assert np.isfinite(actions).all() and np.ptp(actions[:, :7], axis=0).max() > 0.02


def test_each_episode_has_a_raw_mcap_that_levr_retarget_reproduces(recorded, tmp_path):
    from lerobot.datasets import LeRobotDataset

    raw = recorded.parent / f"{recorded.name}_levr_raw"
    (folder,) = raw.glob("session-*")
    episodes = sorted(folder.glob("episode_*.mcap"))
    assert [p.name for p in episodes] == ["episode_000000.mcap", "episode_000001.mcap"]
    ds = LeRobotDataset(REPO_ID, root=recorded, video_backend="pyav")
    for k, live in enumerate(episodes):
        res = subprocess.run([str(BIN / "levr"), "retarget", str(live), "--out", str(tmp_path / f"ep{k}")],
                             capture_output=True, text=True, env=ENV, timeout=300)
        assert res.returncode == 0, res.stderr
        (derived,) = (tmp_path / f"ep{k}").glob("*.mcap")
        live_arm = _positions(live, topics.RETARGET_ARM)
        assert len(live_arm) > 50
        np.testing.assert_array_equal(_positions(derived, topics.RETARGET_ARM), live_arm)
        np.testing.assert_array_equal(_positions(derived, topics.RETARGET_HAND), _positions(live, topics.RETARGET_HAND))
        # Every action LeRobot stored is one of the targets the pipeline produced (or the hold
        # before the first frame): the dataset and the raw log tell one story.
        live_all = np.concatenate([live_arm, _positions(live, topics.RETARGET_HAND)], axis=1).astype(np.float32)
        ep = ds.meta.episodes[k]
        rows = range(ep["dataset_from_index"], ep["dataset_to_index"])
        actions = np.stack([ds[i]["action"].numpy() for i in rows])
        matched = [bool(np.any(np.all(np.isclose(live_all, a, atol=1e-6), axis=1))) for a in actions]
        # Rows before the episode's first frame hold (the robot, or the last episode's target):
        # how many there are is how soon the frames came, so they are only checked to be one hold.
        assert any(matched), f"episode {k}: no action is a pipeline output"
        first = matched.index(True)
        assert len({tuple(a) for a in actions[:first]}) <= 1, f"episode {k}: the rows before the first frame move"
        assert all(matched[first:]), f"episode {k}: {matched[first:].count(False)} actions after the first frame are not pipeline outputs"


def test_lerobot_replay_drives_the_sim_robot_with_the_dataset_actions(recorded, tmp_path):
    from lerobot.datasets import LeRobotDataset

    from .conftest import Server

    server = Server(tmp_path)  # its own server, so its log holds only this replay
    try:
        res = run_cli([str(BIN / "lerobot-replay"), "--robot.type=levr_franka_xhand", f"--robot.port={server.port}",
                       "--robot.sim_cameras=[]", f"--dataset.repo_id={REPO_ID}", f"--dataset.root={recorded}",
                       "--dataset.episode=0", "--play_sounds=false"], quest_port=None, quest_seconds=0,
                      log=tmp_path / "replay.log")
    finally:
        server.stop()
    assert res.returncode == 0, res.stdout[-3000:]
    ds = LeRobotDataset(REPO_ID, root=recorded, video_backend="pyav")
    ep = ds.meta.episodes[0]
    actions = np.stack([ds[i]["action"].numpy() for i in range(ep["dataset_from_index"], ep["dataset_to_index"])])
    received = _positions(server.log, topics.ROBOT_ARM_COMMAND)
    assert len(received) == len(actions)
    np.testing.assert_allclose(received, actions[:, :7], atol=2e-6)  # %.6f on the wire, float32 in the dataset
    q = _positions(server.log, topics.ROBOT_ARM_STATE)
    assert np.abs(q[-1] - actions[-1, :7]).max() < np.abs(q[0] - actions[-1, :7]).max(), "the robot moved to the actions"


def test_policy_rollout_of_a_tiny_act_checkpoint_on_the_sim_robot(tiny_act, tmp_path):
    """levr export (joints preset) → lerobot-train (ACT, 2 steps, CPU, offline) → lerobot-rollout.

    LeRobot 0.6 rolls policies out with `lerobot-rollout` (`lerobot-record` refuses policies),
    and feeds them only `.pos`/`.vel` state: hence the `joints` layout on both sides.
    """
    from .conftest import Server

    checkpoint = tiny_act
    server = Server(tmp_path)
    try:
        res = run_cli([str(BIN / "lerobot-rollout"), "--strategy.type=base", f"--policy.path={checkpoint}",
                       "--robot.type=levr_franka_xhand", f"--robot.port={server.port}", "--robot.state=joints",
                       "--task=pick the orange cube", "--duration=5", "--fps=10"],
                      quest_port=None, quest_seconds=0, log=tmp_path / "rollout.log")
    finally:
        server.stop()
    assert res.returncode == 0, res.stdout[-3000:]
    sent = _positions(server.log, topics.ROBOT_ARM_COMMAND)
    assert len(sent) >= 10 and np.isfinite(sent).all(), "the policy's actions reached the robot"
