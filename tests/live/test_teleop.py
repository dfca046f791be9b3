"""Live mode: stand-in Quest → levr teleop → levr serve-robot (sim), recorded; offline re-retargeting
of the recording reproduces the actions sent live, clutch and re-anchoring included."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from levr_log.capture.sim_quest import hand as H
from levr_log.capture.sim_quest.motion import Keyframe, Motion, orange_cube
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import load_params, retarget_session
from levr_log.robot import build_server
from tests.fixtures.net import free_port
from tests.fixtures.wait import last_stats, peek, wait_until
from tests.live.helpers import after_frame, assert_accounted, kept_frames, positions, read, run_live

LEVR = [sys.executable, "-m", "levr_log.cli"]
EV = pb.SessionEvent


def same_params(session, derived) -> None:
    """Live and offline ran the same parameters (the equality below means nothing otherwise)."""
    from levr_log.log import LogFile

    with LogFile(session) as s, LogFile(derived) as d:
        assert s.metadata()["levr.teleop"]["params_hash"] == d.metadata()["levr.derived"]["params_hash"]


def assert_offline_equals_live(session, tmp_path) -> None:
    derived = tmp_path / "offline.retarget.mcap"
    retarget_session(session, load_params(), derived)  # the default set, which teleop ran
    same_params(session, derived)
    for topic in (topics.RETARGET_ARM, topics.RETARGET_HAND):
        live = [(t, list(m.position), m.hold, m.source_log_time_ns) for t, m in read(session, topic)]
        off = [(t, list(m.position), m.hold, m.source_log_time_ns) for t, m in read(derived, topic)]
        assert len(live) == len(off) > 0
        assert live == off  # bit-identical targets, holds and timing
    assert_commands_are_outputs(session, derived)


def assert_commands_are_outputs(session, derived, *, last_sent: bool = True) -> None:
    """Every command sent is, bit for bit, the offline output of the frame it was made from (a
    command superseded by a newer frame before the robot took it is simply not among them);
    `last_sent`: the last frame's output was sent too (teleop stopped once every frame settled)."""
    frames = read(session, topics.VR_RIGHT_HAND)
    offset = frames[0][0] - frames[0][1].recv_mono_ns  # the session clock: log = mono + offset
    for cmd_topic, out_topic in ((topics.ROBOT_ARM_COMMAND, topics.RETARGET_ARM),
                                 (topics.ROBOT_HAND_COMMAND, topics.RETARGET_HAND)):
        # Packets read in one recv() share a receive time, so a time names a group of frames.
        outputs: dict[int, list] = {}
        for t, m in read(derived, out_topic):
            outputs.setdefault(t, []).append(list(m.position))
        cmds = [m for _, m in read(session, cmd_topic)]
        # How many were superseded depends on the machine's speed; that the newest is always sent
        # does not (run_live stops once every frame is settled).
        assert len(cmds) > 0
        for c in cmds:
            assert list(c.position) in outputs[c.recv_mono_ns + offset]
        last_t = max(outputs)
        assert not last_sent or cmds[-1].recv_mono_ns + offset == last_t and list(cmds[-1].position) == outputs[last_t][-1]


