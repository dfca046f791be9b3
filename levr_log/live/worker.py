"""Where live teleop runs the retargeting pipeline: inline, or in a process of its own.

In one interpreter the pipeline (numpy, Pinocchio, SLSQP: ~2 ms a frame) competes for the GIL with
the Quest receiver, the 1 kHz robot-state reader and the recorder, and a frame waits for them as
often as they wait for it. `RetargetProcess` runs the same `RetargetPipeline` in a spawned process:
the receiver hands each step over a pipe (a few microseconds) and a reader thread takes the outputs
back. The steps reach the process in the order they were submitted (frames and the events that
shape them: ANCHOR, clutch), so its outputs are exactly those of the inline pipeline — and of
`levr retarget` on the recording.

A live pipeline must not fall behind the operator: on a starved host (CI beside a Ray cluster) the
process took every frame in order and ran up to 2.4 s late, so the robot got seconds-old commands.
A frame of the retargeted hand received more than LATE_S ago is skipped when a newer one is already
waiting: the latency stays near LATE_S however slow the host, and the skip goes back to the caller
as a FRAME_SKIPPED event, recorded just before the frame, which makes `levr retarget` skip it too.

Fail closed: if the process dies, every step in flight and every later one comes back as an error
(nothing is sent for it: the robot keeps its last target and its watchdog holds).
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import time
from collections import deque
from collections.abc import Callable

from google.protobuf.message import Message

from levr_log.errors import UserError
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import RetargetPipeline

# (context, outputs, retargeted_mono_ns, error): what every submitted step comes back as.
OnResult = Callable[[object, list[tuple[str, Message]], int, str | None], None]
START_TIMEOUT_S = 120.0  # importing Pinocchio and building the models, on a slow, busy machine
LATE_S = 0.1  # a frame this old (since it was received) gives way to a newer one waiting


class InlineRetarget:
    """The pipeline on the caller's thread: `on_result` runs before `submit` returns."""

    def __init__(self, pipeline: RetargetPipeline, on_result: OnResult, clock=time.monotonic_ns) -> None:
        self.pipeline = pipeline
        self.on_result = on_result
        self.clock = clock  # stamps "retargeted"; lockstep collection passes the sim's clock

    def submit(self, topic: str, msg: Message, log_ns: int, ctx: object = None,
               received_mono_ns: int | None = None) -> None:
        """Step `msg` now (never late: the caller waits for it)."""
        try:
            outputs = self.pipeline.step(topic, msg, log_ns)
        except Exception as e:  # noqa: BLE001 — a retargeting bug must not move the robot
            self.on_result(ctx, [], 0, f"{type(e).__name__}: {e}")
            return
        self.on_result(ctx, outputs, self.clock(), None)

    def drain(self, timeout_s: float = 5.0) -> bool:
        return True

    def close(self) -> None:
        pass


def _serve(conn, params_yaml: str, robot_yaml: str, robot_label: str) -> None:
    """The child: build the pipeline, then step whatever arrives until told to stop."""
    # Ctrl-C reaches the terminal's whole foreground group, and a supervisor's SIGTERM often the
    # whole process group: the parent turns either into a clean stop that takes this process's
    # backlog, so it must outlive them. It ends when told to, or when the parent's pipe closes.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    from levr_log.embodiment import parse_embodiment
    from levr_log.retarget.params import parse_params

    try:
        params = parse_params(params_yaml, "teleop's parameters")
        pipeline = RetargetPipeline(params, parse_embodiment(robot_yaml, source="teleop's embodiment", label=robot_label))
    except Exception as e:  # noqa: BLE001 — reported to the parent as one sentence
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready", params.hash, pipeline.robot.hash))
    waiting: deque = deque()
    last_taken_ns = None  # log time of the last frame retargeted
    while True:
        try:
            if not waiting:
                waiting.append(conn.recv())
            while conn.poll():  # everything already sent: whether a newer frame waits
                waiting.append(conn.recv())
        except (EOFError, OSError):
            return
        item = waiting.popleft()
        if item is None:
            return
        seq, topic, kind, data, log_ns, received_ns = item
        try:
            msg = getattr(pb, kind).FromString(data)
            if topic == pipeline.hand_topic and _late(received_ns, log_ns, last_taken_ns, topic, waiting):
                skipped = pb.SessionEvent(kind=pb.SessionEvent.FRAME_SKIPPED, source="teleop",
                                          text=f"live retargeting skipped a frame received "
                                               f"{(time.monotonic_ns() - received_ns) / 1e6:.0f} ms ago")
                pipeline.step(topics.SESSION_EVENTS, skipped, log_ns - 1)
                pipeline.step(topic, msg, log_ns)  # the pipeline skips it, as offline will
                outputs, error = [(topics.SESSION_EVENTS, skipped)], None
            else:
                if topic == pipeline.hand_topic:
                    last_taken_ns = log_ns
                outputs, error = pipeline.step(topic, msg, log_ns), None
        except Exception as e:  # noqa: BLE001 — the parent fails the frame closed
            outputs, error = [], f"{type(e).__name__}: {e}"
        done_ns = time.monotonic_ns()
        try:
            conn.send((seq, [(t, type(m).__name__, m.SerializeToString()) for t, m in outputs], done_ns, error))
        except (BrokenPipeError, OSError):
            return  # the parent is gone


