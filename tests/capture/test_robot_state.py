"""Robot state from a real `levr serve-robot` (sim backend, 1 kHz): every streamed tick logged,
hand state at 100 Hz, reconnection after the server comes back."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from levr_log.capture.robot_state import RobotStateConfig, RobotStateSource, split_address
from levr_log.embodiment import load_embodiment
from levr_log.errors import UserError
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from tests.capture.helpers import Proc, free_port, robot_server
from tests.fixtures.wait import wait_until

ROBOT = load_embodiment("franka_xhand")


class Sink:
    def __init__(self) -> None:
        self.items = []
        self.lock = threading.Lock()

    def __call__(self, topic, msg, mono_ns, publish_mono_ns=None):
        with self.lock:
            self.items.append((topic, msg, mono_ns, publish_mono_ns))

    def of(self, topic):
        with self.lock:
            return [(m, t, p) for tp, m, t, p in self.items if tp == topic]


def test_stream_is_logged_tick_by_tick():
    sink = Sink()
    with robot_server() as address:
        src = RobotStateSource(RobotStateConfig(address, arm_names=ROBOT.arm_joints, hand_names=ROBOT.ee_joints), sink).start()
        # A number of samples, not of seconds (a busy machine's sim runs behind real time).
        assert wait_until(lambda: len(sink.of(topics.ROBOT_ARM_STATE)) >= 1000, every_s=0.1)
        src.stop()
    arm = sink.of(topics.ROBOT_ARM_STATE)
    hand = sink.of(topics.ROBOT_HAND_STATE)
    assert len(arm) >= 1000
    ticks = [m.tick for m, _, _ in arm]
    assert ticks == sorted(set(ticks)), "in order, none repeated"
    # Every 1 kHz tick is logged, or counted as one the server skipped (a loaded server's sender
    # can fall behind its loop; the gap is the protocol's way of saying so). How many it skips is
    # the machine's load: only "most of them arrived" is asserted.
    missed = src.counters().get("robot/missed_samples", 0)
    assert len(ticks) + missed == ticks[-1] - ticks[0] + 1 and missed < len(ticks) / 2
    m, log_mono, pub_mono = arm[-1]
    assert list(m.names) == list(ROBOT.arm_joints) and m.group == "arm" and m.effort_unit == "Nm"
    assert len(m.position) == len(m.velocity) == len(m.effort) == 7 and len(m.ee_pose) == 16
    T = np.array(m.ee_pose).reshape(4, 4, order="F")
    assert np.allclose(T[3], [0, 0, 0, 1]) and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4)
    assert pub_mono <= log_mono, "acquisition precedes reception"
    logs = np.array([t for _, t, _ in arm])
    assert (np.diff(logs) >= 0).all()
    # Hand state at the XHand's 100 Hz: one for every 10 arm samples ...
    assert abs(len(hand) - len(arm) / 10) <= 2 + missed
    h = hand[0][0]
    assert list(h.names) == list(ROBOT.ee_joints) and len(h.position) == 12 and h.group == "hand"
    # ... 10 ms apart, or later by ticks that were missed (the next one received is taken).
    hd = np.diff([m.device_time_ns for m, _, _ in hand])
    assert (hd >= 9_500_000).all()
    assert (hd - 10_000_000).clip(min=0).sum() <= missed * 1_000_000 + len(hd) * 1_000  # (+ ns rounding)
    events = [m for m, _, _ in sink.of(topics.SESSION_EVENTS)]
    assert events[0].kind == pb.SessionEvent.CLIENT_CONNECTED and "stream at 1000 Hz" in events[0].text
    assert events[-1].kind == pb.SessionEvent.CLIENT_DISCONNECTED


def test_unreachable_server_is_one_sentence():
    port = free_port()
    with pytest.raises(UserError, match=f"cannot read robot state: .*127.0.0.1:{port}"):
        RobotStateSource(RobotStateConfig(f"127.0.0.1:{port}"), Sink()).connect()
    with pytest.raises(UserError, match="not HOST:PORT"):
        split_address("localhost:http")


def test_keeps_going_when_the_server_restarts():
    sink = Sink()
    port = free_port()
    first = Proc("serve-robot", "--port", str(port))
    first.wait_for("backend sim on", timeout=90)
    src = RobotStateSource(RobotStateConfig(f"127.0.0.1:{port}"), sink).start()
    assert wait_until(lambda: sink.of(topics.ROBOT_ARM_STATE), every_s=0.1)  # streaming from the first
    first.p.terminate()
    first.finish()
    n_before = len(sink.of(topics.ROBOT_ARM_STATE))
    second = Proc("serve-robot", "--port", str(port))
    try:
        second.wait_for("backend sim on", timeout=90)
        wait_until(lambda: len(sink.of(topics.ROBOT_ARM_STATE)) >= n_before + 500, every_s=0.1)
    finally:
        src.stop()
        second.p.terminate()
        second.finish()
    assert len(sink.of(topics.ROBOT_ARM_STATE)) >= n_before + 500, "samples resume after the restart"
    kinds = [m.kind for m, _, _ in sink.of(topics.SESSION_EVENTS)]
    assert kinds.count(pb.SessionEvent.CLIENT_CONNECTED) == 2
    assert src.counters()["robot/reconnects"] == 1

