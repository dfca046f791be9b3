"""Devices that stop mid-session: the session goes on, says so in an event, and loses nothing it recorded.

Covered elsewhere: a Quest that disconnects and reconnects (tests/capture/test_capture_cli.py::
test_sigterm_finishes_the_file_through_quest_reconnects), a robot server that restarts under capture
(tests/capture/test_robot_state.py::test_keeps_going_when_the_server_restarts), a robot that goes away
mid-teleop (tests/live/test_teleop.py::test_robot_going_away_holds_and_keeps_recording) and a retargeting
process that dies (same file). Here: a camera whose file ends mid-capture, and a robot server that stops
and is started again on the same port mid-teleop.
"""

from __future__ import annotations

import socket

import numpy as np

from levr_log.capture.cameras import parse_camera_spec
from levr_log.capture.quest.protocol import format_landmarks_line, format_wrist_line
from levr_log.capture.quest.server import QuestServerConfig
from levr_log.capture.session import Capture, CaptureConfig
from levr_log.capture.sim_quest.motion import orange_cube
from levr_log.log import SessionReader, topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.robot import build_server
from tests.capture.test_cameras import _write_video
from tests.fixtures.sessions import noisy_frame
from tests.fixtures.wait import wait_until
from tests.live.helpers import assert_accounted, kept_frames, positions, read, run_live

UPDATE = (format_wrist_line("right", np.array([0.1, 1.2, 0.3]), np.array([0.0, 0.0, 0.0, 1.0])) + b"\n"
          + format_landmarks_line("right", np.full(63, 0.01)))


def test_a_camera_whose_file_ends_leaves_the_capture_recording(tmp_path):
    clip = tmp_path / "clip.mkv"
    _write_video(clip, [noisy_frame("c", k, h=48, w=64) for k in range(8)], fps=15)
    cfg = CaptureConfig(out=tmp_path / "s.mcap", quest=QuestServerConfig(tcp_port=0, udp_port=0),
                        cameras=[parse_camera_spec(f"side=file:{clip}")])
    cap = Capture(cfg).open().start()
    try:
        assert wait_until(lambda: all(r.finished.is_set() for r in cap.cameras), timeout_s=60)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # the Quest goes on after the camera
            for _ in range(5):
                s.sendto(UPDATE, cap.quest.udp_address)
        assert wait_until(lambda: cap.quest.counters().get("vr/packets/right", 0) >= 5)
    finally:
        summary = cap.stop("test over")
    c = summary.counters
    assert c["camera/side/frames"] + c["camera/side/dropped"] == 8 and c["camera/side/frames"] > 0
    with SessionReader([tmp_path / "s.mcap"]) as r:
        images = [m.log_time_ns for m in r.messages([topics.camera_image("side")])]
        hands = [m.log_time_ns for m in r.messages([topics.VR_RIGHT_HAND])]
        events = [(m.msg.kind, m.msg.text, m.msg.source) for m in r.messages([topics.SESSION_EVENTS])]
    assert len(images) == c["camera/side/frames"]  # every frame the camera gave is in the file
    assert (pb.SessionEvent.NOTE, "camera source ended", "camera/side") in events
    assert len(hands) == 5 and min(hands) > max(images)  # recorded after the camera had ended
    assert events[-1][0] == pb.SessionEvent.SESSION_STOP


def test_a_robot_server_restarted_mid_teleop(tmp_path):
    """Documented behaviour (levr_log/live/teleop.py): a lost robot gets no command for that frame and is
    retried once a second; the restarted server holds its own pose until then, and teleop resumes on it."""
    server = build_server("sim", port=0).start()
    port = server.port
    box: dict = {}

    def restart(teleop):
        assert wait_until(lambda: teleop.counters["sent"] >= 20)
        server.close()
        box["at_loss"] = dict(teleop.counters)
        box["new"] = build_server("sim", port=port).start()
        box["at_restart"] = dict(teleop.counters)

    try:
        run = run_live(tmp_path / "restart.mcap", port, orange_cube(), seconds=5.0, during=restart)
    finally:
        if "new" in box:
            box["new"].close()
    c = run.summary.counters
    assert_accounted(c, 350)
    assert c["failed/robot"] > 0
    assert c["sent"] > box["at_restart"]["sent"] + 10, "teleop went on with the restarted server"
    errors = [m.text for _, m in read(run.out, topics.SESSION_EVENTS) if m.kind == pb.SessionEvent.ERROR]
    assert any(e.startswith("robot: ") for e in errors)
    # Nothing recorded is lost: every tracking frame is in the file, retargeted or skipped as late.
    assert len(read(run.out, topics.VR_RIGHT_HAND)) == 350
    assert len(read(run.out, topics.RETARGET_ARM)) == len(kept_frames(run.out)) == 350 - c.get("skipped/late", 0)
    sent = positions(run.out, topics.ROBOT_ARM_COMMAND)
    assert len(sent) == c["sent"] and not (sent == 0).all(axis=1).any()  # never an all-zero command
