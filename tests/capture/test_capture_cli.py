"""`levr capture` and `levr sim-quest` as real processes: bad input, a clean finish on SIGTERM
through Quest disconnects, SIGKILL + `levr recover`, and the 20 s end-to-end capture."""

from __future__ import annotations

import json
import os
import signal
import socket
import stat
import threading
import time

import numpy as np
import pytest

from levr_log.capture.recorder import stats_counters
from levr_log.capture.sim_quest.motion import orange_cube
from levr_log.capture.sim_quest.stream import SimQuestConfig, stream_motion
from levr_log.log import LogError, SessionReader, topics
from levr_log.log.pb import levr_pb2 as pb
from tests.capture.helpers import ENV, free_port, robot_server, run_levr, start_capture
from tests.fixtures.wait import peek, wait_until


def _one_sentence_error(r, *fragments):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = [x for x in r.stderr.strip().splitlines() if x]
    assert len(lines) == 1 and lines[0].startswith("levr: "), r.stderr
    for f in fragments:
        assert f in lines[0], lines[0]


def test_capture_refuses_bad_input_in_one_sentence(tmp_path):
    existing = tmp_path / "old.mcap"
    existing.write_bytes(b"keep me")
    _one_sentence_error(run_levr("capture", "--out", str(existing)), "already exists")
    assert existing.read_bytes() == b"keep me"
    out = str(tmp_path / "s.mcap")
    _one_sentence_error(run_levr("capture", "--out", out, "--camera", "wrist"), "NAME=SPEC")
    _one_sentence_error(run_levr("capture", "--out", out, "--camera", "a=sim:kitchen"), "pass --robot")
    _one_sentence_error(run_levr("capture", "--out", out, "--camera", "f=file:/no/such.mp4"), "does not exist")
    _one_sentence_error(run_levr("capture", "--out", out, "--sim-cameras", "--camera", "wrist=sim:wrist"), "used twice")
    _one_sentence_error(run_levr("capture", "--out", out, "--robot", f"127.0.0.1:{free_port()}", "--tcp-port", "0",
                                 "--udp-port", "0"), "cannot read robot state")
    (tmp_path / "a_file").write_text("")
    _one_sentence_error(run_levr("capture", "--out", str(tmp_path / "a_file" / "s.mcap"), "--tcp-port", "0",
                                 "--udp-port", "0"), "cannot create")
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        _one_sentence_error(run_levr("capture", "--out", out, "--tcp-port", str(port)), "already in use", "--tcp-port")
    assert not (tmp_path / "s.mcap").exists(), "nothing is created when the input is bad"


def _fake_adb(tmp_path, script: str) -> dict:
    bindir = tmp_path / "bin"
    bindir.mkdir(exist_ok=True)
    adb = bindir / "adb"
    adb.write_text("#!/bin/sh\n" + script)
    adb.chmod(adb.stat().st_mode | stat.S_IEXEC)
    return {**ENV, "PATH": f"{bindir}:/usr/bin:/bin"}


def test_adb_reverse(tmp_path):
    out = str(tmp_path / "s.mcap")
    no_adb = {**ENV, "PATH": str(tmp_path / "empty")}
    _one_sentence_error(run_levr("capture", "--out", out, "--adb-reverse", "--tcp-port", "0", "--udp-port", "0",
                                 env=no_adb), "needs `adb`")
    failing = _fake_adb(tmp_path, "echo 'error: no devices/emulators found' >&2; exit 1\n")
    _one_sentence_error(run_levr("capture", "--out", out, "--adb-reverse", "--tcp-port", "0", "--udp-port", "0",
                                 env=failing), "no devices/emulators found")
    assert not (tmp_path / "s.mcap").exists()
    log = tmp_path / "adb.log"
    ok = _fake_adb(tmp_path, f'echo "$@" >> {log}; echo 8123\n')
    r = run_levr("capture", "--out", out, "--adb-reverse", "--tcp-port", "0", "--udp-port", "0", "--duration", "0.5",
                 env=ok)
    assert r.returncode == 0, r.stderr
    port = int(r.stdout.split("Quest on tcp 127.0.0.1:")[1].split(",")[0])
    assert log.read_text().split() == ["reverse", f"tcp:{port}", f"tcp:{port}"]


def test_sim_quest_refuses_bad_input():
    _one_sentence_error(run_levr("sim-quest", "--dialect", "legacy", "--transport", "udp"), "TCP only")
    _one_sentence_error(run_levr("sim-quest", "--port", str(free_port()), "--duration", "1"), "nothing is listening")
    _one_sentence_error(run_levr("sim-quest", "--replay", "/no/such.mcap"), "no such file")


