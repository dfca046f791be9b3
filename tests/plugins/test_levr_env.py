"""The levr_cube LeRobot env against what levr records and exports, and `lerobot-eval` on it.

Two lockstep sessions are collected with the seeds `lerobot-eval --seed 1000 --eval.n_episodes=2
--eval.batch_size=1` gives its episodes (1000, 1001: lerobot/scripts/lerobot_eval.py seeds batch b
with start_seed + b·batch_size + i), rendered small (64×48: the software renderer is most of the
cost) and exported with `levr export`. The env is then checked against that dataset and run by the
real `lerobot-eval` with the open-loop replay baseline (outcomes per seed must be the recorded
ones) and with an ACT trained two steps on CPU (it must run to the end and report a rate).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from levr_log.log import LogFile, topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.robot.backends.sim import SimBackend
from levr_log.sim.collect import COLLECT_METADATA, CollectConfig, collect_episode
from tests.plugins.conftest import BIN, ENV

pytestmark = pytest.mark.slow

SEED = 1000  # lerobot-eval's default --seed
SEEDS = (SEED, SEED + 1)
W, H = 64, 48
REPO = "local/levr_cube"
# A small ACT (11 M parameters, the ResNet-18 backbone): saving the default's 52 M dominated the run.
SMALL_ACT = ["--policy.dim_model=32", "--policy.n_heads=2", "--policy.dim_feedforward=64",
             "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.latent_dim=8"]


def run(args: list[str], log: Path, timeout_s: float = 600, cwd: Path | None = None) -> str:
    """A CLI to completion (its output in `log`); killed on every way out, a failure shows its tail."""
    with open(log, "w") as out:
        proc = subprocess.Popen([str(a) for a in args], stdout=out, stderr=subprocess.STDOUT, env=ENV,
                                cwd=cwd or log.parent)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{Path(args[0]).name} did not finish in {timeout_s} s; see {log}") from None
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(30)
    text = log.read_text()
    assert proc.returncode == 0, f"{Path(args[0]).name} exited {proc.returncode}:\n{text[-3000:]}"
    return text


def recorded_outcome(session: Path) -> tuple[str, np.ndarray]:
    """The session's SUCCESS/FAILURE event, and the cube's position in its last sim state."""
    kinds = {pb.SessionEvent.SUCCESS: "success", pb.SessionEvent.FAILURE: "failure"}
    outcome, qpos = None, None
    with LogFile(session) as lf:
        for m in lf.messages([topics.SESSION_EVENTS, topics.SIM_STATE]):
            if m.topic == topics.SESSION_EVENTS and m.msg.kind in kinds:
                assert outcome is None, "one outcome per session"
                outcome = kinds[m.msg.kind]
            elif m.topic == topics.SIM_STATE:
                qpos = m.msg.qpos
    assert outcome is not None and qpos is not None
    return outcome, np.asarray(qpos)


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """Two collected sessions (seeds 1000, 1001), their small renders, one exported dataset."""
    d = tmp_path_factory.mktemp("levr_cube")
    sessions, cameras = [], []
    for s in SEEDS:
        r = collect_episode(CollectConfig(start_wall_ns=1_800_000_000_000_000_000), s, d / f"seed_{s}.mcap")
        sessions.append(r.path)
        views = [f"--camera={v}={v}@{W}x{H}:30" for v in ("overhead", "third_person", "wrist")]
        run([BIN / "levr", "render", r.path, *views], d / f"render_{s}.log")
        cameras.append(d / f"seed_{s}.cameras.mcap")
    root = d / "dataset"
    run([BIN / "levr", "export", *sessions, *[f"--cameras={c}" for c in cameras], "--repo-id", REPO,
         "--root", root], d / "export.log")
    return {"dir": d, "sessions": sessions, "root": root}


def make_env(**kw):
    from lerobot.envs.factory import make_env as lerobot_make_env
    from lerobot.envs.factory import make_env_config
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    cfg = make_env_config("levr_cube", observation_width=W, observation_height=H, **kw)
    return cfg, lerobot_make_env(cfg, n_envs=1)["levr_cube"][0]


def test_spaces_match_the_exported_dataset(demos):
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot.envs.utils import env_to_policy_features
    from lerobot.utils.feature_utils import dataset_to_policy_features

    meta = LeRobotDatasetMetadata(REPO, root=demos["root"])
    cfg, vec = make_env()
    try:
        want = dataset_to_policy_features(meta.features)
        got = env_to_policy_features(cfg)
        assert {k: (f.type, tuple(f.shape)) for k, f in got.items()} == \
            {k: (f.type, tuple(f.shape)) for k, f in want.items()}
        assert sorted(got) == ["action", "observation.images.overhead", "observation.images.third_person",
                               "observation.images.wrist", "observation.state"]
        env = vec.envs[0]
        assert env.action_space.shape == tuple(meta.features["action"]["shape"]) == (19,)
        assert env.observation_space["agent_pos"].shape == tuple(meta.features["observation.state"]["shape"])
        for v in ("overhead", "third_person", "wrist"):
            assert env.observation_space["pixels"][v].shape == tuple(meta.features[f"observation.images.{v}"]["shape"])
        assert meta.fps == cfg.fps == env.metadata["render_fps"] == 30
        # The env's default image size is the size a default sim session is exported at.
        from lerobot.envs.factory import make_env_config

        from levr_log.render.views import scene_views

        default = make_env_config("levr_cube")
        assert {v.name: (v.height, v.width, 3) for v in scene_views()} == \
            {k.split("/")[1]: tuple(f.shape) for k, f in default.features.items() if k.startswith("pixels/")}
    finally:
        vec.close()


def test_same_seed_same_start_as_the_recorded_session(demos):
    from lerobot.datasets import LeRobotDataset

    _, vec = make_env()
    try:
        env = vec.envs[0]
        obs_a, _ = env.reset(seed=SEED)
        cube_a = env.unwrapped.core.scene.cube_p(env.unwrapped.core.backend.data.qpos).copy()
        for _ in range(3):
            env.step(obs_a["agent_pos"][list(range(7)) + list(range(30, 42))])
        obs_b, _ = env.reset(seed=SEED)
        assert np.array_equal(obs_a["agent_pos"], obs_b["agent_pos"])
        assert all(np.array_equal(obs_a["pixels"][v], obs_b["pixels"][v]) for v in obs_a["pixels"])
        obs_c, _ = env.reset(seed=SEED + 1)
        cube_c = env.unwrapped.core.scene.cube_p(env.unwrapped.core.backend.data.qpos)
        assert np.linalg.norm(cube_c - cube_a) > 1e-4  # another seed, another start
        # The start is the one collection recorded for that seed ...
        with LogFile(demos["sessions"][0]) as lf:
            recorded = json.loads(lf.metadata()[COLLECT_METADATA]["config"])["cube_start"]
        assert np.allclose(cube_a, recorded[:3], atol=1e-9)
        # ... and the robot state the dataset's first frame shows (the arm still at home).
        ds = LeRobotDataset(REPO, root=demos["root"], video_backend="pyav")
        first = ds[0]["observation.state"].numpy()
        assert np.abs(first[:7] - obs_a["agent_pos"][:7]).max() < 2e-3
    finally:
        vec.close()


def test_a_refused_action_holds_and_one_outside_the_limits_is_clipped(demos):
    """Not finite: refused and counted, and the robot does exactly what it does when the previous
    target is sent again — never a move to zeros. Outside a joint limit: clipped to it, as levr's
    LeRobot robot sends a policy's action, and counted with how far out it was."""
    _, vec_a = make_env()
    _, vec_b = make_env()
    try:
        a, b = vec_a.envs[0], vec_b.envs[0]
        obs, _ = a.reset(seed=SEED)
        b.reset(seed=SEED)
        target = obs["agent_pos"][list(range(7)) + list(range(30, 42))].copy()
        target[0] += 0.2  # a move the hold must keep following
        target[3] += 0.15
        for env in (a, b):
            env.step(target)
        nan = target.copy()
        nan[8] = np.nan
        oa, _, _, _, info = a.step(nan)
        ob, _, _, _, _ = b.step(target)
        assert np.array_equal(oa["agent_pos"], ob["agent_pos"])
        assert info["refused_actions"] == 1 and info["clipped_actions"] == 0
        assert a.unwrapped.core.counters.reasons == {"invalid": 1}
        q = oa["agent_pos"][:7]  # still moving towards the target, far from zeros
        assert abs(q[3] - target[3]) < abs(obs["agent_pos"][3] - target[3])
        assert np.abs(q).max() > 1.0
        at_limit = target.copy()
        at_limit[1] = a.action_space.high[1]
        at_limit[10] = a.action_space.low[10]
        over = at_limit.copy()
        over[1] += 0.1
        over[10] -= 0.004
        oa, _, _, _, info = a.step(over)
        ob, _, _, _, _ = b.step(at_limit)
        assert np.array_equal(oa["agent_pos"], ob["agent_pos"])
        assert info["refused_actions"] == 1 and info["clipped_actions"] == 1
        assert abs(a.unwrapped.core.counters.max_clip_rad - 0.1) < 1e-6  # the action space is float32
    finally:
        vec_a.close()
        vec_b.close()


