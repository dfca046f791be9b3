"""The Quest receivers on real loopback sockets: the HTS connection pattern (probes, one
connection per hand, head on a third), drops mid-line and reconnects, UDP datagrams, the legacy
build, endless lines, many clients."""

from __future__ import annotations

import random
import socket
import threading
import time

import numpy as np
import pytest

from levr_log.capture.quest import QuestServer, QuestServerConfig
from levr_log.capture.quest.protocol import format_head_line, format_landmarks_line, format_wrist_line
from levr_log.errors import UserError
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from tests.fixtures.wait import wait_until

Q = np.array([0.0, 0.0, 0.0, 1.0])


class Sink:
    def __init__(self) -> None:
        self.items: list[tuple[str, object, int]] = []
        self.lock = threading.Lock()

    def __call__(self, topic, msg, mono_ns, publish=None) -> None:
        with self.lock:
            self.items.append((topic, msg, mono_ns))

    def of(self, topic):
        with self.lock:
            return [m for t, m, _ in self.items if t == topic]

    def wait(self, topic, n, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if len(self.of(topic)) >= n:
                return
            time.sleep(0.01)
        raise AssertionError(f"{topic}: {len(self.of(topic))} of {n} after {timeout} s")


@pytest.fixture
def server():
    sink = Sink()
    srv = QuestServer(QuestServerConfig(tcp_port=0, udp_port=0, tracking_timeout_s=0.3), sink).start()
    yield srv, sink
    srv.stop()


def packet(side: str, k: int) -> list[bytes]:
    p = np.array([0.1 * k, 1.0, 0.3])
    pts = np.full(63, 0.0001 * k)
    pts[:3] = 0
    return [format_wrist_line(side, p, Q, frame=k, time_ns=10_000 + k),
            format_landmarks_line(side, pts, frame=k, time_ns=10_000 + k)]


def send_in_pieces(sock: socket.socket, data: bytes, rng: random.Random) -> None:
    """Split writes at arbitrary byte positions, so lines straddle reads."""
    i = 0
    while i < len(data):
        n = rng.randint(1, 300)
        sock.sendall(data[i : i + n])
        i += n
        if rng.random() < 0.1:
            time.sleep(0.001)


def test_hts_connection_pattern_with_a_drop_mid_line(server):
    srv, sink = server
    addr = srv.tcp_address
    rng = random.Random(1)
    for _ in range(2):  # the app's probes: connect, close, no data
        socket.create_connection(addr).close()
    right, left, head = (socket.create_connection(addr) for _ in range(3))
    sent: dict[str, list[bytes]] = {"right": [], "left": [], "head": []}
    n = 60
    for k in range(n):
        for side, sock in (("right", right), ("left", left)):
            lines = packet(side, k)
            if side == "right" and k == 30:
                # The headset drops mid-line: the wrist line is complete, the landmarks half sent.
                sock.sendall(lines[0] + b"\n" + lines[1][:100])
                sent["right"].append(lines[0])
                sock.close()
                right = socket.create_connection(addr)  # ... and a new connection takes over
                continue
            send_in_pieces(sock, b"\n".join(lines) + b"\n", rng)
            sent[side] += lines
        if k % 3 == 0:
            line = format_head_line(np.array([0.0, 1.6, 0.01 * k]), Q, frame=k)
            send_in_pieces(head, line + b"\n", rng)
            sent["head"].append(line)
    for s in (right, left, head):
        s.close()
    total = sum(len(v) for v in sent.values()) + 1  # + the recorded incomplete fragment
    sink.wait(topics.VR_RAW, total)
    time.sleep(0.2)
    raws = sink.of(topics.VR_RAW)
    assert len(raws) == total, "no line may be lost or duplicated"
    complete = [r for r in raws if not r.truncated]
    by_conn: dict[int, list[bytes]] = {}
    for r in complete:
        assert r.reject_reason == "" and r.transport == pb.RawLine.TCP and r.peer.startswith("127.0.0.1:")
        by_conn.setdefault(r.connection_id, []).append(r.data)
    streams = sorted(by_conn.values(), key=lambda v: v[0])
    assert sorted(sum(by_conn.values(), [])) == sorted(sum(sent.values(), []))
    for lines in by_conn.values():
        assert lines == sorted(lines, key=lambda b: next(i for s in sent.values() for i, x in enumerate(s) if x == b))
    assert len(streams) == 4, "right, left, head and the right hand's second connection"
    (frag,) = [r for r in raws if r.truncated]
    assert frag.reject_reason == "incomplete" and frag.data == packet("right", 30)[1][:100]
    # Line indices are per connection and gap-free.
    for cid in by_conn:
        idx = [r.line_index for r in raws if r.connection_id == cid]
        assert idx == list(range(len(idx)))

    sink.wait(topics.VR_RIGHT_HAND, n)
    rh, lh, hd = sink.of(topics.VR_RIGHT_HAND), sink.of(topics.VR_LEFT_HAND), sink.of(topics.VR_HEAD)
    assert len(lh) == n and len(hd) == len(sent["head"]) == 20
    assert len(rh) == n, "59 full packets + the wrist-only packet the drop left"
    assert [m.device.frame for m in rh] == list(range(n))
    broken = rh[30]
    assert broken.has_wrist and len(broken.landmarks) == 0
    for m in rh[:30] + rh[31:] + lh:
        assert m.has_wrist and len(m.landmarks) == 63
        assert m.wrist.x == pytest.approx(0.1 * m.device.frame) and m.landmarks[3] == pytest.approx(0.0001 * m.device.frame)
        assert m.dialect == pb.HTS_V1 and not m.pinky_shifted
    c = srv.counters()
    assert c["vr/probes"] == 2 and c["vr/connections"] == 6 and c["vr/rejected/incomplete"] == 1
    events = sink.of(topics.SESSION_EVENTS)
    kinds = [e.kind for e in events]
    assert kinds.count(pb.SessionEvent.CLIENT_CONNECTED) == 6
    assert kinds.count(pb.SessionEvent.CLIENT_DISCONNECTED) == 6


def test_udp_datagrams_without_trailing_newline(server):
    srv, sink = server
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = 50
    for k in range(n):
        for side in ("right", "left"):
            s.sendto(b"\n".join(packet(side, k)), srv.udp_address)
        time.sleep(0.002)
    s.sendto(b"\n" + packet("right", 99)[1], srv.udp_address)  # wrist failed: empty first line
    s.sendto(b"Right wrist:, 0,25, 1,06, 0,25, 0,19, -0,11, 0,09, -0,97", srv.udp_address)
    s.close()
    sink.wait(topics.VR_RAW, 4 * n + 3)
    sink.wait(topics.VR_RIGHT_HAND, n + 1)
    raws = sink.of(topics.VR_RAW)
    assert len(raws) == 4 * n + 3 and {r.transport for r in raws} == {pb.RawLine.UDP}
    assert len({r.connection_id for r in raws}) == 1
    assert [r.line_index for r in raws[:4]] == [0, 1, 0, 1]
    assert [r.packet_index for r in raws[:4]] == [0, 0, 1, 1]
    assert raws[-1].reject_reason == "comma_decimal"
    rh, lh = sink.of(topics.VR_RIGHT_HAND), sink.of(topics.VR_LEFT_HAND)
    assert len(lh) == n and len(rh) == n + 1
    assert all(m.has_wrist and len(m.landmarks) == 63 for m in rh[:n] + lh)
    assert not rh[n].has_wrist and len(rh[n].landmarks) == 63 and rh[n].device.frame == 99
    assert srv.counters()["vr/rejected/comma_decimal"] == 1


def test_legacy_build_one_connection_landmarks_first(server):
    srv, sink = server
    rng = random.Random(2)
    sock = socket.create_connection(srv.tcp_address)
    n = 40
    for k in range(n):
        pts = np.full(63, 0.0001 * k)
        pts[:3] = 0
        lms = format_landmarks_line("right", pts, dialect="legacy_tcp")
        wr = format_wrist_line("right", np.array([0.1 * k, 1.0, 0.3]), Q, dialect="legacy_tcp",
                               left_fist="closed" if k % 10 == 0 else "open")
        send_in_pieces(sock, lms + b"\n" + wr + b"\n", rng)
    sock.close()
    sink.wait(topics.VR_RIGHT_HAND, n)
    rh = sink.of(topics.VR_RIGHT_HAND)
    assert len(rh) == n and not sink.of(topics.VR_LEFT_HAND)
    for k, m in enumerate(rh):
        assert m.dialect == pb.LEGACY_TCP and m.pinky_shifted
        assert m.wrist.x == pytest.approx(round(0.1 * k, 3)) and m.landmarks[3] == pytest.approx(0.0001 * k)
        assert m.left_fist == (pb.HandTracking.FIST_CLOSED if k % 10 == 0 else pb.HandTracking.FIST_OPEN)
    assert srv.pairer.dialect == "legacy_tcp"


def test_endless_line_drops_only_that_client(server):
    srv, sink = server
    good = socket.create_connection(srv.tcp_address)
    bad = socket.create_connection(srv.tcp_address)
    try:
        bad.sendall(b"Right landmarks:, " + b"0.0000, " * 140_000)  # ~1.1 MB, no newline
    except OSError:
        pass  # the server may hang up while we are still sending
    for k in range(5):
        good.sendall(b"\n".join(packet("left", k)) + b"\n")
    good.close()
    sink.wait(topics.VR_LEFT_HAND, 5)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and not any(r.reject_reason == "too_long" for r in sink.of(topics.VR_RAW)):
        time.sleep(0.01)
    (too_long,) = [r for r in sink.of(topics.VR_RAW) if r.reject_reason == "too_long"]
    assert too_long.truncated and len(too_long.data) == srv.config.max_line_bytes
    assert too_long.data.startswith(b"Right landmarks:, 0.0000")
    try:
        got = bad.recv(10)
    except ConnectionResetError:
        got = b""
    assert got == b"", "the server must have hung up on the endless line"
    bad.close()
    texts = [e.text for e in sink.of(topics.SESSION_EVENTS) if e.kind == pb.SessionEvent.CLIENT_DISCONNECTED]
    assert any("longer than" in t for t in texts)
    assert srv.counters()["vr/rejected/too_long"] == 1


def test_many_concurrent_clients_that_come_and_go(server):
    srv, sink = server
    n_clients, n_packets = 12, 20

    def client(i: int) -> None:
        rng = random.Random(i)
        side = "right" if i % 2 else "left"
        for burst in range(2):  # connect, stream, leave, come back
            s = socket.create_connection(srv.tcp_address)
            for k in range(n_packets // 2):
                send_in_pieces(s, b"\n".join(packet(side, burst * 100 + k)) + b"\n", rng)
            s.close()

    threads = [threading.Thread(target=client, args=(i,)) for i in range(n_clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    total = n_clients * n_packets * 2
    sink.wait(topics.VR_RAW, total)
    time.sleep(0.1)
    raws = sink.of(topics.VR_RAW)
    assert len(raws) == total and all(r.reject_reason == "" for r in raws)
    assert len({r.connection_id for r in raws}) == 2 * n_clients
    hands = sink.of(topics.VR_RIGHT_HAND) + sink.of(topics.VR_LEFT_HAND)
    assert len(hands) == n_clients * n_packets
    assert all(m.has_wrist and len(m.landmarks) == 63 and m.wrist.x == pytest.approx(0.1 * m.device.frame)
               for m in hands)


def test_tracking_lost_and_restored_events(server):
    srv, sink = server
    s = socket.create_connection(srv.tcp_address)
    s.sendall(b"\n".join(packet("right", 0)) + b"\n")
    # Silence longer than the 0.3 s timeout: until the receiver says so (not a fixed sleep, which a
    # busy machine's receiver may not have noticed yet).
    assert wait_until(lambda: any(e.kind == pb.SessionEvent.TRACKING_LOST for e in sink.of(topics.SESSION_EVENTS)), 10)
    s.sendall(b"\n".join(packet("right", 1)) + b"\n")
    s.close()
    sink.wait(topics.VR_RIGHT_HAND, 2)
    time.sleep(0.1)
    ev = [(e.kind, e.source) for e in sink.of(topics.SESSION_EVENTS)
          if e.kind in (pb.SessionEvent.TRACKING_LOST, pb.SessionEvent.TRACKING_RESTORED)]
    assert ev[:2] == [(pb.SessionEvent.TRACKING_LOST, "right"), (pb.SessionEvent.TRACKING_RESTORED, "right")]


def test_port_in_use_is_one_sentence():
    sink = Sink()
    with QuestServer(QuestServerConfig(tcp_port=0, udp_port=None), sink) as a:
        port = a.tcp_address[1]
        with pytest.raises(UserError, match=f"TCP port {port} .* already in use.*--tcp-port"):
            QuestServer(QuestServerConfig(tcp_port=port, udp_port=None), sink).start()
    with pytest.raises(UserError, match="not a known address"):
        QuestServer(QuestServerConfig(bind="no.such.host.invalid", tcp_port=0, udp_port=None), sink).start()
