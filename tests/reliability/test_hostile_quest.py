"""Hostile input at capture's Quest receiver (a real `Capture` on loopback, recording to MCAP):
mutated lines of both app dialects over TCP and UDP, 1 MB lines, a byte-a-second client, 32
clients at once, connect/disconnect churn. Nothing crashes, every line is counted once under the
parser's reason and stored in /vr/raw, and a well-behaved headset beside the attackers is recorded
in full. The ≥ 100 000-line runs are benchmarks/b10_fuzz.py."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from levr_log.capture.quest.protocol import HTS, LEGACY, format_landmarks_line, format_wrist_line
from levr_log.capture.quest.server import QuestServerConfig
from levr_log.capture.session import Capture, CaptureConfig
from levr_log.log import SessionReader, topics
from tests.fixtures.hostile import quest_campaign
from tests.fixtures.wait import wait_until

N_LINES = 3000


@pytest.mark.parametrize("dialect", [HTS, LEGACY])
def test_mutated_lines_are_each_counted_by_reason_and_stored(tmp_path, dialect):
    r = quest_campaign(tmp_path / "fuzz.mcap", N_LINES, seed=16, dialect=dialect)
    assert r["crashed"] == "" and r["receiver_alive"] and r["server_errors"] == 0
    assert r["sent"] >= 0.9 * N_LINES  # a datagram's trailing empty line is not a line
    assert r["counted"] == r["expected"]  # every line once, under the parser's own verdict
    assert len(r["expected"]) >= 6  # the mutations reach many reasons, not one
    assert not r["recorder_error"]
    assert r["stored"] + r["recorder_dropped"] == r["sent"]
    assert r["stored_reasons"] == r["expected"] or r["recorder_dropped"]


def _good_lines(k: int) -> bytes:
    p, q = np.array([0.1, 1.2, 0.3]), np.array([0.0, 0.0, 0.0, 1.0])
    return (format_wrist_line("right", p, q, frame=k) + b"\n"
            + format_landmarks_line("right", np.full(63, 0.01), frame=k) + b"\n")


@pytest.fixture
def capture(tmp_path):
    cap = Capture(CaptureConfig(out=tmp_path / "s.mcap", quest=QuestServerConfig(tcp_port=0, udp_port=0))).open().start()
    stopped = []
    cap.stop_once = lambda why: stopped.append(why) or cap.stop(why)
    yield cap
    if not stopped:
        cap.stop("test failed")


def test_floods_slow_clients_crowds_and_churn_leave_a_good_headset_recorded(capture, tmp_path):
    addr = capture.quest.tcp_address
    # A byte-a-second client (sped up: a byte every 50 ms), holding its connection open throughout.
    slow = socket.create_connection(addr)
    dribbled = b"Right wrist:, 0.1, 0.2"

    def dribble() -> None:
        for b in dribbled:
            time.sleep(0.05)
            slow.sendall(bytes([b]))

    t_slow = threading.Thread(target=dribble)
    t_slow.start()
    # Two 1 MB lines without a newline: each connection is dropped at the 16 kB cap, its head kept.
    for _ in range(2):
        with socket.create_connection(addr) as big:
            try:
                big.sendall(b"Right wrist:, " + b"9" * (1 << 20))
            except OSError:
                pass  # the receiver hung up mid-send: what it should do
    # 32 clients at once, each a few good and bad lines, then connect/close churn.
    crowd = [socket.create_connection(addr) for _ in range(32)]
    for i, s in enumerate(crowd):
        s.sendall(_good_lines(i) + b"garbage\xff\n")
    for _ in range(100):
        socket.create_connection(addr).close()
    # The headset, beside all of them.
    with socket.create_connection(addr) as good:
        for k in range(50):
            good.sendall(_good_lines(1000 + k))
    for s in crowd:
        s.close()
    assert wait_until(lambda: capture.quest.counters().get("vr/packets/right", 0) >= 32 + 50)
    t_slow.join()  # all of its bytes sent (an idle machine gets here before half of them were)
    slow.close()
    assert wait_until(lambda: capture.quest.counters().get("vr/connections", 0) >= 1 + 2 + 32 + 100 + 1)
    summary = capture.stop_once("test over")
    c = summary.counters
    assert c.get("vr/server_errors", 0) == 0
    assert c["vr/rejected/too_long"] == 2
    assert c["vr/packets/right"] == 32 + 50  # every good update from the crowd and the headset
    assert c["vr/probes"] >= 100  # the churn: connections that sent nothing
    with SessionReader([tmp_path / "s.mcap"]) as r:
        raws = [m.msg for m in r.messages([topics.VR_RAW])]
        events = [m.msg.text for m in r.messages([topics.SESSION_EVENTS])]
    assert sum(1 for x in raws if x.reject_reason == "too_long" and len(x.data) <= 16 * 1024) == 2
    assert any(x.reject_reason == "incomplete" and x.data == dribbled for x in raws)  # the slow one, whole
    assert sum("a line longer than" in e for e in events) == 2
