"""Real LeRobot CLIs against levr's plugins, a real sim robot server and the stand-in Quest."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from levr_log.capture.sim_quest.motion import orange_cube
from levr_log.capture.sim_quest.stream import DIALECTS, SimQuestConfig, stream_motion
from tests.fixtures.net import free_port

BIN = Path(sys.executable).parent
ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "HF_HUB_DISABLE_TELEMETRY": "1"}


def wait_port(port: int, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"process exited with {proc.returncode} before listening on {port}")
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return
        except OSError:
            time.sleep(0.3)
    raise AssertionError(f"nothing listened on {port} within {timeout_s} s")


class Server:
    def __init__(self, tmp: Path, embodiment: str | None = None) -> None:
        self.port = free_port()
        self.log = tmp / "server_state.mcap"
        self.out = open(tmp / "server.out", "w")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [str(BIN / "levr"), "serve-robot", "--port", str(self.port), "--log", str(self.log),
             *(["--embodiment", embodiment] if embodiment else [])],
            stdout=self.out, stderr=subprocess.STDOUT, env=ENV,
        )
        wait_port(self.port, self.proc, 60)

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.out.close()


@pytest.fixture(scope="package")
def sim_server(tmp_path_factory):
    server = Server(tmp_path_factory.mktemp("server"))
    yield server
    server.stop()


def run_cli(args: list[str], *, quest_port: int | None, quest_seconds: float, timeout_s: float = 400,
            log: Path) -> subprocess.CompletedProcess:
    """Run a lerobot-* CLI; when `quest_port` is given, stream the stand-in Quest to it once it listens."""
    with open(log, "w") as out:
        proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, env=ENV, cwd=log.parent)
        streamer = None
        if quest_port is not None:
            wait_port(quest_port, proc)
            cfg = SimQuestConfig(port=quest_port, dialect=DIALECTS["hts"], hands=("right", "left"))
            streamer = threading.Thread(target=stream_motion, args=(cfg, orange_cube(), quest_seconds), daemon=True)
            streamer.start()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise AssertionError(f"{args[0]} did not finish in {timeout_s} s; see {log}") from None
        if streamer is not None:
            streamer.join(quest_seconds + 30)
    return subprocess.CompletedProcess(args, proc.returncode, log.read_text(), "")


@pytest.fixture(scope="package")
def tiny_act(tmp_path_factory) -> Path:
    """A tiny ACT checkpoint (levr export → lerobot-train, 2 steps, CPU), trained once for the package."""
    from tests.fixtures.policies import train_tiny_act

    return train_tiny_act(tmp_path_factory.mktemp("act"))
