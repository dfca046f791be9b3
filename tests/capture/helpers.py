"""Real processes for the capture tests: `levr capture`, `levr serve-robot`, free ports."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from tests.fixtures.net import free_port

LEVR = [sys.executable, "-m", "levr_log.cli"]
ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}


def run_levr(*args: str, timeout: float = 120, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*LEVR, *args], capture_output=True, text=True, timeout=timeout, env=env or ENV)


class Proc:
    """A background `levr ...` whose stdout is collected line by line."""

    def __init__(self, *args: str, env: dict | None = None) -> None:
        self.p = subprocess.Popen([*LEVR, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env=env or ENV)
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line)

    def wait_for(self, pattern: str, timeout: float = 60.0) -> re.Match:
        deadline = time.monotonic() + timeout
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            for line in list(self.lines):
                m = rx.search(line)
                if m:
                    return m
            if self.p.poll() is not None:
                time.sleep(0.2)
                break
            time.sleep(0.05)
        err = self.p.stderr.read() if self.p.poll() is not None and self.p.stderr else ""
        raise AssertionError(f"no {pattern!r} in output: {''.join(self.lines)[-2000:]} {err[-2000:]}")

    @property
    def stdout(self) -> str:
        return "".join(self.lines)

    def finish(self, timeout: float = 60.0) -> tuple[int, str, str]:
        rc = self.p.wait(timeout=timeout)
        self._t.join(timeout=5)
        err = self.p.stderr.read() if self.p.stderr else ""
        return rc, self.stdout, err

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()


def start_capture(out: Path, *args: str) -> tuple[Proc, int, int]:
    """`levr capture --out OUT` on free ports; returns the process and its TCP and UDP ports."""
    p = Proc("capture", "--out", str(out), "--tcp-port", "0", "--udp-port", "0", *args)
    m = p.wait_for(r"Quest on tcp [\d.]+:(\d+), udp [\d.]+:(\d+)")
    return p, int(m.group(1)), int(m.group(2))


@contextlib.contextmanager
def robot_server() -> Iterator[str]:
    """`levr serve-robot` (sim backend, 1 kHz) on a free port; yields "host:port"."""
    port = free_port()
    p = Proc("serve-robot", "--port", str(port))
    try:
        p.wait_for(r"backend sim on", timeout=90)
        yield f"127.0.0.1:{port}"
    finally:
        if p.p.poll() is None:
            p.p.terminate()
            try:
                p.p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