def test_lerobot_eval_replay_reproduces_the_recorded_outcomes(demos):
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot_policy_levr_replay import make_policy_dir

    d = demos["dir"]
    policy = make_policy_dir(REPO, demos["root"], d / "replay_policy")
    meta = LeRobotDatasetMetadata(REPO, root=demos["root"])
    frames = [int(meta.episodes[i]["length"]) for i in range(meta.total_episodes)]
    log = d / "replay_episodes.jsonl"
    out = d / "eval_replay"
    run([BIN / "lerobot-eval", "--env.type=levr_cube", f"--env.observation_width={W}",
         f"--env.observation_height={H}", f"--env.episode_length={max(frames) + 15}", f"--env.episode_log={log}",
         f"--policy.path={policy}", "--eval.n_episodes=2", "--eval.batch_size=1", f"--seed={SEED}",
         f"--output_dir={out}"], d / "eval_replay.log")
    info = json.loads((out / "eval_info.json").read_text())
    successes = info["per_task"][0]["metrics"]["successes"]  # in episode order: seeds 1000, 1001
    episodes = [json.loads(line) for line in log.read_text().splitlines()]
    assert [e["seed"] for e in episodes] == list(SEEDS)
    recorded = [recorded_outcome(s) for s in demos["sessions"]]
    assert [e["outcome"] for e in episodes] == [kind for kind, _ in recorded]
    assert successes == [kind == "success" for kind, _ in recorded]
    assert info["overall"]["pc_success"] == 100.0 * np.mean(successes)
    # The recorded actions were all accepted as they are: none refused, none outside a limit.
    assert all(e["refused_actions"] == 0 and e["clipped_actions"] == 0 for e in episodes)
    scene = SimBackend().cube_scene()
    for e, (_, qpos) in zip(episodes, recorded, strict=True):  # how close the replay came, for the log
        print(f"seed {e['seed']}: {e['outcome']} ({e['reason']}); cube final {np.round(e['cube_final_m'], 4)} m, "
              f"recorded {np.round(scene.cube_p(qpos), 4)} m")


