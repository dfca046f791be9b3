"""A client that vanishes while `levr serve-robot` answers it is a normal disconnect: the process's
stderr stays empty (no BrokenPipeError traceback from a connection thread), the log records one
CLIENT_DISCONNECTED line per connection saying how it went, and the server keeps serving."""

from __future__ import annotations

import signal
import socket
import struct
import subprocess
import sys

from levr_log.log import SessionReader, topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.robot import RobotClient
from tests.fixtures.net import free_port

N_VANISHING = 30


def test_serve_robot_process_shrugs_off_clients_that_vanish_mid_reply(tmp_path):
    log = tmp_path / "state.mcap"
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "levr_log.cli", "serve-robot", "--port", str(port), "--fast",
                             "--log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "levr serve-robot" in proc.stdout.readline()
        for _ in range(N_VANISHING):
            s = socket.create_connection(("127.0.0.1", port), timeout=5)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close = RST
            s.sendall(b"NONSENSE " + b"x" * 64 + b"\n" * 300)  # 300 ERROR replies to write
            s.close()
        with RobotClient(port=port) as c:
            assert c.get_state().q.shape == (7,)  # still serving
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert err.strip() == "", err  # not a traceback, not a line
    with SessionReader([log]) as r:
        gone = [m.msg.text for m in r.messages([topics.SESSION_EVENTS])
                if m.msg.kind == pb.SessionEvent.CLIENT_DISCONNECTED]
    assert len(gone) == N_VANISHING + 1  # one line per connection, ours included
    assert all("\n" not in g for g in gone)
    # The reset reaches the server while it writes the ERROR replies (or, on a slow machine, while
    # it reads): either way a disconnect with its reason, and ours a clean DISCONNECT.
    assert sum("went away during a reply" in g or "gone (" in g for g in gone) == N_VANISHING
