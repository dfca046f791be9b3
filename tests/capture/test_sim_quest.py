"""The stand-in Quest against the real receivers: both dialects, TCP and UDP, and replaying a
recorded session byte for byte."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from levr_log.capture.quest import QuestServer, QuestServerConfig
from levr_log.capture.quest.protocol import HTS, LEGACY
from levr_log.capture.recorder import Recorder
from levr_log.capture.sim_quest.motion import orange_cube
from levr_log.capture.sim_quest.stream import SimQuestConfig, make_motion, replay_session, stream_motion
from levr_log.errors import UserError
from levr_log.log import SessionReader, topics
from levr_log.log.pb import levr_pb2 as pb
from tests.capture.helpers import free_port
from tests.fixtures.sessions import build_session
from tests.fixtures.wait import wait_until


class Sink:
    def __init__(self) -> None:
        self.items = []
        self.lock = threading.Lock()

    def __call__(self, topic, msg, mono_ns, publish=None):
        with self.lock:
            self.items.append((topic, msg))

    def of(self, topic):
        with self.lock:
            return [m for t, m in self.items if t == topic]


def receive(config_kwargs, fn):
    sink = Sink()
    srv = QuestServer(QuestServerConfig(tcp_port=0, udp_port=0), sink).start()
    try:
        report = fn(srv)
        wait_until(lambda: len(sink.of(topics.VR_RAW)) >= report.lines, every_s=0.02)  # the asserts say if not
        time.sleep(0.1)  # nothing more arrives (a duplicate would show)
    finally:
        srv.stop()
    return sink, srv, report


def test_hts_tcp_both_hands_head_and_debug_header():
    motion = orange_cube()
    sink, srv, rep = receive({}, lambda srv: stream_motion(
        SimQuestConfig(port=srv.tcp_address[1], debug_header=True, head=True, rate_hz=100), motion, 1.0))
    assert rep.stopped_because == "done" and rep.probes == 2 and rep.connections == 3
    assert rep.packets == {"right": 100, "left": 100, "head": 25}  # the head at ≤ 30 Hz
    assert len(sink.of(topics.VR_RAW)) == rep.lines == 425
    rh, lh = sink.of(topics.VR_RIGHT_HAND), sink.of(topics.VR_LEFT_HAND)
    assert len(rh) == len(lh) == 100 and len(sink.of(topics.VR_HEAD)) == 25
    assert srv.counters()["vr/probes"] == 2
    for k, m in enumerate(rh):
        f = motion.frame(k / 100, "right")
        assert m.device.present and m.device.frame == k
        assert [m.wrist.x, m.wrist.y, m.wrist.z] == pytest.approx(f.p_wrist, abs=5e-5)
        assert [m.wrist.qx, m.wrist.qy, m.wrist.qz, m.wrist.qw] == pytest.approx(f.q_wrist, abs=5e-4)
        assert np.array(m.landmarks) == pytest.approx(f.landmarks.ravel(), abs=5e-5)
        assert m.dialect == pb.HTS_V1 and not m.pinky_shifted


def test_legacy_build_sends_right_hand_with_left_fist_and_shifted_pinky():
    motion = make_motion("orange_cube", dialect=LEGACY)
    motion = type(motion)(motion.keyframes, pinky_shifted=True, clutch=[(0.2, 0.4)])
    sink, srv, rep = receive({}, lambda srv: stream_motion(
        SimQuestConfig(port=srv.tcp_address[1], dialect=LEGACY, rate_hz=50), motion, 1.0))
    assert rep.probes == 0 and rep.connections == 1 and rep.packets == {"right": 50}
    rh = sink.of(topics.VR_RIGHT_HAND)
    assert len(rh) == 50 and not sink.of(topics.VR_LEFT_HAND)
    fists = [m.left_fist for m in rh]
    assert fists[10:20] == [pb.HandTracking.FIST_CLOSED] * 10 and fists[0] == pb.HandTracking.FIST_OPEN
    for k, m in enumerate(rh):
        assert m.dialect == pb.LEGACY_TCP and m.pinky_shifted
        f = motion.frame(k / 50, "right")
        assert np.array(m.landmarks) == pytest.approx(f.landmarks.ravel(), abs=5e-5)
        assert m.wrist.x == pytest.approx(f.p_wrist[0], abs=5e-4)  # legacy wrists have 3 decimals
    raw = sink.of(topics.VR_RAW)
    assert raw[0].data.startswith(b"Right landmarks:") and raw[1].data.endswith((b"leftFist: open", b"leftFist: closed"))


def test_udp_one_datagram_per_hand():
    sink, srv, rep = receive({}, lambda srv: stream_motion(
        SimQuestConfig(port=srv.udp_address[1], transport="udp", rate_hz=70), orange_cube(), 0.5))
    assert rep.datagrams == 70 and rep.connections == 0
    raw = sink.of(topics.VR_RAW)
    assert len(raw) == 140 and all(r.transport == pb.RawLine.UDP for r in raw)
    assert len(sink.of(topics.VR_RIGHT_HAND)) == len(sink.of(topics.VR_LEFT_HAND)) == 35


def test_bad_settings_and_no_receiver_are_one_sentence():
    with pytest.raises(UserError, match="legacy app build streams over TCP only"):
        stream_motion(SimQuestConfig(dialect=LEGACY, transport="udp"), orange_cube(), 1)
    with pytest.raises(UserError, match="nothing is listening"):
        stream_motion(SimQuestConfig(port=free_port()), orange_cube(), 1)
    with pytest.raises(UserError, match="--motion must be one of"):
        make_motion("wave")


def test_hts_gives_up_when_the_receiver_goes_away():
    """The app has no auto-reconnect: after a failed send it returns to its menu."""
    sink = Sink()
    srv = QuestServer(QuestServerConfig(tcp_port=0, udp_port=None), sink).start()

    def go_away(k):  # after 30 updates, not 0.3 s (a busy machine may not have connected by then)
        if k == 30:
            srv.stop()

    rep = stream_motion(SimQuestConfig(port=srv.tcp_address[1], rate_hz=100), orange_cube(), 5.0, on_update=go_away)
    assert rep.stopped_because.startswith("the receiver closed the connection")
    assert rep.packets["right"] < 400


def _record(path, fn):
    rec = Recorder(path).start()
    srv = QuestServer(QuestServerConfig(tcp_port=0, udp_port=0), rec.put).start()
    try:
        rep = fn(srv)
        # Every line sent has reached the file's writer (not a fixed wait: a busy machine is slower).
        wait_until(lambda: rec.written.get(topics.VR_RAW, 0) >= rep.lines, every_s=0.02)
    finally:
        srv.stop()
        rec.close()
    return rep


def _raw_by_connection(path):
    out: dict[int, list[bytes]] = {}
    with SessionReader([path]) as r:
        for m in r.messages([topics.VR_RAW]):
            out.setdefault(m.msg.connection_id, []).append(m.msg.data)
    return sorted(out.values())


@pytest.mark.parametrize("transport", ["tcp", "udp"])
def test_replay_sends_the_recorded_bytes_again(tmp_path, transport):
    first, second = tmp_path / "a.mcap", tmp_path / "b.mcap"

    def port(srv):
        return (srv.tcp_address if transport == "tcp" else srv.udp_address)[1]

    _record(first, lambda srv: stream_motion(SimQuestConfig(port=port(srv), transport=transport, debug_header=True,
                                                            head=transport == "tcp"), orange_cube(), 1.0))
    t0 = time.monotonic()
    rep = _record(second, lambda srv: replay_session(SimQuestConfig(port=port(srv), transport=transport), first))
    assert time.monotonic() - t0 >= 0.9, "original timing"
    assert _raw_by_connection(second) == _raw_by_connection(first)
    assert rep.lines == sum(len(v) for v in _raw_by_connection(first))
    fast = tmp_path / "c.mcap"
    _record(fast, lambda srv: replay_session(SimQuestConfig(port=port(srv), transport=transport), first, fast=True))
    assert _raw_by_connection(fast) == _raw_by_connection(first)


def test_replay_refuses_another_transport(tmp_path):
    first = tmp_path / "a.mcap"
    _record(first, lambda srv: stream_motion(SimQuestConfig(port=srv.tcp_address[1]), orange_cube(), 0.2))
    with pytest.raises(UserError, match="recorded over TCP"):
        replay_session(SimQuestConfig(port=free_port(), transport="udp"), first, transport_given=True)


def test_replay_of_a_session_without_raw_lines_formats_its_hands(tmp_path):
    src = build_session(tmp_path / "synthetic.mcap", seconds=1.0, hands=("right", "left"))
    out = tmp_path / "b.mcap"
    _record(out, lambda srv: replay_session(SimQuestConfig(port=srv.tcp_address[1], dialect=HTS), src, fast=True))
    with SessionReader([src]) as a, SessionReader([out]) as b:
        for topic in (topics.VR_RIGHT_HAND, topics.VR_LEFT_HAND):
            orig = [m.msg for m in a.messages([topic])]
            got = [m.msg for m in b.messages([topic])]
            assert len(got) == len(orig) == 70
            for o, g in zip(orig, got, strict=True):
                assert np.array(g.landmarks) == pytest.approx(np.array(o.landmarks), abs=5e-5)
                assert g.wrist.z == pytest.approx(o.wrist.z, abs=5e-5)