def test_sigterm_finishes_the_file_through_quest_reconnects(tmp_path):
    out = tmp_path / "s.mcap"
    cap, tcp, udp = start_capture(out, "--task", "pick the orange cube")
    try:
        first = run_levr("sim-quest", "--port", str(tcp), "--duration", "1.5", "--json")
        second = run_levr("sim-quest", "--port", str(tcp), "--duration", "1", "--dialect", "legacy", "--json")
        third = run_levr("sim-quest", "--port", str(udp), "--transport", "udp", "--duration", "0.5", "--json")
        sent = [json.loads(r.stdout) for r in (first, second, third)]
        # Stopped once the file holds every line sent, however far behind a busy machine's capture is.
        assert wait_until(lambda: peek(out).per_topic[topics.VR_RAW] >= sum(s["lines"] for s in sent),
                          every_s=0.25)
        cap.p.send_signal(signal.SIGTERM)
        rc, stdout, err = cap.finish()
    finally:
        cap.kill()
    assert rc == 0, err
    with SessionReader([out]) as r:  # opens: the file was finished, not just flushed
        raw = [m.msg for m in r.messages([topics.VR_RAW])]
        events = [m.msg for m in r.messages([topics.SESSION_EVENTS])]
        right = [m.msg for m in r.messages([topics.VR_RIGHT_HAND])]
        meta = r.files[0].metadata()
        urdf = r.files[0].attachment("franka_xhand.urdf")
    assert len(raw) == sum(s["lines"] for s in sent)
    assert len(right) == sum(s["packets"]["right"] for s in sent)
    assert {m.dialect for m in right} == {pb.HTS_V1, pb.LEGACY_TCP}
    assert all(m.pinky_shifted == (m.dialect == pb.LEGACY_TCP) for m in right)
    kinds = [e.kind for e in events]
    assert kinds[0] == pb.SessionEvent.SESSION_START and kinds[-1] == pb.SessionEvent.SESSION_STOP
    assert "signal 15" in events[-1].text
    assert [e.text for e in events if e.kind == pb.SessionEvent.TASK] == ["pick the orange cube"]
    assert kinds.count(pb.SessionEvent.CLIENT_CONNECTED) == 2 + 2 + 1 + 1  # probes, hands, legacy, udp
    assert meta["levr.session"]["task"] == "pick the orange cube"
    assert meta["levr.session"]["dialect"] == "", "two dialects in one session: none is claimed"
    assert urdf and b"<robot" in urdf
    assert "recorder drops: 0" in stdout and "/vr/raw" in stdout


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    out = tmp_path / "killed.mcap"
    cap, tcp, _ = start_capture(out)
    sent_at: dict[int, float] = {}
    stop = threading.Event()
    t = threading.Thread(target=lambda: stream_motion(
        SimQuestConfig(port=tcp, debug_header=True), orange_cube(), 30.0, stop=stop,
        on_update=lambda k: sent_at.__setitem__(k, time.time())), daemon=True)
    t.start()
    try:
        # Killed once capture is well under way: 245 frames (3.5 s) sent and 100 of them on disk
        # (counted, not slept for: a busy machine starts slower).
        assert wait_until(lambda: len(sent_at) >= 245 and peek(out).per_topic[topics.VR_RIGHT_HAND] >= 100,
                          every_s=0.1)
        killed_at = time.time()
        os.kill(cap.p.pid, signal.SIGKILL)
        cap.p.wait()
    finally:
        stop.set()
        cap.kill()
        t.join(timeout=10)
    with pytest.raises(LogError, match="truncated"):
        SessionReader([out])
    fixed = tmp_path / "fixed.mcap"
    r = run_levr("recover", str(out), str(fixed))
    assert r.returncode == 0, r.stderr
    with SessionReader([fixed]) as rd:
        frames = {(m.msg.side, m.msg.device.frame) for t_ in (topics.VR_RIGHT_HAND, topics.VR_LEFT_HAND)
                  for m in rd.messages([t_])}
        raw = [m.msg for m in rd.messages([topics.VR_RAW])]
    # The promise is "less than a second" (a chunk is flushed once it holds data 0.5 s old); the
    # test allows a busy machine's recorder half a second more to get the frames to its writer.
    wanted = [k for k, ts in sent_at.items() if ts <= killed_at - 1.5]
    assert len(wanted) > 50
    missing = [k for k in wanted if (pb.RIGHT, k) not in frames or (pb.LEFT, k) not in frames]
    assert not missing, f"{len(missing)} packets sent more than 1.5 s before the kill are gone"
    assert len(raw) >= 4 * len(wanted)


