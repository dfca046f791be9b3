"""Closing teleop takes the whole retargeting backlog a busy machine built up (the demo's export
refused a session whose last 4 s of frames were dropped after a fixed 5 s wait), and still gives up
on a process that stopped answering; the signals that stop teleop do not kill the process that holds
the backlog (CI's demo lost its last 2 s of frames that way)."""

from __future__ import annotations

import os
import signal
import threading
import time

from levr_log.capture.sim_quest.motion import orange_cube
from levr_log.embodiment import load_embodiment
from levr_log.live.worker import RetargetProcess
from levr_log.log import topics
from levr_log.retarget import RetargetPipeline, load_params
from tests.fixtures.sessions import hand_msg


def backlog(n: int) -> RetargetProcess:
    """The drain bookkeeping of a RetargetProcess with `n` steps out, no child process."""
    w = RetargetProcess.__new__(RetargetProcess)
    w._pending = {i: None for i in range(n)}
    w._results = 0
    w._lock = threading.Lock()
    w._idle = threading.Condition(w._lock)
    return w


def answer(w: RetargetProcess, n: int, every_s: float) -> threading.Thread:
    def run() -> None:
        for i in range(n):
            time.sleep(every_s)
            with w._lock:
                w._pending.pop(i, None)
                w._results += 1
                w._idle.notify_all()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_a_backlog_longer_than_the_timeout_is_taken_whole():
    w = backlog(30)
    t = answer(w, 30, 0.1)  # 3 s of results, one every 0.1 s; the timeout is 2 s of silence
    assert w.drain(timeout_s=2.0) is True and not w._pending
    t.join()


def test_a_process_that_stops_answering_costs_only_the_timeout():
    w = backlog(10)
    t = answer(w, 3, 0.05)  # three come back, then nothing
    t0 = time.monotonic()
    assert w.drain(timeout_s=0.5) is False
    assert len(w._pending) == 7 and time.monotonic() - t0 < 30  # bounded (generously: a busy machine)
    t.join()


def test_the_retargeting_process_outlives_the_signals_that_stop_teleop():
    """Ctrl-C goes to the terminal's whole foreground group and `levr demo` sends SIGTERM to
    teleop's group: both reach the child too. It must go on answering, so that teleop's clean stop
    can take its backlog (the child that died of them failed every frame still in it)."""
    results: list[tuple[object, list[str], str | None]] = []
    came = threading.Event()

    def on_result(ctx, outputs, retargeted_ns, error) -> None:
        results.append((ctx, [t for t, _ in outputs], error))
        came.set()

    w = RetargetProcess(RetargetPipeline(load_params(), load_embodiment()), on_result)
    try:
        os.kill(w.pid, signal.SIGINT)
        os.kill(w.pid, signal.SIGTERM)
        w.submit(topics.VR_RIGHT_HAND, hand_msg(orange_cube().frame(0.5, "right")), 1_000_000_000, "frame")
        assert came.wait(120), "no result came back"
        assert results == [("frame", [topics.RETARGET_ARM, topics.RETARGET_HAND], None)]
        assert w.drain(timeout_s=10.0) and w._proc.is_alive()
    finally:
        w.close()
    assert not w._proc.is_alive()  # and told to stop, it does


def test_late_frames_give_way_to_the_newest_and_offline_skips_the_same():
    """A stalled retargeting process (SIGSTOP: a starved host) wakes to frames received long ago: each
    one a newer frame waits behind is skipped (a FRAME_SKIPPED event for the caller to record), the
    newest is retargeted, and a pipeline fed those events offline gives the same outputs."""
    from levr_log.live.worker import LATE_S
    from levr_log.log.pb import levr_pb2 as pb

    results: list[tuple[object, list]] = []
    done = threading.Event()

    def on_result(ctx, outputs, retargeted_ns, error) -> None:
        assert error is None
        results.append((ctx, outputs))
        if ctx == "fresh 1":
            done.set()

    params, robot = load_params(), load_embodiment()
    w = RetargetProcess(RetargetPipeline(params, robot), on_result)
    frames = [hand_msg(orange_cube().frame(0.5 + i / 70, "right")) for i in range(8)]
    log_ns = [1_000_000_000 + i * 14_000_000 for i in range(8)]
    try:
        os.kill(w.pid, signal.SIGSTOP)
        try:
            old = time.monotonic_ns() - round(5 * LATE_S * 1e9)
            for i in range(6):  # all in the pipe before the process runs again
                w.submit(topics.VR_RIGHT_HAND, frames[i], log_ns[i], f"old {i}", received_mono_ns=old)
            now = time.monotonic_ns()
            for i in (6, 7):  # fresh: taken in order, even with a newer one waiting
                w.submit(topics.VR_RIGHT_HAND, frames[i], log_ns[i], f"fresh {i - 6}", received_mono_ns=now)
        finally:
            os.kill(w.pid, signal.SIGCONT)
        assert done.wait(120), "no result came back"
    finally:
        w.close()
    assert [c for c, _ in results] == [f"old {i}" for i in range(6)] + ["fresh 0", "fresh 1"]
    kinds = [[t for t, _ in out] for _, out in results]
    assert kinds == [[topics.SESSION_EVENTS]] * 6 + [[topics.RETARGET_ARM, topics.RETARGET_HAND]] * 2
    assert all(out[0][1].kind == pb.SessionEvent.FRAME_SKIPPED for _, out in results[:6])

    offline = RetargetPipeline(params, robot)  # the recording: each event 1 ns before its frame
    for i in range(8):
        if i < 6:
            offline.step(topics.SESSION_EVENTS, results[i][1][0][1], log_ns[i] - 1)
        out = offline.step(topics.VR_RIGHT_HAND, frames[i], log_ns[i])
        if i < 6:
            assert out == []
        else:
            live = results[i][1]
            assert [(t, list(m.position)) for t, m in out] == [(t, list(m.position)) for t, m in live]
