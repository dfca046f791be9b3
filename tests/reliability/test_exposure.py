"""Exposure: a Quest receiver strangers can reach says so and takes `--allow ADDR` (other peers'
connections and datagrams are dropped, counted, and one event each); the robot secret is never
written to a file or a stream, and the server compares it in constant time."""

from __future__ import annotations

import inspect
import socket

import numpy as np
import pytest

from levr_log.capture.quest.protocol import format_landmarks_line, format_wrist_line
from levr_log.capture.quest.server import QuestServerConfig, exposure_warning, parse_allow
from levr_log.capture.session import Capture, CaptureConfig
from levr_log.errors import UserError
from levr_log.log import SessionReader, topics
from tests.capture.helpers import run_levr
from tests.fixtures.wait import wait_until

UPDATE = (format_wrist_line("right", np.array([0.1, 1.2, 0.3]), np.array([0.0, 0.0, 0.0, 1.0])) + b"\n"
          + format_landmarks_line("right", np.full(63, 0.01)))


def _from(src_ip: str, kind: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, kind)
    s.bind((src_ip, 0))  # all of 127/8 is loopback: a second "machine" on this one
    return s


def test_allow_takes_the_headset_and_drops_everyone_else(tmp_path):
    cfg = QuestServerConfig(bind="127.0.0.1", tcp_port=0, udp_port=0, allow=parse_allow(["127.0.0.2"]))
    cap = Capture(CaptureConfig(out=tmp_path / "s.mcap", quest=cfg)).open().start()
    try:
        tcp, udp = cap.quest.tcp_address, cap.quest.udp_address
        for _ in range(3):  # a stranger over TCP: accepted by the kernel, closed at once
            s = _from("127.0.0.1", socket.SOCK_STREAM)
            s.connect(tcp)
            try:
                s.sendall(UPDATE + b"\n")
                assert s.recv(10) == b""
            except ConnectionResetError:
                pass
            s.close()
        with _from("127.0.0.1", socket.SOCK_DGRAM) as s:
            for _ in range(5):
                s.sendto(UPDATE, udp)
        with _from("127.0.0.2", socket.SOCK_DGRAM) as s:  # the headset
            for _ in range(4):
                s.sendto(UPDATE, udp)
        assert wait_until(lambda: cap.quest.counters().get("vr/packets/right", 0) >= 4
                          and cap.quest.counters().get("vr/refused/udp", 0) >= 5)
    finally:
        summary = cap.stop("test over")
    c = summary.counters
    assert c["vr/refused/tcp"] == 3 and c["vr/refused/udp"] == 5
    assert c["vr/packets/right"] == 4 and c.get("vr/connections", 0) == 0
    with SessionReader([tmp_path / "s.mcap"]) as r:
        raws = [m.msg.peer for m in r.messages([topics.VR_RAW])]
        events = [m.msg.text for m in r.messages([topics.SESSION_EVENTS])]
    assert raws and all(p.startswith("127.0.0.2:") for p in raws)  # nothing of the stranger's is recorded
    assert sum(e.startswith("refused") for e in events) == 1  # one event per stranger, however often it tries
    assert any("takes only 127.0.0.2" in e for e in events)


def test_the_warning_and_bad_addresses():
    assert exposure_warning(QuestServerConfig(bind="127.0.0.1")) is None
    w = exposure_warning(QuestServerConfig(bind="0.0.0.0"))
    assert "anyone on the network can inject hand poses" in w and "--allow" in w
    assert exposure_warning(QuestServerConfig(bind="0.0.0.0", allow=("192.168.1.42",))) is None
    assert parse_allow(["::ffff:10.0.0.1", "10.0.0.1 ", "fe80::1"]) == ("::ffff:a00:1", "10.0.0.1", "fe80::1")
    with pytest.raises(UserError, match="--allow 'headset' is not an IP address"):
        parse_allow(["headset"])


def test_capture_on_every_interface_warns_and_allow_quiets_it(tmp_path):
    r = run_levr("capture", "--out", str(tmp_path / "a.mcap"), "--bind", "0.0.0.0", "--tcp-port", "0",
                 "--udp-port", "0", "--duration", "0.5")
    assert r.returncode == 0, r.stderr
    assert "levr: warning: the Quest receiver listens on 0.0.0.0: anyone on the network can inject" in r.stderr
    r = run_levr("capture", "--out", str(tmp_path / "b.mcap"), "--bind", "0.0.0.0", "--allow", "192.0.2.7",
                 "--tcp-port", "0", "--udp-port", "0", "--duration", "0.5")
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    r = run_levr("teleop", "--out", str(tmp_path / "c.mcap"), "--allow", "not-an-ip", "--tcp-port", "0")
    assert r.returncode != 0 and r.stderr.strip() == "levr: --allow 'not-an-ip' is not an IP address (give the " \
        "headset's, e.g. --allow 192.168.1.42)", r.stderr


def test_the_server_compares_the_secret_in_constant_time():
    """The one place a secret is compared (the client only sends it)."""
    from levr_log.robot import client, server

    src = inspect.getsource(server._Connection.do_auth)
    assert "hmac.compare_digest" in src and "== secret" not in src and "secret ==" not in src
    assert "secret ==" not in inspect.getsource(client) and "== self.secret" not in inspect.getsource(client)