@pytest.mark.slow
def test_live_end_to_end_through_the_clis(tmp_path):
    robot_port, quest_port = free_port(), free_port()
    session = tmp_path / "live.mcap"
    server = subprocess.Popen([*LEVR, "serve-robot", "--port", str(robot_port)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    teleop = None
    try:
        assert "levr serve-robot" in server.stdout.readline()
        # --duration is a backstop: it is stopped below, as an operator would, once it is done.
        teleop = subprocess.Popen([*LEVR, "teleop", "--out", str(session), "--robot", f"127.0.0.1:{robot_port}",
                                   "--tcp-port", str(quest_port), "--udp-port", "-1", "--duration", "300"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert "levr teleop: recording to" in teleop.stdout.readline()
        quest = subprocess.run([*LEVR, "sim-quest", "--port", str(quest_port), "--duration", "4"],
                               capture_output=True, text=True, timeout=120)
        assert quest.returncode == 0, quest.stderr
        # Stopped once every frame is recorded, retargeted and settled (sent or superseded), however
        # long a busy machine took: the counts below are then exact.
        assert wait_until(lambda: teleop_done(session, 280), 60, every_s=0.5), "teleop did not take every frame"
        teleop.send_signal(signal.SIGTERM)
        out, err = teleop.communicate(timeout=60)
        assert teleop.returncode == 0, err
    finally:
        for p in (teleop, server):
            if p is not None and p.poll() is None:
                p.terminate()
                p.communicate(timeout=30)
    sent_line = next(line for line in out.splitlines() if "commands sent" in line)
    assert ", 0 refused, 0 frames not sent" in sent_line
    assert "latency line received → command on the robot socket: p50" in out
    # Everything was recorded: raw lines, both hands, outputs, commands, 1 kHz robot state.
    counts = {t: len(read(session, t)) for t in (topics.VR_RAW, topics.VR_RIGHT_HAND, topics.VR_LEFT_HAND,
                                                   topics.RETARGET_ARM, topics.ROBOT_ARM_COMMAND,
                                                   topics.ROBOT_HAND_COMMAND, topics.ROBOT_ARM_STATE)}
    assert counts[topics.VR_RAW] == 4 * 280 and counts[topics.VR_RIGHT_HAND] == counts[topics.VR_LEFT_HAND] == 280
    stats = last_stats(session)
    assert counts[topics.RETARGET_ARM] == 280 - stats.get("teleop/skipped/late", 0)  # every frame retargeted live ...
    # ... (unless it was late, on a starved host) and commanded, unless the robot was still busy with
    # the previous one (then superseded).
    assert 0 < counts[topics.ROBOT_ARM_COMMAND] == counts[topics.ROBOT_HAND_COMMAND] == stats["teleop/sent"] <= 280
    assert_accounted({k.removeprefix("teleop/"): v for k, v in stats.items() if k.startswith("teleop/")}, 280)
    # The 1 kHz robot state over the whole recording: every tick in the file or counted as missed.
    states = read(session, topics.ROBOT_ARM_STATE)
    ticks = [m.tick for _, m in states]
    assert len(states) + stats.get("robot/missed_samples", 0) == ticks[-1] - ticks[0] + 1
    cmds = [m for _, m in read(session, topics.ROBOT_ARM_COMMAND)]
    t_cmd = [t for t, _ in read(session, topics.ROBOT_ARM_COMMAND)]
    assert states[0][0] < t_cmd[0] and states[-1][0] > t_cmd[-1]
    assert all(0 < c.recv_mono_ns <= c.parsed_mono_ns <= c.retargeted_mono_ns <= c.sent_mono_ns for c in cmds)
    assert all(c.reply == "OK" and c.source == "teleop" for c in cmds)
    assert [c.sequence for c in cmds] == list(range(len(cmds)))
    anchors = [m for _, m in read(session, topics.SESSION_EVENTS) if m.kind == EV.ANCHOR]
    assert len(anchors) == 1 and len(anchors[0].values) == 7
    # The sim followed: the measured arm ends near where the last command's path was heading (once
    # the stream ends the server goes on to that goal, as the retargeting's limiter would).
    q_meas = positions(session, topics.ROBOT_ARM_STATE)
    assert len(cmds[-1].goal) == 7
    assert np.abs(q_meas[-1] - np.array(cmds[-1].goal)).max() < 0.1
    # Offline re-retargeting through the CLI reproduces the live actions exactly.
    r = subprocess.run([*LEVR, "retarget", str(session), "--out", str(tmp_path / "derived")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    derived = tmp_path / "derived" / "live.retarget.mcap"
    same_params(session, derived)
    np.testing.assert_array_equal(positions(derived, topics.RETARGET_ARM), positions(session, topics.RETARGET_ARM))
    np.testing.assert_array_equal(positions(derived, topics.RETARGET_HAND), positions(session, topics.RETARGET_HAND))
    assert_commands_are_outputs(session, derived)


def teleop_done(session, frames: int) -> bool:
    """A `levr teleop` process has recorded and retargeted `frames` frames and settled each (its
    counters are in the recording's /capture/stats, once a second)."""
    copy = peek(session)
    c = {k.removeprefix("teleop/"): v for k, v in last_stats(copy.output).items() if k.startswith("teleop/")}
    skipped = c.get("skipped/late", 0)  # a starved host: late frames gave way to newer ones
    return (copy.per_topic[topics.RETARGET_ARM] + skipped >= frames and c.get("offered", 0) + skipped >= frames
            and c.get("sent", 0) + c.get("superseded", 0) + c.get("failed/robot", 0) >= c.get("offered", 0))


def clutch_motion() -> Motion:
    """Reach forward, clutch (left fist, legacy) while the hand returns, release, reach again."""
    re = H.RELAXED
    k = [Keyframe(0.0, (0.0, 0.0, 0.0), 0.0, re), Keyframe(1.0, (0.08, 0.0, -0.05), 0.0, re),
         Keyframe(2.0, (0.0, 0.0, 0.0), 0.0, re), Keyframe(3.0, (0.08, 0.05, -0.05), 0.0, re),
         Keyframe(3.5, (0.08, 0.05, -0.05), 0.0, re)]
    return Motion(k, clutch=[(1.1, 1.9)], pinky_shifted=True)


def key_between(down: int, up: int):
    """The operator's key, by the stand-in Quest's frame index: down after frame `down` was taken,
    up after frame `up` (held for frames down+1 .. up, however late a busy machine runs)."""
    def on_update(k, teleop):
        if k in (down, up):
            after_frame(teleop, k)
            teleop.set_key_clutch(k == down)
    return on_update


def fist_indices(motion: Motion, frames: int) -> set[int]:
    """Frames the stand-in streams with the left fist closed (frame k shows the motion at k / 70 s)."""
    return {k for k in range(frames) if motion.frame(k * (1 / 70), "left").left_fist == "closed"}


def test_clutch_from_left_fist_and_key_reanchors_and_replays_offline(tmp_path, sim_server):
    down, up = 168, 189  # the key at 2.4-2.7 s of the motion, after the fist (1.1-1.9 s)
    run = run_live(tmp_path / "clutch.mcap", sim_server.port, clutch_motion(), seconds=3.5, dialect="legacy",
                   on_update=key_between(down, up))
    events = [(t, m) for t, m in read(run.out, topics.SESSION_EVENTS)
              if m.kind in (EV.ANCHOR, EV.CLUTCH_ENGAGED, EV.CLUTCH_RELEASED)]
    kinds = [(m.kind, m.text) for _, m in events]
    assert kinds == [
        (EV.ANCHOR, "teleop start"),
        (EV.CLUTCH_ENGAGED, "leftFist"), (EV.CLUTCH_RELEASED, "leftFist"), (EV.ANCHOR, "clutch released (leftFist)"),
        (EV.CLUTCH_ENGAGED, "key"), (EV.CLUTCH_RELEASED, "key"), (EV.ANCHOR, "clutch released (key)"),
    ]
    holds = [m.hold for _, m in read(run.out, topics.RETARGET_ARM)]
    kept = kept_frames(run.out)  # all 245 (3.5 s at 70 Hz) unless a starved host skipped late ones
    assert len(read(run.out, topics.VR_RIGHT_HAND)) == 245 and len(holds) == len(kept)
    fist = fist_indices(clutch_motion(), 245)
    clutched = [k for k in kept if k in fist or down < k <= up]  # ~0.8 s of fist + 0.3 s of key
    assert holds.count(pb.HOLD_CLUTCH) == len(clutched) and len(fist) + (up - down) >= len(clutched) > 70
    # Re-anchoring uses the measured arm: each ANCHOR carries 7 joint positions of the sim arm.
    assert all(len(m.values) == 7 for _, m in events if m.kind == EV.ANCHOR)
    assert_offline_equals_live(run.out, tmp_path)


def test_live_orange_cube_replays_offline_identically(tmp_path, sim_server):
    run = run_live(tmp_path / "cube.mcap", sim_server.port, orange_cube(), seconds=3.0)
    assert_accounted(run.summary.counters, 210)
    assert_offline_equals_live(run.out, tmp_path)


def test_a_stalled_retargeting_process_skips_late_frames_and_still_replays_offline(tmp_path, sim_server):
    """A starved host, made certain: the retargeting process is stopped for 1.5 s mid-stream. It does
    not then work through 1.5 s of old frames while the robot gets ever staler commands (CI once saw
    2.4 s): the late ones are skipped, recorded as FRAME_SKIPPED, and offline skips them too."""
    stalled = {}

    def stall(teleop):
        assert wait_until(lambda: teleop.counters["sent"] >= 20)
        pid = teleop._retarget.pid
        os.kill(pid, signal.SIGSTOP)
        try:
            stalled["at"] = dict(teleop.counters)
            time.sleep(1.5)
        finally:
            os.kill(pid, signal.SIGCONT)

    run = run_live(tmp_path / "stalled.mcap", sim_server.port, orange_cube(), seconds=4.0, during=stall)
    c = run.summary.counters
    assert_accounted(c, 280)
    assert c["skipped/late"] >= 30, c  # ~100 frames came in while it was stopped; all but the newest are late
    skips = [m for _, m in read(run.out, topics.SESSION_EVENTS) if m.kind == EV.FRAME_SKIPPED]
    assert len(skips) == c["skipped/late"] and len(kept_frames(run.out)) == 280 - len(skips)
    # Hardly a command after the stall was made from a frame half as old as it (the one in flight when
    # it began is); worked through in order, the backlog gave dozens.
    cmds = [m for _, m in read(run.out, topics.ROBOT_ARM_COMMAND)]
    late = [(m.sent_mono_ns - m.recv_mono_ns) / 1e6 for m in cmds if m.sent_mono_ns - m.recv_mono_ns > 0.75e9]
    assert len(late) <= 3, late
    assert_offline_equals_live(run.out, tmp_path)


def test_robot_going_away_holds_and_keeps_recording(tmp_path):
    server = build_server("sim", port=0).start()
    at_loss = {}

    def kill_robot(teleop):
        # Once commands are going out (not after a number of seconds: a busy machine starts slower).
        assert wait_until(lambda: teleop.counters["sent"] >= 20)
        server.close()
        at_loss.update(teleop.counters)

    run = run_live(tmp_path / "lost.mcap", server.port, orange_cube(), seconds=2.5, during=kill_robot)
    c = run.summary.counters
    assert_accounted(c, 175)
    assert c["sent"] >= 20 and c["failed/robot"] > 0
    assert c["sent"] <= at_loss["sent"] + 1  # frames after the loss were not sent (one may have been in flight) ...
    errors = [m.text for _, m in read(run.out, topics.SESSION_EVENTS) if m.kind == EV.ERROR]
    assert any(e.startswith("robot: ") for e in errors)
    # ... and the recording still holds every tracking frame, retargeted or skipped as late (their
    # spacing in the log is not checked: on a busy machine this process, the stand-in Quest
    # included, stalls at times).
    assert len(read(run.out, topics.VR_RIGHT_HAND)) == 175
    assert len(read(run.out, topics.RETARGET_ARM)) == len(kept_frames(run.out)) == 175 - c.get("skipped/late", 0)
    sent = positions(run.out, topics.ROBOT_ARM_COMMAND)
    assert not (sent == 0).all(axis=1).any()  # never an all-zero command


def test_retarget_failure_sends_nothing_for_that_frame(tmp_path, sim_server):
    def break_one(teleop):
        real = teleop.pipeline.step
        calls = {"n": 0}

        def flaky(topic, msg, t):
            if topic == topics.VR_RIGHT_HAND:
                calls["n"] += 1
                if calls["n"] == 50:
                    raise RuntimeError("solver exploded")
            return real(topic, msg, t)

        teleop.pipeline.step = flaky

    # Inline, so the pipeline can be broken from here (the process case is the next test).
    run = run_live(tmp_path / "flaky.mcap", sim_server.port, orange_cube(), seconds=2.0, during=break_one,
                   retarget_process=False)
    assert run.summary.counters["failed/retarget"] == 1
    assert_accounted(run.summary.counters, 140)  # one frame never made it to the sender
    errors = [m.text for _, m in read(run.out, topics.SESSION_EVENTS) if m.kind == EV.ERROR]
    assert errors == ["retarget: RuntimeError: solver exploded"]


def test_retargeting_process_dying_holds_the_robot_and_keeps_recording(tmp_path, sim_server):
    killed = {}

    def kill_worker(k, teleop):
        if k == 60:
            after_frame(teleop, k)
            killed["at"] = k
            os.kill(teleop._retarget.pid, signal.SIGKILL)

    run = run_live(tmp_path / "died.mcap", sim_server.port, orange_cube(), seconds=2.0, on_update=kill_worker)
    c = run.summary.counters
    assert killed and c["failed/retarget"] > 0
    errors = [m.text for _, m in read(run.out, topics.SESSION_EVENTS) if m.kind == EV.ERROR]
    assert len(errors) == 1 and errors[0].startswith("retarget: the retargeting process died")
    # The recording went on: every frame the stand-in sent is in it, and it reads back whole.
    assert len(read(run.out, topics.VR_RIGHT_HAND)) == 140
    # No command after the death: the robot keeps its last target and the server's watchdog holds.
    assert wait_until(lambda: sim_server.loop.at_rest(), 10)
    sent = positions(run.out, topics.ROBOT_ARM_COMMAND)
    assert len(sent) == c["sent"] and not (sent == 0).all(axis=1).any()
    # Results the process had already written before it died may still be sent (on a busy machine
    # several are in its pipe), but nothing made from a frame it was given after: none came back.
    last_before = read(run.out, topics.VR_RIGHT_HAND)[60][1].recv_mono_ns
    assert max(m.recv_mono_ns for _, m in read(run.out, topics.ROBOT_ARM_COMMAND)) <= last_before


def test_frames_after_the_stop_are_recorded_not_failed(tmp_path, sim_server):
    """An operator stops with the headset still streaming: the frames before the stop are all
    retargeted (the backlog is taken whole), the ones after are only recorded, and nothing counts as
    a failure (CI's demo logged every later frame as "retarget: closed", 123 frames not sent)."""
    def stop_at(k, teleop):
        if k == 60:
            after_frame(teleop, k)
            teleop.capture.config.duration_s = 0.0  # the capture stops at its next look; streaming goes on

    run = run_live(tmp_path / "stop.mcap", sim_server.port, orange_cube(), seconds=4.0, on_update=stop_at,
                   stop_when_streamed=False)
    c = run.summary.counters
    assert not any(k.startswith("failed/") for k in c), c
    assert not [m.text for _, m in read(run.out, topics.SESSION_EVENTS) if m.kind == EV.ERROR]
    frames = read(run.out, topics.VR_RIGHT_HAND)
    retargeted = read(run.out, topics.RETARGET_ARM)
    kept = kept_frames(run.out)[: len(retargeted)]  # all, unless a starved host skipped late ones
    assert len(retargeted) == c["offered"] and kept[-1] + 1 < len(frames) < 280  # stopped mid-stream
    assert c["after_stop"] > 0
    # The frames before the stop, all of them (retargeted or skipped as late), and only those.
    assert [t for t, _ in retargeted] == [frames[i][0] for i in kept]
    assert kept[-1] >= 60 and kept[-1] + 1 == len(kept) + c.get("skipped/late", 0)
    end = [t for t, m in read(run.out, topics.SESSION_EVENTS) if m.kind == EV.EPISODE_END]
    assert len(end) == 1 and end[0] >= retargeted[-1][0]


def test_teleop_without_a_robot_is_one_sentence(tmp_path):
    port = free_port()
    r = subprocess.run([*LEVR, "teleop", "--out", str(tmp_path / "x.mcap"), "--robot", f"127.0.0.1:{port}",
                        "--tcp-port", "0", "--udp-port", "-1", "--duration", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.startswith(f"levr: teleop needs a robot: cannot reach the robot server at 127.0.0.1:{port}")
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.mcap").exists()


def test_fist_released_while_the_key_holds_keeps_the_clutch(tmp_path, sim_server):
    """Fist and key are one clutch: opening the fist while the key is still down moves nothing."""
    down, up = 35, 182  # the key at 0.5-2.6 s: well before the fist (1.1-1.9 s) and released well after it
    run = run_live(tmp_path / "overlap.mcap", sim_server.port, clutch_motion(), seconds=3.5, dialect="legacy",
                   on_update=key_between(down, up))
    kinds = [(m.kind, m.text) for _, m in read(run.out, topics.SESSION_EVENTS)
             if m.kind in (EV.ANCHOR, EV.CLUTCH_ENGAGED, EV.CLUTCH_RELEASED)]
    assert kinds == [(EV.ANCHOR, "teleop start"), (EV.CLUTCH_ENGAGED, "key"), (EV.CLUTCH_RELEASED, "key"),
                     (EV.ANCHOR, "clutch released (key)")]
    holds = [m.hold for _, m in read(run.out, topics.RETARGET_ARM)]
    first, last = holds.index(pb.HOLD_CLUTCH), len(holds) - 1 - holds[::-1].index(pb.HOLD_CLUTCH)
    assert all(h == pb.HOLD_CLUTCH for h in holds[first:last + 1])  # one unbroken clutch
    assert last - first + 1 == holds.count(pb.HOLD_CLUTCH) == up - down  # the key's frames, 2.1 s at 70 Hz
    assert_offline_equals_live(run.out, tmp_path)
