"""Running live mode in-process for tests: a sim robot server, run_teleop on a thread, a stand-in Quest."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levr_log.capture.quest.server import QuestServerConfig
from levr_log.capture.sim_quest.stream import DIALECTS, SimQuestConfig, stream_motion
from levr_log.live import TeleopConfig, run_teleop
from levr_log.log import SessionReader


@dataclass
class LiveRun:
    summary: object
    teleop: object
    out: Path


def run_live(out: Path, robot_port: int, motion, *, seconds: float, dialect: str = "hts",
             during=None, duration_s: float | None = None, sim_cameras: bool = False,
             stop_when_streamed: bool = False) -> LiveRun:
    """Teleop for the stand-in Quest's `motion` streamed for `seconds`; `during(teleop)` runs alongside.
    `stop_when_streamed`: stop teleop half a second after the last frame (as an operator would),
    however long the machine took to stream them, instead of after a fixed duration."""
    ready = threading.Event()
    box: dict = {}

    def on_ready(cap):
        box["cap"] = cap
        ready.set()

    cfg = TeleopConfig(out=out, robot=f"127.0.0.1:{robot_port}", key_clutch=False, sim_cameras=sim_cameras,
                       duration_s=duration_s or seconds + 4.0,  # slack for a busy machine
                       quest=QuestServerConfig(tcp_port=0, udp_port=None))

    def target():
        try:
            box["summary"] = run_teleop(cfg, on_ready=on_ready)
        except BaseException as e:  # noqa: BLE001 — re-raised in the test thread
            box["error"] = e
            ready.set()

    th = threading.Thread(target=target, daemon=True)
    th.start()
    assert ready.wait(30), "teleop did not start"
    if "error" in box:
        raise box["error"]
    cap = box["cap"]
    teleop = cap.tap.__self__
    port = cap.quest.tcp_address[1]
    hands = ("right",) if dialect == "legacy" else ("right", "left")
    def stream():
        try:
            stream_motion(SimQuestConfig(port=port, dialect=DIALECTS[dialect], hands=hands), motion, seconds)
        except BaseException as e:  # noqa: BLE001 — re-raised in the test thread
            box["error"] = e

    streamer = threading.Thread(target=stream, daemon=True)
    streamer.start()
    if during:
        during(teleop)
    streamer.join(seconds + 30)
    if stop_when_streamed:
        time.sleep(0.5)
        cap.config.duration_s = 0.0  # the capture's wait loop stops at its next look
    th.join(seconds + 60)
    if "error" in box:
        raise box["error"]
    return LiveRun(box["summary"], teleop, out)


def read(path: Path, topic: str) -> list:
    with SessionReader([path]) as r:
        return [(m.log_time_ns, m.msg) for m in r.messages([topic])]


def positions(path: Path, topic: str) -> np.ndarray:
    return np.array([list(m.position) for _, m in read(path, topic)])


__all__ = ["LiveRun", "positions", "read", "run_live"]
