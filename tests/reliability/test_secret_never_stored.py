"""The robot secret is never written anywhere: a real `levr teleop` (secret from LEVR_ROBOT_SECRET) and a real
`levr replay --to robot` (secret from --secret) against `levr serve-robot --secret` (logging), then every byte
they produced — each file raw, every MCAP record decompressed (messages, metadata, attachments, channels),
stdout and stderr — is searched for the secret, its hex and its base64."""

from __future__ import annotations

import base64
import signal
from pathlib import Path

import pytest
from mcap.stream_reader import StreamReader

from levr_log.robot.client import RobotClient
from tests.capture.helpers import ENV, Proc, run_levr
from tests.fixtures.net import free_port
from tests.fixtures.wait import peek, wait_until
from tests.reliability.crash_campaign import wait_port

SECRET = "k7-Qz91-levr-exposure-secret"
FORMS = [SECRET.encode(), SECRET.encode().hex().encode(), base64.b64encode(SECRET.encode()),
         base64.b64encode(SECRET.encode())[:-2]]  # base64 at other alignments would shift: the first 2/3 stays


def _leaks(blob: bytes) -> list[bytes]:
    return [f for f in FORMS if f in blob]


def _mcap_leaks(path: Path) -> list[str]:
    """Every record of the file, chunks decompressed: any field holding the secret."""
    found = []
    with open(path, "rb") as f:
        for record in StreamReader(f, emit_chunks=False).records:
            for name, value in vars(record).items():
                blob = value if isinstance(value, bytes) else str(value).encode()
                if _leaks(blob):
                    found.append(f"{path.name}: {type(record).__name__}.{name}")
    return found


def test_the_search_finds_a_secret_inside_a_compressed_chunk(tmp_path):
    from levr_log.log import SessionWriter, topics
    from levr_log.log.pb import levr_pb2 as pb

    path = tmp_path / "planted.mcap"
    with SessionWriter(path, live=False) as w:
        w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.NOTE, text=f"x{SECRET}" * 50), 1)
    assert not _leaks(path.read_bytes())  # zstd hides it from a raw grep...
    assert _mcap_leaks(path) == ["planted.mcap: Message.data"]  # ...not from this one


def test_the_secret_is_in_no_file_and_no_output(tmp_path):
    port = free_port()
    server = Proc("serve-robot", "--backend", "sim", "--port", str(port), "--secret", SECRET,
                  "--log", str(tmp_path / "server.mcap"))
    outputs: list[str] = []
    try:
        server.wait_for("levr serve-robot: backend")
        with pytest.raises(Exception, match="requires a secret"):  # auth is really on
            RobotClient(port=port, secret="")

        session, qport = tmp_path / "teleop.mcap", free_port()
        env = {**ENV, "LEVR_ROBOT_SECRET": SECRET}
        teleop = Proc("teleop", "--out", str(session), "--robot", f"127.0.0.1:{port}", "--tcp-port", str(qport),
                      "--udp-port", "-1", "--no-key-clutch", env=env)
        try:
            assert wait_port(qport, teleop.p), "levr teleop did not start"
            quest = Proc("sim-quest", "--motion", "orange_cube", "--duration", "60", "--port", str(qport))
            try:  # commands reach the robot: retarget outputs on disk for a second or so
                assert wait_until(lambda: session.exists() and peek(session).per_topic.get("/retarget/arm", 0) >= 20,
                                  timeout_s=120, every_s=0.5)
            finally:
                quest.p.send_signal(signal.SIGTERM)
                outputs += quest.finish(timeout=60)[1:]
        finally:
            teleop.p.send_signal(signal.SIGTERM)
            rc, out, err = teleop.finish(timeout=120)
        outputs += [out, err]
        assert rc == 0, err[-2000:]

        r = run_levr("replay", str(session), "--to", "robot", "--port", str(port), "--secret", SECRET, "--yes",
                     "--speed", "4", "--log", str(tmp_path / "replay.mcap"), timeout=300,
                     env={k: v for k, v in ENV.items() if k != "LEVR_ROBOT_SECRET"})
        outputs += [r.stdout, r.stderr]
        assert r.returncode == 0, r.stderr[-2000:]
    finally:
        server.p.send_signal(signal.SIGTERM)
        rc, out, err = server.finish(timeout=120)
    outputs += [out, err]
    assert rc == 0, err[-2000:]

    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {"server.mcap", "teleop.mcap", "replay.mcap"}
    assert not [p for p in files if p.name.endswith(".partial")]
    leaks = [f"{p.name} (raw)" for p in files if _leaks(p.read_bytes())]
    leaks += [x for p in files if p.suffix == ".mcap" for x in _mcap_leaks(p)]
    leaks += [f"output {i}" for i, o in enumerate(outputs) if _leaks(o.encode())]
    assert not leaks, leaks