def test_lerobot_eval_runs_a_trained_act_to_the_end(demos):
    d = demos["dir"]
    run([BIN / "lerobot-train", f"--dataset.repo_id={REPO}", f"--dataset.root={demos['root']}",
         "--dataset.video_backend=pyav", "--policy.type=act", "--policy.device=cpu",
         "--policy.pretrained_backbone_weights=null", "--policy.push_to_hub=false", "--policy.chunk_size=10",
         "--policy.n_action_steps=10", *SMALL_ACT, "--steps=2", "--batch_size=2", "--num_workers=0",
         f"--output_dir={d / 'train'}", "--wandb.enable=false", "--save_freq=2"], d / "train.log", cwd=d)
    checkpoint = d / "train" / "checkpoints" / "last" / "pretrained_model"
    out = d / "eval_act"
    log = d / "act_episodes.jsonl"
    run([BIN / "lerobot-eval", "--env.type=levr_cube", f"--env.observation_width={W}",
         f"--env.observation_height={H}", "--env.episode_length=20", f"--env.episode_log={log}",
         f"--policy.path={checkpoint}", "--eval.n_episodes=1", "--eval.batch_size=1", f"--seed={SEED}",
         f"--output_dir={out}"], d / "eval_act.log")
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert 0.0 <= info["overall"]["pc_success"] <= 100.0
    (episode,) = [json.loads(line) for line in log.read_text().splitlines()]
    assert episode["seed"] == SEED and episode["steps"] == 20
    # An untrained policy's targets may leave the joint limits: clipped to them, never a crash.
    assert episode["refused_actions"] == 0 and 0 <= episode["clipped_actions"] <= 20


