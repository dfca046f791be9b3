"""Replay into MuJoCo: reproduces the commanded trajectory, renders the right frames, logs a session."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from levr_log.errors import UserError
from levr_log.log import SessionReader, topics
from levr_log.replay import load_actions, replay_mujoco
from levr_log.replay.mujoco import FPS, frame_ticks
from levr_log.replay.video import count_frames
from tests.fixtures.sessions import build_session

LEVR = [sys.executable, "-m", "levr_log.cli"]


def test_replay_reproduces_the_commanded_trajectory(quest_session):
    session, derived = quest_session
    actions = load_actions(session, derived)
    assert len(actions) == 140 and actions.has_hand
    r = replay_mujoco(actions)
    assert r.playback_s == pytest.approx(actions.duration_s + 0.5, abs=2e-3)
    # Stated bounds. The joints follow the 1 kHz setpoints within 5 mrad (arm) and 0.15 rad (hand,
    # contacts included); end to end, the reference Ruckig limits (1.5 rad/s, 4 rad/s², 8 rad/s³)
    # make the arm lag fast operator motion by up to ~0.15 rad, RMS below 0.1 rad.
    arm_servo_rms, arm_servo_max = r.servo.group("fer_")
    hand_servo_rms, hand_servo_max = r.servo.group("right_hand_")
    assert arm_servo_max < 5e-3 and hand_servo_max < 0.15
    arm_rms, arm_max = r.tracking.group("fer_")
    assert arm_rms < 0.1 and arm_max < 0.2
    assert r.tracking.samples == round(actions.duration_s * 1000)


def test_smooth_actions_are_tracked_closely(tmp_path):
    session = build_session(tmp_path / "s.mcap", seconds=2.0, retarget=True, arm_state_hz=0, hand_state_hz=0)
    r = replay_mujoco(load_actions(session))
    assert r.tracking.group("fer_")[0] < 0.03  # 0.15 rad, 0.2 Hz sines: well inside the limits


def test_replay_is_deterministic(quest_session):
    session, derived = quest_session
    a = replay_mujoco(load_actions(session, derived))
    b = replay_mujoco(load_actions(session, derived))
    np.testing.assert_array_equal(a.tracking.rms_rad, b.tracking.rms_rad)


def test_actions_outside_the_limits_play_nothing(tmp_path, quest_session):
    session, derived = quest_session
    actions = load_actions(session, derived)
    actions.q_arm[10, 3] = 0.5  # fer_joint4 must stay below -0.0698
    with pytest.raises(UserError, match="leave the limits of fer_joint4"):
        replay_mujoco(actions)


@pytest.mark.slow
def test_rendered_video_and_replay_log(tmp_path, quest_session):
    session, derived = quest_session
    video, log = tmp_path / "replay.mp4", tmp_path / "replay.mcap"
    r = subprocess.run([*LEVR, "replay", str(session), "--retargeted", str(derived), "--to", "mujoco",
                        "--render", str(video), "--log", str(log)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    playback_ms = round((load_actions(session, derived).duration_s + 0.5) * 1000)
    expected = math.floor(playback_ms * FPS / 1000 + 1e-9) + 1
    assert expected == len(frame_ticks(playback_ms, FPS, 1e-3)) == 75  # 2.486 s at 30 fps, both ends
    assert count_frames(video) == expected
    assert f"({expected} frames" in r.stdout
    with SessionReader([log]) as rd:
        counts = {t: sum(1 for _ in rd.messages([t])) for t in rd.topics}
        meta = rd.files[0].metadata()["levr.session"]
    assert meta["kind"] == "replay" and meta["replay_of"].endswith("session.retarget.mcap")
    # The log keeps the whole scene every tick; its frames are drawn from it (`levr render`), and
    # are the same frames as the video's: one per 1/30 s of the replay's (simulated) timeline.
    assert not any(t.startswith("/camera/") for t in counts)
    assert counts[topics.SIM_STATE] == counts[topics.ROBOT_ARM_STATE] == playback_ms + 1  # 1 kHz, both ends
    from levr_log.render import render_session

    frames = render_session(log, None, tmp_path / "replay.cameras.mcap").frames
    assert frames == {"overhead": expected, "third_person": expected, "wrist": expected}
    assert counts[topics.ROBOT_ARM_COMMAND] == counts[topics.RETARGET_ARM] == 140
    assert topics.ROBOT_DESCRIPTION in counts


def test_replay_log_is_deterministic(tmp_path, quest_session):
    session, derived = quest_session
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    for out in (a, b):
        replay_mujoco(load_actions(session, derived), log=out, cameras=("overhead",))
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize(("args", "message"), [
    (["missing.mcap"], "missing.mcap: no such file"),
    (["{session}"], "no /retarget/arm messages to replay; run `levr retarget` first"),
    (["{session}", "--retargeted", "{derived}", "--to", "moon"], "--to takes mujoco or robot, not 'moon'"),
    (["{session}", "--retargeted", "{derived}", "--speed", "0"], "--speed must be above 0"),
    (["{session}", "--retargeted", "{derived}", "--cameras", "nope", "--render", "x.mp4"], "the scene has no camera 'nope'"),
    (["{session}", "--retargeted", "{derived}", "--to", "robot", "--render", "x.mp4"], "--render works with --to mujoco only"),
])
def test_cli_errors_are_one_sentence(tmp_path, quest_session, args, message):
    session, derived = quest_session
    argv = [a.format(session=session, derived=derived) for a in args]
    r = subprocess.run([*LEVR, "replay", *argv], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
