"""Stand-in Quest sessions for the export tests, built once per test run (they take a few seconds)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fixtures.sessions import build_session

CAMERAS = ("overhead", "third_person", "wrist")
# Cameras are not synchronised in a real rig: offsets within half a frame.
OFFSETS_MS = (0.0, 7.0, -11.0)

os.environ.setdefault("HF_HUB_OFFLINE", "1")


@pytest.fixture(scope="session")
def sessions_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("sessions")


def _build(d: Path, name: str, **kw) -> Path:
    p = d / f"{name}.mcap"
    if not p.exists():
        build_session(p, **kw)
    return p


@pytest.fixture(scope="session")
def quest_sessions(sessions_dir) -> list[Path]:
    """Two stand-in Quest sessions: 3 noisy PNG cameras, 1 kHz arm, 100 Hz hand, retarget outputs, commands."""
    common = dict(cameras=CAMERAS, camera_offset_ms=OFFSETS_MS, retarget=True, commands=True, hand_commands=True,
                  seconds=2.0, calibration=((0.3, -0.1, -0.9), (0.0, 0.0, 0.0871557, 0.9961947)))
    return [
        _build(sessions_dir, "quest_a", seed=0, **common),
        _build(sessions_dir, "quest_b", seed=1, motion="pinch_cycle", hands=("right", "left"), **common),
    ]


@pytest.fixture(scope="session")
def build(sessions_dir):
    """Build (and cache) a session with builder overrides."""
    def make(name: str, **kw) -> Path:
        return _build(sessions_dir, name, **kw)

    return make


def levr(*args: str, env: dict | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    e = {**os.environ, "HF_HUB_OFFLINE": "1", **(env or {})}
    return subprocess.run([sys.executable, "-m", "levr_log.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=e)