def test_state_only_path_with_the_cube_pose_trains_and_evaluates(demos):
    """`levr export --state-only --environment-state` and the env with `cameras=false
    environment_state=true` are one schema; an ACT trained on it (no images: the cube's pose is its
    ENV input) runs in `lerobot-eval` without a frame rendered for the policy."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.envs.utils import env_to_policy_features
    from lerobot.utils.feature_utils import dataset_to_policy_features

    d = demos["dir"]
    root, repo = d / "state_dataset", "local/levr_cube_state"
    run([BIN / "levr", "export", *demos["sessions"], "--state-only", "--environment-state", "--repo-id", repo,
         "--root", root], d / "export_state.log")
    meta = LeRobotDatasetMetadata(repo, root=root)
    cfg, vec = make_env(cameras=False, environment_state=True)
    try:
        got, want = env_to_policy_features(cfg), dataset_to_policy_features(meta.features)
        assert {k: (f.type, tuple(f.shape)) for k, f in got.items()} == \
            {k: (f.type, tuple(f.shape)) for k, f in want.items()}
        assert sorted(got) == ["action", "observation.environment_state", "observation.state"]
        env = vec.envs[0]
        obs, _ = env.reset(seed=SEED)
        assert "pixels" not in obs and env.unwrapped.core.last_images == {}
        first = LeRobotDataset(repo, root=root)[0]["observation.environment_state"].numpy()
        assert np.allclose(obs["environment_state"], first, atol=1e-4)  # the seed's cube, where the data has it
        assert env.render().shape == (H, W, 3)  # a look for a video, drawn only when asked
    finally:
        vec.close()
    run([BIN / "lerobot-train", f"--dataset.repo_id={repo}", f"--dataset.root={root}", "--policy.type=act",
         "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.chunk_size=10", "--policy.n_action_steps=10",
         *SMALL_ACT, "--steps=2", "--batch_size=2", "--num_workers=0", f"--output_dir={d / 'train_state'}",
         "--wandb.enable=false", "--save_freq=2"], d / "train_state.log", cwd=d)
    out, log = d / "eval_state", d / "state_episodes.jsonl"
    run([BIN / "lerobot-eval", "--env.type=levr_cube", "--env.cameras=false", "--env.environment_state=true",
         f"--env.observation_width={W}", f"--env.observation_height={H}", "--env.episode_length=20",
         f"--env.episode_log={log}", f"--policy.path={d / 'train_state' / 'checkpoints' / 'last' / 'pretrained_model'}",
         "--eval.n_episodes=1", "--eval.batch_size=1", f"--seed={SEED}", f"--output_dir={out}"], d / "eval_state.log")
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 1
    (episode,) = [json.loads(line) for line in log.read_text().splitlines()]
    assert episode["seed"] == SEED and episode["steps"] == 20


def test_replay_policy_plays_episode_k_on_its_kth_reset(demos, capsys):
    import torch
    from lerobot.policies.factory import get_policy_class
    from lerobot_policy_levr_replay import make_policy_dir
    from lerobot_policy_levr_replay.modeling_levr_replay import dataset_episodes

    d = demos["dir"]
    path = make_policy_dir(REPO, demos["root"], d / "replay_unit", first_episode=0)
    policy = get_policy_class("levr_replay").from_pretrained(path)
    episodes = dataset_episodes(REPO, str(demos["root"]))
    obs = {"observation.state": torch.zeros(1, 54)}
    for k in range(2):
        policy.reset()
        got = np.stack([policy.select_action(obs)[0].numpy() for _ in range(len(episodes[k]) + 2)])
        assert np.array_equal(got[: len(episodes[k])], episodes[k])
        assert np.array_equal(got[-1], episodes[k][-1])  # the last action held after the episode
    policy.reset()
    with pytest.raises(ValueError, match="has 2 episodes"):
        policy.select_action(obs)
    # `python -m lerobot_policy_levr_replay` on a missing dataset: one sentence, exit 2, nothing written.
    from lerobot_policy_levr_replay.__main__ import main

    assert main(["--repo-id", REPO, "--root", str(d / "nowhere"), "--out", str(d / "nowhere_policy")]) == 2
    err = capsys.readouterr().err
    assert "no LeRobot dataset there" in err and "Traceback" not in err and not (d / "nowhere_policy").exists()


def test_another_embodiment_gets_its_own_features_and_an_end():
    """SO-101 (5 arm joints + a gripper): the features follow its joints, and an episode that never
    succeeds ends at `episode_length` as a failure."""
    from levr_log.embodiment import load_embodiment
    from levr_log.export.presets import preset

    robot = load_embodiment("so101")
    cfg, vec = make_env(embodiment="so101", episode_length=5)
    try:
        env = vec.envs[0]
        assert cfg.features["action"].shape == env.action_space.shape == (6,)
        assert cfg.features["agent_pos"].shape == (len(preset("levr", robot).state_names),) == (28,)
        obs, _ = env.reset(seed=3)
        hold = np.concatenate([obs["agent_pos"][:5], obs["agent_pos"][26:27]])
        for k in range(5):
            obs, reward, terminated, truncated, info = env.step(hold)
            assert terminated == (k == 4) and reward == 0.0
        assert info["is_success"] is False and info["refused_actions"] == 0
        assert env.unwrapped.core.watch.outcome.reason.startswith("time limit")
    finally:
        vec.close()
