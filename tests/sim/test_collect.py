"""Lockstep collection: the stand-in's orange-cube demonstration through the real receive,
retarget and control path on simulation time, judged by the scene."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import mujoco
import numpy as np
import pytest

from levr_log.live.outcome import OutcomeTap, scene_of
from levr_log.log import LogFile, topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.robot.backends.sim import SimBackend, SimConfig
from levr_log.robot.backends.sim.task import cube_start
from levr_log.sim.collect import (
    COLLECT_METADATA,
    MAX_WAIT_S,
    CollectConfig,
    WaitingOperator,
    collect,
    collect_episode,
    episode_name,
)

_EV = pb.SessionEvent
START_WALL_NS = 1_800_000_000_000_000_000


def _events(path: Path) -> list[tuple[int, int, str, str]]:
    with LogFile(path) as lf:
        return [(m.log_time_ns, m.msg.kind, m.msg.text, m.msg.source) for m in lf.messages([topics.SESSION_EVENTS])]


@pytest.fixture(scope="module")
def episode(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("collect") / episode_name(0)  # the name is in the file
    r = collect_episode(CollectConfig(start_wall_ns=START_WALL_NS), 0, out)
    assert r.path == out and out.exists() and not list(out.parent.glob(".*.partial"))
    return out


def test_the_seeded_demonstration_puts_the_cube_in_the_bin(episode: Path):
    ev = _events(episode)
    kinds = [k for _, k, _, _ in ev]
    assert kinds.count(_EV.SUCCESS) == 1 and _EV.FAILURE not in kinds
    t_success = next(t for t, k, _, _ in ev if k == _EV.SUCCESS)
    t_start = next(t for t, k, _, _ in ev if k == _EV.EPISODE_START)
    t_end = next(t for t, k, _, _ in ev if k == _EV.EPISODE_END)
    assert t_start < t_success < t_end  # the outcome falls inside the episode export reads
    with LogFile(episode) as lf:
        meta = json.loads(lf.metadata()[COLLECT_METADATA]["result"])
        assert meta["outcome"] == "success" and meta["counters"]["sent"] == meta["frames"]
        # The operator waited for the robot at each of the motion's four waits, and it got there.
        assert len(meta["operator_waited_s"]) == 4 and all(0 < w < MAX_WAIT_S for w in meta["operator_waited_s"])
        # The cube really is in the bin at the end, by the logged state, and it started where the seed says.
        states = list(lf.messages([topics.SIM_STATE]))
        scene = SimBackend(SimConfig()).cube_scene()
        first, last = np.array(states[0].msg.qpos), np.array(states[-1].msg.qpos)
        assert np.allclose(first[scene.cube_qadr : scene.cube_qadr + 7], cube_start(scene, 0), atol=1e-3)
        assert scene.in_bin(scene.cube_p(last))
        # Every sim tick is logged (cameras are drawn from them), with the raw Quest lines before retargeting.
        ticks = [m.msg.tick for m in states]
        assert np.all(np.diff(ticks) == 1)
        assert set(lf.topics) >= {topics.VR_RAW, topics.VR_RIGHT_HAND, topics.RETARGET_ARM, topics.ROBOT_ARM_COMMAND,
                             topics.ROBOT_ARM_STATE, topics.ROBOT_HAND_STATE}


def _latest(t: np.ndarray, q: np.ndarray, at: np.ndarray) -> np.ndarray:
    return q[np.searchsorted(t, at, side="right") - 1]


def test_the_robot_is_where_the_action_said_a_frame_later(episode: Path):
    # The must-show of "the action is what the robot does": the arm targets on a 30 fps grid (as
    # export samples them) against the measured arm one frame later. Before FOLLOW the robot planned
    # to rest at every target and trailed by p95 0.48 rad.
    with LogFile(episode) as lf:
        ta = np.array([m.log_time_ns for m in lf.messages([topics.RETARGET_ARM])])
        qa = np.array([list(m.msg.position) for m in lf.messages([topics.RETARGET_ARM])])
        ts = np.array([m.log_time_ns for m in lf.messages([topics.ROBOT_ARM_STATE])])
        qs = np.array([list(m.msg.position) for m in lf.messages([topics.ROBOT_ARM_STATE])])
    frame = round(1e9 / 30)
    grid = np.arange(ta[0], ta[-1] - frame, frame)
    err = np.abs(_latest(ta, qa, grid) - _latest(ts, qs, grid + frame)).max(axis=1)
    assert np.percentile(err, 95) <= 0.05 and err.max() <= 0.15


def test_replay_tracks_the_recorded_actions(episode: Path):
    from levr_log.replay.actions import load_actions
    from levr_log.replay.mujoco import replay_mujoco

    actions = load_actions(episode)
    assert actions.dq_arm is not None  # the limited path's velocities came along
    result = replay_mujoco(actions)
    rms, _ = result.tracking.group(result.arm_joints)
    assert rms <= 0.05  # was 0.15-0.16 rad when every action was reached at rest


def test_same_seed_same_bytes_even_beside_cpu_hogs(episode: Path, tmp_path: Path):
    # Niced, so they take CPU from the threads' hand-offs without starving the run itself (the episode
    # took 8 s beside them here). They stop after 20 s, so a slow machine's run is loaded where it
    # matters (the start, the reach, the grasp) without its ~1700 hand-offs each waiting out a slice.
    hogs = [subprocess.Popen([sys.executable, "-c", "import os; os.nice(10)\nwhile True: pass"]) for _ in range(2)]

    def stop_hogs() -> None:
        for h in hogs:
            h.kill()
            h.wait()

    timer = threading.Timer(20.0, stop_hogs)
    timer.start()
    try:
        again = collect_episode(CollectConfig(start_wall_ns=START_WALL_NS), 0, tmp_path / episode_name(0))
    finally:
        timer.cancel()
        stop_hogs()
    assert again.path.read_bytes() == episode.read_bytes()


def test_two_workers_give_each_seed_the_file_one_process_gives(episode: Path, tmp_path: Path):
    seen = []
    results = collect(CollectConfig(start_wall_ns=START_WALL_NS), [1, 0], tmp_path, on_episode=seen.append, workers=2)
    assert [r.seed for r in results] == [r.seed for r in seen] == [1, 0]  # reported in the order asked
    assert (tmp_path / episode_name(0)).read_bytes() == episode.read_bytes()
    assert results[0].path == tmp_path / episode_name(1) and results[0].path.stat().st_size > 0


def test_cli_collects_and_refuses_to_overwrite(tmp_path: Path):
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    run = lambda *a: subprocess.run([sys.executable, "-m", "levr_log.cli", "collect", *a],  # noqa: E731
                                    capture_output=True, text=True, timeout=600, env=env)
    r = run("--out", str(tmp_path), "--episodes", "1", "--seed", "5", "--json")
    assert r.returncode == 0, r.stderr
    line = json.loads(r.stdout.strip().splitlines()[-1])
    assert line["seed"] == 5 and line["outcome"] in ("success", "failure") and Path(line["path"]).exists()
    again = run("--out", str(tmp_path), "--episodes", "2", "--seed", "4")
    assert again.returncode != 0 and "Traceback" not in again.stderr
    assert "episode_00005.mcap already exists" in again.stderr
    assert not (tmp_path / "episode_00004.mcap").exists()  # refused before anything ran


def test_live_outcome_tap_records_one_verdict_from_the_sim_state():
    b = SimBackend(SimConfig())
    b.start()
    scene = scene_of(b.scene_xml())
    assert scene is not None
    put: list = []
    seen: list = []
    tap = OutcomeTap(scene, lambda *a: put.append(a), lambda *a: seen.append(a[0]))
    m, d = b.model, b.data
    pose = scene.cube_home.copy()
    pose[:2] = (scene.bin_lo + scene.bin_hi) / 2
    pose[2] = scene.bin_top_z + 0.03
    d.qpos[scene.cube_qadr : scene.cube_qadr + 7] = pose
    for i in range(2000):
        mujoco.mj_step(m, d)
        tap(topics.SIM_STATE, pb.SimState(tick=i, sim_time_ns=round(d.time * 1e9), qpos=d.qpos.tolist()), 10_000 + i)
    assert len(seen) == 2000  # every message still reaches the teleop tap behind it
    assert len(put) == 1
    topic, ev, mono = put[0]
    assert topic == topics.SESSION_EVENTS and ev.kind == _EV.SUCCESS and ev.source == "sim" and mono > 10_000 + 500
    assert scene_of("<mujoco><worldbody/></mujoco>") is None  # a scene without the task: no verdicts


def shown(op: WaitingOperator, robot_there) -> list[float]:
    """The script times of the frames an operator shows, `robot_there(k)` after frame k."""
    out, k = [], 0
    while not op.done:
        out.append(op.t_s)
        op.advance(robot_there(k))
        k += 1
    return out


def test_the_operator_holds_at_a_wait_until_the_robot_is_there_and_no_longer_than_allowed():
    script = [j / 10 for j in range(10)]  # 1 s at 10 Hz, a wait at 0.5 s
    assert shown(WaitingOperator((0.5,), 1.0, 10.0, 0.3), lambda k: True) == pytest.approx(script)
    op = WaitingOperator((0.5,), 1.0, 10.0, 0.3)
    assert shown(op, lambda k: k >= 7) == pytest.approx(script[:6] + [0.5, 0.5] + script[6:])
    assert op.waited_s == pytest.approx([0.2])
    op = WaitingOperator((0.5,), 1.0, 10.0, 0.3)  # a robot that never gets there costs the limit only
    assert shown(op, lambda k: False) == pytest.approx(script[:6] + [0.5] * 3 + script[6:])
    assert op.waited_s == pytest.approx([0.3])
    # A wait between two frames holds at the first frame past it; several waits, each once.
    op = WaitingOperator((0.25, 0.71), 1.0, 10.0, 1.0)
    t = shown(op, lambda k: k % 2 == 0)
    assert t.count(0.3) == 2 and t.count(0.8) == 2 and len(t) == 12 and len(op.waited_s) == 2


def test_a_failed_attempt_exports_as_a_failure(tmp_path: Path, monkeypatch):
    """The operator reaches 30 cm beside the cube: no grasp, FAILURE at the time limit — seconds after
    the episode (the teleoperated part) ended — and the episode still exports, with that outcome."""
    import levr_log.sim.collect as C
    from levr_log.capture.sim_quest.motion import pick_cube
    from levr_log.export.run import ExportRequest, export

    monkeypatch.setattr(C, "pick_cube", lambda **kw: pick_cube(**{**kw, "cube_offset_m": (0.0, -0.3)}))
    r = collect_episode(CollectConfig(), 2, tmp_path / "miss.mcap")
    assert r.outcome.kind == "failure" and "time limit" in r.outcome.reason
    ev = _events(r.path)
    t_end = next(t for t, k, _, _ in ev if k == _EV.EPISODE_END)
    t_fail = next(t for t, k, _, _ in ev if k == _EV.FAILURE)
    assert t_fail > t_end + 2e9
    res = export(ExportRequest([r.path], repo_id="local/miss", root=tmp_path / "ds"))
    assert [e.outcome for e in res.episodes] == ["failure"]


@pytest.mark.parametrize("control", ["path", "limited"])
def test_the_env_plays_actions_as_the_path_the_robot_followed(episode: Path, control: str):
    # The recorded demonstration's actions on the export's 30 fps grid, played into `levr_cube`:
    # with `path` control the arm is at each action a step later, as it was when recorded; with
    # `limited` (each action a target reached at rest) it trails them — the control for the first.
    from levr_log.sim.env import CubeEnv, CubeEnvConfig

    with LogFile(episode) as lf:
        ta = np.array([m.log_time_ns for m in lf.messages([topics.RETARGET_ARM])])
        qa = np.array([list(m.msg.position) for m in lf.messages([topics.RETARGET_ARM])])
        th = np.array([m.log_time_ns for m in lf.messages([topics.RETARGET_HAND])])
        qh = np.array([list(m.msg.position) for m in lf.messages([topics.RETARGET_HAND])])
    grid = np.arange(ta[0], ta[0] + 8_000_000_000, round(1e9 / 30))
    actions = np.concatenate([_latest(ta, qa, grid), _latest(th, qh, grid)], axis=1)
    env = CubeEnv(CubeEnvConfig(cameras=False, control=control))
    try:
        env.reset(0)
        arm = np.array([env.step(a).state[:7] for a in actions])
    finally:
        env.close()
    err = np.abs(actions[:-1, :7] - arm[:-1]).max(axis=1)  # the state after step t, against action t
    if control == "path":
        assert np.percentile(err, 95) <= 0.05
    else:
        assert np.percentile(err, 95) > 0.1
