"""A lab's reference server is single-threaded: it serves one connection at a time. Everything levr
does with one (replay, teleop, capture's state logging) goes over one connection, polling GET_STATE
between the commands; a second client is told why it cannot connect, in one sentence."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from levr_log.capture.robot_state import RobotStateConfig, RobotStateSource
from levr_log.log import SessionReader, topics
from levr_log.models import franka
from levr_log.robot import RobotClient
from levr_log.robot.client import RobotError
from tests.fixtures.wait import DEADLINE_S, wait_until
from tests.robot.reference_server import ReferenceServer


def test_the_stand_in_serves_one_connection_at_a_time(reference):
    first = socket.create_connection(("127.0.0.1", reference.port), timeout=2)
    first.sendall(b"GET_STATE\n")
    assert first.recv(4096).startswith(b"STATE ")
    second = socket.create_connection(("127.0.0.1", reference.port), timeout=0.5)  # the backlog takes it
    second.sendall(b"GET_STATE\n")
    with pytest.raises(TimeoutError):
        second.recv(4096)  # ... and nobody answers while the first is connected
    first.sendall(b"DISCONNECT\n")
    first.close()
    second.settimeout(2)
    assert second.recv(4096).startswith(b"STATE ")
    second.close()


def test_a_second_levr_client_gets_one_sentence_why(reference):
    with RobotClient(port=reference.port):
        with pytest.raises(RobotError) as e:
            RobotClient(port=reference.port, timeout_s=0.5)
    msg = str(e.value)
    assert "did not answer" in msg and "one connection at a time" in msg and "\n" not in msg


def test_shared_clients_are_one_connection(reference):
    a = RobotClient.shared("127.0.0.1", reference.port)
    b = RobotClient.shared("127.0.0.1", reference.port)
    assert a is b
    a.close()
    assert b.get_state().q.shape == (7,)  # still open for the other user
    b.close()
    assert RobotClient.shared("127.0.0.1", reference.port) is not a  # a fresh one after the last close
    RobotClient._registry.pop(("127.0.0.1", reference.port)).close()


def test_state_logging_polls_on_the_command_connection_between_commands(reference):
    """Capture's robot state and a sender of SET_POSITION at 70 Hz, over one connection."""
    got = []
    client = RobotClient.shared("127.0.0.1", reference.port)
    src = RobotStateSource(RobotStateConfig(f"127.0.0.1:{reference.port}"),
                           lambda topic, msg, mono, pub=None: got.append((topic, msg))).connect()
    src.start()
    target = np.array(franka.Q_HOME_RAD)

    def n_states() -> int:
        return sum(1 for t, _ in list(got) if t == topics.ROBOT_ARM_STATE)

    sent = 0
    deadline = time.monotonic() + DEADLINE_S
    # A number of commands (2 s at 70 Hz), not of seconds, and on until the poller has a few states:
    # how many polls fit between the commands is the machine's speed.
    while sent < 140 or (n_states() < 10 and time.monotonic() < deadline):
        assert client.set_arm(target + 0.05 * np.sin(sent / 20)).line() == "OK"
        sent += 1
        time.sleep(1 / 70)
    counters = src.counters()
    src.stop()
    client.close()
    states = [m for t, m in got if t == topics.ROBOT_ARM_STATE]
    assert reference.connections_served <= 1 and sent >= 140
    assert len(states) >= 10, "the poller got its share of the connection"
    assert counters["robot/poll_rate_hz"] > 0
    polls = sum(1 for line in reference.received if line == "GET_STATE")
    assert polls >= len(states) and reference.received.count("HELLO levr/" + __import__("levr_log").__version__) == 1


@pytest.mark.slow
def test_teleop_and_replay_work_against_a_one_connection_server(tmp_path):
    """`levr teleop --robot` and `levr replay --to robot --yes` against the stand-in."""
    from levr_log.capture.sim_quest.motion import orange_cube
    from tests.live.helpers import assert_accounted, run_live

    ref = ReferenceServer()
    try:
        run = run_live(tmp_path / "ref.mcap", ref.port, orange_cube(seed=0), seconds=3.0, stop_when_streamed=True)
        assert_accounted(run.summary.counters, 210)  # every frame sent, superseded or failed, and counted
        assert run.summary.counters["sent"] > 20
        with SessionReader([run.out]) as r:
            arm = [m for m in r.messages([topics.ROBOT_ARM_STATE])]
            events = [m.msg.text for m in r.messages([topics.SESSION_EVENTS])]
        assert len(arm) > 10 and any("polled on the command connection" in e for e in events)
        res = subprocess.run([sys.executable, "-m", "levr_log.cli", "replay", str(run.out), "--to", "robot",
                              "--port", str(ref.port), "--yes", "--speed", "4"], capture_output=True, text=True,
                             timeout=300, stdin=subprocess.DEVNULL)
        assert res.returncode == 0, res.stderr
        assert "replayed" in res.stdout
    finally:
        ref.close()


def test_server_shrugs_off_a_client_that_vanishes_mid_reply(fast_server, capfd, monkeypatch):
    """A client that sends garbage and closes before the ERROR reply: a normal disconnect, no traceback."""
    died = []
    monkeypatch.setattr(threading, "excepthook", lambda args: died.append(args.exc_type.__name__))
    for _ in range(20):
        s = socket.create_connection(("127.0.0.1", fast_server.port))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        s.sendall(b"NONSENSE " + b"x" * 64 + b"\n" * 200)
        s.close()  # RST: the server's replies hit a dead socket
    with RobotClient(port=fast_server.port) as c:  # accepted after them
        assert c.get_state().q.shape == (7,)  # still serving
    # Every connection has been served and dropped (not a fixed wait: a busy machine is slower).
    assert wait_until(lambda: not fast_server._conns, 10)
    err = capfd.readouterr().err
    assert not died, died
    assert "Traceback" not in err and "BrokenPipe" not in err


def test_threads_share_one_client_safely(reference):
    """Requests from several threads never mix their replies."""
    c = RobotClient(port=reference.port)
    errors = []

    def worker():
        try:
            for _ in range(50):
                assert c.get_state().q.shape == (7,)
                assert c.stop().line() == "OK"
        except BaseException as e:  # noqa: BLE001
            errors.append(e)

    ts = [threading.Thread(target=worker) for _ in range(3)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    c.close()
    assert not errors
