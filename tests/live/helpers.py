"""Running live mode in-process for tests: a sim robot server, run_teleop on a thread, a stand-in Quest."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levr_log.capture.quest.server import QuestServerConfig
from levr_log.capture.sim_quest.stream import DIALECTS, SimQuestConfig, stream_motion
from levr_log.live import TeleopConfig, run_teleop
from levr_log.log import SessionReader
from tests.fixtures.wait import wait_until


@dataclass
class LiveRun:
    summary: object
    teleop: object
    out: Path


def taken(teleop) -> int:
    """Tracking frames of the retargeted hand that teleop has been through (each is offered to the
    robot or failed to retarget)."""
    c = dict(teleop.counters)  # one C call: the teleop threads may add a key meanwhile
    return c.get("offered", 0) + c.get("failed/retarget", 0) + c.get("skipped/late", 0)


def settled(teleop) -> bool:
    """Every frame offered to the robot was sent, superseded by a newer one, or failed."""
    c = dict(teleop.counters)
    return (c.get("sent", 0) + c.get("superseded", 0) + c.get("not_sent/closing", 0) + c.get("failed/robot", 0)
            + c.get("failed/invalid target", 0)) >= c.get("offered", 0)


def after_frame(teleop, k: int) -> None:
    """Wait until teleop has taken frame `k` (from `on_update(k, teleop)`, which runs once frame k is
    sent and before frame k+1 is): what the operator does then affects frame k+1 on, exactly, however
    late a busy machine retargets."""
    assert wait_until(lambda: taken(teleop) >= k + 1), f"teleop did not take frame {k}"


def run_live(out: Path, robot_port: int, motion, *, seconds: float, dialect: str = "hts",
             during=None, on_update=None, duration_s: float | None = None, sim_cameras: bool = False,
             stop_when_streamed: bool = True, robot: str | None = None, robot_config: str | None = None,
             retarget_process: bool = True) -> LiveRun:
    """Teleop for the stand-in Quest's `motion` streamed for `seconds`; `during(teleop)` runs alongside,
    `on_update(k, teleop)` on the stand-in's thread after it sent frame k (see `after_frame`).
    `stop_when_streamed`: stop teleop once it has taken and settled every frame streamed (as an
    operator would stop after the motion), however long the machine took, so the counts are exact;
    otherwise after `duration_s` (by default the stream's length plus some slack)."""
    ready = threading.Event()
    box: dict = {}

    def on_ready(cap):
        box["cap"] = cap
        ready.set()

    cfg = TeleopConfig(out=out, robot=robot or f"127.0.0.1:{robot_port}", robot_config=robot_config,
                       key_clutch=False, sim_cameras=sim_cameras, retarget_process=retarget_process,
                       # A backstop only when stopping on the stream: the helper stops it.
                       duration_s=duration_s or seconds + (600.0 if stop_when_streamed else 4.0),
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
    tap = cap.tap
    while not hasattr(tap, "__self__"):  # unwrap the sim's OutcomeTap
        tap = tap.tap
    teleop = tap.__self__
    port = cap.quest.tcp_address[1]
    hands = ("right",) if dialect == "legacy" else ("right", "left")
    def stream():
        try:
            box["report"] = stream_motion(SimQuestConfig(port=port, dialect=DIALECTS[dialect], hands=hands), motion,
                                          seconds, on_update=(lambda k: on_update(k, teleop)) if on_update else None)
        except BaseException as e:  # noqa: BLE001 — re-raised in the test thread
            box["error"] = e

    streamer = threading.Thread(target=stream, daemon=True)
    streamer.start()
    try:
        if during:
            during(teleop)
        streamer.join(seconds + 120)
        if stop_when_streamed and "report" in box:
            frames = box["report"].packets["right"]  # the retargeted hand's frames, one per update
            wait_until(lambda: taken(teleop) >= frames and settled(teleop), 60)  # the test's asserts say what is missing
    finally:
        if stop_when_streamed:
            cap.config.duration_s = 0.0  # the capture's wait loop stops at its next look
    th.join(seconds + 120)
    if "error" in box:
        raise box["error"]
    return LiveRun(box["summary"], teleop, out)


def assert_accounted(counters: dict, frames: int) -> None:
    """Every frame was retargeted or skipped as late, and every retargeted one went to the robot or is
    counted as not sent, and why."""
    c = counters
    assert c["offered"] == frames - c.get("failed/retarget", 0) - c.get("skipped/late", 0)
    assert c["sent"] + c.get("superseded", 0) + c.get("not_sent/closing", 0) + c.get("failed/robot", 0) \
        == c["offered"]
    # How many a busy machine superseded (the robot still busy with the previous one) is its speed;
    # that commands went out and the newest was not dropped on closing is not.
    assert c["sent"] > 0 and c.get("not_sent/closing", 0) == 0


def kept_frames(path: Path) -> list[int]:
    """Indices (in log order) of the right hand's frames that live retargeting took: all but those a
    FRAME_SKIPPED event 1 ns before them names (a starved host; levr_log/live/worker.py)."""
    from levr_log.log import topics as t
    from levr_log.log.pb import levr_pb2 as pb

    frames = [ts for ts, _ in read(path, t.VR_RIGHT_HAND)]
    skipped: set[int] = set()
    for ts, ev in read(path, t.SESSION_EVENTS):
        if ev.kind == pb.SessionEvent.FRAME_SKIPPED:  # the first frame at ts + 1 not yet skipped
            skipped.add(next(i for i, f in enumerate(frames) if f == ts + 1 and i not in skipped))
    return [i for i in range(len(frames)) if i not in skipped]


def read(path: Path, topic: str) -> list:
    with SessionReader([path]) as r:
        return [(m.log_time_ns, m.msg) for m in r.messages([topic])]


def positions(path: Path, topic: str) -> np.ndarray:
    return np.array([list(m.position) for _, m in read(path, topic)])


__all__ = ["LiveRun", "after_frame", "assert_accounted", "positions", "read", "run_live", "settled", "taken"]