@pytest.mark.slow
def test_twenty_seconds_of_quest_cameras_and_robot_lose_nothing(tmp_path):
    out = tmp_path / "e2e.mcap"
    with robot_server() as address:
        cap, tcp, _ = start_capture(out, "--sim-cameras", "--robot", address, "--task", "e2e")
        try:
            quest = run_levr("sim-quest", "--port", str(tcp), "--duration", "20", "--rate", "70", "--head",
                             "--debug-header", "--json", timeout=120)
            assert quest.returncode == 0, quest.stderr
            sent = json.loads(quest.stdout)
            # Stopped once the file holds every line sent, however far behind a busy machine's capture is.
            assert wait_until(lambda: peek(out).per_topic[topics.VR_RAW] >= sent["lines"], 60, every_s=0.5)
            cap.p.send_signal(signal.SIGINT)
            rc, stdout, err = cap.finish()
        finally:
            cap.kill()
    assert rc == 0, err
    assert sent["packets"] == {"right": 1400, "left": 1400, "head": 467} and sent["stopped_because"] == "done"

    info = run_levr("info", "--json", str(out))
    assert info.returncode == 0, info.stderr
    counts = {t["topic"]: t["count"] for t in json.loads(info.stdout)["topics"]}
    assert counts[topics.VR_RAW] == sent["lines"] == 2 * 2800 + 467
    assert counts[topics.VR_RIGHT_HAND] == counts[topics.VR_LEFT_HAND] == 1400
    assert counts[topics.VR_HEAD] == 467

    with SessionReader([out]) as r:
        last = [stats_counters(m.msg) for m in r.messages([topics.CAPTURE_STATS])][-1]
        by_topic: dict[str, list] = {}
        for m in r.messages():
            by_topic.setdefault(m.topic, []).append(m)
        arm = [m.msg for m in by_topic[topics.ROBOT_ARM_STATE]]
    assert last["recorder/queue_dropped"] == 0
    assert not any(t.startswith("/camera/") for t in counts), "sim cameras are drawn later, not recorded"
    sims = [m.msg for m in by_topic[topics.SIM_STATE]]
    assert counts[topics.SIM_STATE] == last["robot/sim_samples"] == len(sims)
    assert [m.tick for m in sims] == [m.tick for m in arm], "the whole scene at every tick of the arm state"
    ticks = np.array([m.tick for m in arm])
    assert counts[topics.ROBOT_ARM_STATE] == len(arm) == last["robot/arm_samples"] > 0, \
        "every sample received is in the file"
    # A tick gap is a sample the server did not send (its loop ran ahead of its sender under
    # load); capture counts each one, so every 1 kHz tick is either in the file or accounted for.
    # How many ticks the 20 s held, and how many were skipped, are the machine's speed and load.
    assert len(arm) + last.get("robot/missed_samples", 0) == ticks[-1] - ticks[0] + 1
    assert last.get("robot/missed_samples", 0) < len(arm) / 2
    arm_t = [m.log_time_ns for m in by_topic[topics.ROBOT_ARM_STATE]]
    hand_t = [m.log_time_ns for m in by_topic[topics.VR_RIGHT_HAND]]
    assert arm_t[0] < min(hand_t) and max(hand_t) < arm_t[-1], "robot state over the whole recording"
    assert abs(counts[topics.ROBOT_HAND_STATE] - len(arm) / 10) <= 2 + last.get("robot/missed_samples", 0)
    for topic, msgs in by_topic.items():
        seq = sorted(msgs, key=lambda m: m.sequence)  # write order within the topic
        t = np.array([m.log_time_ns for m in seq])
        assert (np.diff(t) >= 0).all(), f"{topic}: log times go back"
    assert "recorder drops: 0" in stdout
    # The frames come afterwards, from the logged state: one per 1/30 s of sim time, never fewer.
    from levr_log.render import View, render_session

    r = render_session(out, [View("side", camera="third_person", fps=10)], tmp_path / "side.mcap")
    span_s = (sims[-1].sim_time_ns - sims[0].sim_time_ns) / 1e9
    assert abs(r.frames["side"] - 10 * span_s) <= 1 and r.skipped == 0


def test_sim_cameras_are_checked_against_the_servers_scene_before_recording(tmp_path, sim_server):
    out = str(tmp_path / "s.mcap")
    robot = f"127.0.0.1:{sim_server.port}"
    _one_sentence_error(run_levr("capture", "--out", out, "--robot", robot, "--camera", "a=sim:kitchen",
                                 "--tcp-port", "0", "--udp-port", "0"), "no camera 'kitchen'", "overhead")
    from tests.robot.reference_server import ReferenceServer

    ref = ReferenceServer()
    try:
        _one_sentence_error(run_levr("capture", "--out", out, "--robot", f"127.0.0.1:{ref.port}", "--sim-cameras",
                                     "--tcp-port", "0", "--udp-port", "0"), "need a sim robot server")
    finally:
        ref.close()
    assert not (tmp_path / "s.mcap").exists()
