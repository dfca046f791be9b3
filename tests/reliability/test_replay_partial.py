"""`levr replay --render out.mp4 --log out.mcap` stopped before its end (SIGKILL, Ctrl-C) leaves its video and
log as `.NAME.partial` only: an MP4 cut short still plays up to the cut, so under its final name it would look
finished. Run to the end, both are renamed and no .partial is left."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest

from levr_log.replay import load_actions, replay_mujoco
from levr_log.replay.video import count_frames
from tests.fixtures.sessions import build_session
from tests.reliability.crash_campaign import ENV, LEVR


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return build_session(tmp_path_factory.mktemp("rp") / "s.mcap", seconds=1.0, retarget=True, arm_state_hz=0,
                         hand_state_hz=0)


def _partials(d):
    return sorted(p.name for p in d.iterdir() if p.name.endswith(".partial"))


def test_an_interrupted_replay_publishes_neither_video_nor_log(session, tmp_path):
    video, log = tmp_path / "r.mp4", tmp_path / "r.mcap"

    def interrupt(k: int, _n: int) -> None:
        if k >= 1000:  # one second into the replay, as Ctrl-C would
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        replay_mujoco(load_actions(session), render=video, cameras=("overhead",), log=log, progress=interrupt)
    assert not video.exists() and not log.exists()
    assert _partials(tmp_path) == [".r.mcap.partial", ".r.mp4.partial"]
    drawn = count_frames(tmp_path / ".r.mp4.partial")  # what was drawn before the interrupt is there to look at

    r = replay_mujoco(load_actions(session), render=video, cameras=("overhead",), log=tmp_path / "r2.mcap")
    assert count_frames(video) == r.video_frames > drawn > 0 and (tmp_path / "r2.mcap").exists()
    assert _partials(tmp_path) == [".r.mcap.partial"]  # the finished run left none of its own


def test_a_killed_replay_leaves_only_a_partial_video(session, tmp_path):
    video = tmp_path / "r.mp4"
    partial = tmp_path / ".r.mp4.partial"
    p = subprocess.Popen([*LEVR, "replay", str(session), "--to", "mujoco", "--cameras", "overhead",
                          "--render", str(video)], env=ENV, stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        end = time.monotonic() + 300
        # Killed once the video is open (FFmpeg buffers the frames, so the file's size says little).
        while p.poll() is None and time.monotonic() < end and not partial.exists():
            time.sleep(0.01)
        assert p.poll() is None, f"the replay ended before it could be killed: {p.stderr.read()[-500:]}"
        p.send_signal(signal.SIGKILL)
        p.wait(60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stderr.close()
    assert not video.exists() and partial.exists()
