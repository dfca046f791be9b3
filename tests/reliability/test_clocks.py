"""A wall-clock step during capture (NTP, a user setting the date): the wall clock is read once at
session start (SessionClock) and every log and publish time after that comes from the monotonic
clock, so the file's times stay monotonic and evenly spaced through the step, while each raw line's
`recv_wall_ns` shows the step for whoever wants to see it. Export aligns on those log/publish times
(levr_log/export/streams.py), so its alignment cannot see the step either.

Devices that vanish are covered elsewhere: a Quest that disconnects and reconnects mid-session
(tests/capture/test_capture_cli.py::test_sigterm_finishes_the_file_through_quest_reconnects), a
robot server that restarts under capture (tests/capture/test_robot_state.py::
test_keeps_going_when_the_server_restarts) and one that goes away mid-teleop (tests/live/
test_teleop.py::test_robot_going_away_holds_and_keeps_recording)."""

from __future__ import annotations

import threading
import time

import numpy as np

from levr_log.capture.quest.server import QuestServerConfig
from levr_log.capture.session import Capture, CaptureConfig
from levr_log.capture.sim_quest.motion import orange_cube
from levr_log.capture.sim_quest.stream import SimQuestConfig, stream_motion
from levr_log.log import SessionReader, topics

HOUR_NS = 3600 * 10**9


def test_a_wall_clock_step_leaves_log_times_monotonic(tmp_path, monkeypatch):
    real_time_ns, real_time = time.time_ns, time.time
    offset = {"ns": 0}
    monkeypatch.setattr(time, "time_ns", lambda: real_time_ns() + offset["ns"])
    monkeypatch.setattr(time, "time", lambda: real_time() + offset["ns"] / 1e9)
    out = tmp_path / "s.mcap"
    cap = Capture(CaptureConfig(out=out, quest=QuestServerConfig(tcp_port=0, udp_port=None))).open().start()
    wall_origin = cap.clock.wall_origin_ns

    def steps() -> None:
        time.sleep(0.6)
        offset["ns"] = -HOUR_NS  # back an hour
        time.sleep(0.6)
        offset["ns"] = +2 * HOUR_NS  # then forward two

    stepper = threading.Thread(target=steps)
    stepper.start()
    try:
        stream_motion(SimQuestConfig(port=cap.quest.tcp_address[1], rate_hz=70.0), orange_cube(), 2.0)
    finally:
        stepper.join()
        cap.stop("test over")
    with SessionReader([out]) as r:
        raws = [(m.log_time_ns, m.publish_time_ns, m.msg.recv_wall_ns, m.msg.recv_mono_ns)
                for m in r.messages([topics.VR_RAW])]
        hands = [m.log_time_ns for m in r.messages([topics.VR_RIGHT_HAND])]
    log, pub, wall, mono = (np.array(c, dtype=np.int64) for c in zip(*raws, strict=True))
    assert len(log) > 200
    # The step happened, and the raw lines saw it ...
    assert (np.diff(wall) < -HOUR_NS // 2).any() and (np.diff(wall) > HOUR_NS).any()
    # ... but no log time did: monotonic, no gap beyond a scheduling hiccup, all inside the session.
    for t in (log, pub, np.array(hands)):
        assert (np.diff(t) >= 0).all()
        assert np.diff(t).max() < 10**9
    assert np.array_equal(log, cap.clock.to_log_ns(mono))  # log time = session clock of the monotonic read
    assert wall_origin <= log[0] and log[-1] - wall_origin < 60 * 10**9