def _late(received_ns: int, log_ns: int, last_taken_ns: int | None, topic: str, waiting) -> bool:
    """Skip this frame: older than LATE_S, a newer frame of its hand waits, and it is not after a
    frame of the same receive time that was taken (a recv() of several frames gives them one time,
    and FRAME_SKIPPED skips the *next* frame offline: the skipped ones must come first)."""
    return (time.monotonic_ns() - received_ns > LATE_S * 1e9 and log_ns != last_taken_ns
            and any(w is not None and w[1] == topic for w in waiting))


class RetargetProcess:
    """The pipeline in a spawned process; `on_result` runs on this object's reader thread."""

    def __init__(self, pipeline: RetargetPipeline, on_result: OnResult) -> None:
        self.on_result = on_result
        ctx = mp.get_context("spawn")  # never fork a process that runs threads
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, name="levr-retarget", daemon=True,
                                 args=(child, pipeline.params.to_yaml(), pipeline.robot.to_yaml(), pipeline.robot.name))
        self._proc.start()
        child.close()
        if not self._conn.poll(START_TIMEOUT_S):
            self._proc.kill()
            raise UserError(f"the retargeting process did not start within {START_TIMEOUT_S:g} s")
        try:
            hello = self._conn.recv()
        except EOFError:
            raise UserError(f"the retargeting process exited while starting (exit code {self._proc.exitcode})") from None
        if hello[0] != "ready":
            raise UserError(f"the retargeting process cannot build the pipeline: {hello[1]}")
        if (hello[1], hello[2]) != (pipeline.params.hash, pipeline.robot.hash):
            # Same parameters and robot, or its outputs would not be the recording's re-retargeting.
            self._proc.kill()
            raise UserError("the retargeting process rebuilt different parameters or embodiment from their YAML")
        self._seq = 0
        self._pending: dict[int, object] = {}
        self._results = 0  # results handled so far: drain() waits while this moves
        self._lock = threading.Lock()
        self._idle = threading.Condition(self._lock)
        self._dead: str | None = None
        self._reader = threading.Thread(target=self._read, name="levr-retarget-results", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def submit(self, topic: str, msg: Message, log_ns: int, ctx: object = None,
               received_mono_ns: int | None = None) -> None:
        """Step `msg` in order; `received_mono_ns` (a frame's receive time, default now) is what
        its lateness is counted from."""
        received = time.monotonic_ns() if received_mono_ns is None else received_mono_ns
        with self._lock:
            if self._dead is None:
                seq = self._seq
                self._seq += 1
                self._pending[seq] = ctx
                try:
                    # Protobuf bytes, not pickles: levr's generated module does not pickle by name.
                    self._conn.send((seq, topic, type(msg).__name__, msg.SerializeToString(), log_ns, received))
                    return
                except (OSError, ValueError) as e:
                    self._pending.pop(seq, None)
                    self._dead = f"the retargeting process died ({type(e).__name__} on its pipe)"
            why = self._dead
        self.on_result(ctx, [], 0, why)

    def _read(self) -> None:
        while True:
            try:
                seq, raw, retargeted_ns, error = self._conn.recv()
                outputs = [(t, getattr(pb, kind).FromString(data)) for t, kind, data in raw]
            except (EOFError, OSError, ValueError):
                break
            with self._lock:
                ctx = self._pending.get(seq)
            self.on_result(ctx, outputs, retargeted_ns, error)
            with self._lock:  # done only once its result is handled: drain() waits for that
                self._pending.pop(seq, None)
                self._results += 1
                self._idle.notify_all()
        self._proc.join(1.0)
        with self._lock:
            self._dead = self._dead or f"the retargeting process died (exit code {self._proc.exitcode})"
            lost, self._pending = list(self._pending.values()), {}
            self._idle.notify_all()
        for ctx in lost:
            self.on_result(ctx, [], 0, self._dead)

    def drain(self, timeout_s: float = 5.0) -> bool:
        """Wait until every submitted step has come back (True), or until none has come back for
        `timeout_s` (False): a backlog a busy machine built up is taken whole, however long it is,
        while a process that stopped answering costs only the timeout."""
        with self._lock:
            while self._pending:
                before = self._results
                self._idle.wait(timeout_s)
                if self._results == before and self._pending:
                    return False
        return True

    def close(self) -> None:
        with self._lock:
            self._dead = self._dead or "closed"
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(5.0)
        self._conn.close()
        self._reader.join(5.0)
