"""The recorder: one writer thread behind a bounded queue, so a slow disk never blocks a reader.

Producers (the Quest receiver, camera threads, the robot state reader, live mode) call `put`,
which never blocks: when the queue is full (by count or by bytes) the message is dropped and
counted per topic. About once a second the writer thread logs every counter to
`/capture/stats`, so a drop is always visible in the file, not only on the terminal.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.message import Message

from levr_log.log import SessionClock, SessionWriter, topics
from levr_log.log.pb import levr_pb2 as pb

_SMALL_MESSAGE_BYTES = 512  # queue accounting for anything that is not an image


@dataclass
class RecorderSummary:
    path: Path
    duration_s: float
    size_bytes: int
    written: dict[str, int]
    dropped: dict[str, int]
    counters: dict[str, int]
    error: str = ""

    @property
    def total_dropped(self) -> int:
        return sum(self.dropped.values())


@dataclass
class _Item:
    topic: str
    msg: Message
    mono_ns: int
    publish_mono_ns: int | None
    size: int


@dataclass
class Recorder:
    path: Path
    clock: SessionClock = field(default_factory=SessionClock)
    metadata: Mapping[str, Mapping[str, str]] | None = None
    attachments: Mapping[str, bytes | tuple[bytes, str]] | None = None
    max_queue_messages: int = 200_000
    max_queue_bytes: int = 256 << 20
    stats_interval_s: float = 1.0
    # The writer wakes this often, not per message: at ~1.5 k messages/s a wake-up per put cost
    # more CPU (GIL hand-offs) than writing them. Only delays the write; flushing is unchanged.
    batch_interval_s: float = 0.02
    writer_factory: Callable[..., SessionWriter] = SessionWriter

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        self._q: deque[_Item] = deque()
        self._q_bytes = 0
        self._cond = threading.Condition()
        self._closing = False
        self._accepting = False
        self._dropped: Counter[str] = Counter()
        self._counters: Counter[str] = Counter()
        self._providers: list[Callable[[], Mapping[str, int]]] = []
        self._writer: SessionWriter | None = None
        self._thread: threading.Thread | None = None
        self._started_mono = 0
        self.error: BaseException | None = None

    # -- lifecycle ------------------------------------------------------------------------------
    def start(self) -> Recorder:
        # zstd level 1: on camera noise as small as level 3 at a quarter of the CPU (README, B1).
        self._writer = self.writer_factory(self.path, metadata=self.metadata, attachments=self.attachments, live=True,
                                           zstd_level=1)
        self._started_mono = time.monotonic_ns()
        self._accepting = True
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()
        return self

    def close(self) -> RecorderSummary:
        """Write everything still queued, a last /capture/stats, and finish the file."""
        with self._cond:
            self._accepting = False
            self._closing = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._writer is not None:
            try:
                self._writer.finish()
            except OSError as e:
                self.error = self.error or e
        return self.summary()

    def summary(self) -> RecorderSummary:
        written = self._writer.counts if self._writer else {}
        return RecorderSummary(
            path=self.path,
            duration_s=(time.monotonic_ns() - self._started_mono) / 1e9 if self._started_mono else 0.0,
            size_bytes=self.path.stat().st_size if self.path.exists() else 0,
            written=written,
            dropped=dict(self._dropped),
            counters=self.counters(),
            error="" if self.error is None else f"{type(self.error).__name__}: {self.error}",
        )

    # -- producers ------------------------------------------------------------------------------
    def put(self, topic: str, msg: Message, mono_ns: int, publish_mono_ns: int | None = None) -> bool:
        """Queue one message stamped with host monotonic time; False (and counted) if dropped."""
        size = len(msg.data) if isinstance(msg, CompressedImage | RawImage) else _SMALL_MESSAGE_BYTES
        with self._cond:
            if not self._accepting:
                self._dropped[topic] += 1
                return False
            if len(self._q) >= self.max_queue_messages or self._q_bytes + size > self.max_queue_bytes:
                self._dropped[topic] += 1
                return False
            self._q.append(_Item(topic, msg, mono_ns, publish_mono_ns, size))
            self._q_bytes += size
        return True

    def event(self, kind: int, text: str = "", source: str = "", values: Iterable[float] = (),
              mono_ns: int | None = None) -> bool:
        ev = pb.SessionEvent(kind=kind, text=text, source=source, values=list(values))
        return self.put(topics.SESSION_EVENTS, ev, time.monotonic_ns() if mono_ns is None else mono_ns)

    def write_robot_description(self, urdf: str) -> None:
        assert self._writer is not None, "start() the recorder first"
        try:
            self._writer.write_robot_description(urdf, self.clock.now_log_ns())
        except OSError as e:  # the disk failed: the capture loop sees `error` and stops
            self.error = self.error or e

    def add_metadata(self, name: str, record: Mapping[str, str]) -> None:
        assert self._writer is not None, "start() the recorder first"
        try:
            self._writer.add_metadata(name, record)
        except OSError as e:
            self.error = self.error or e

    def add_counters(self, provider: Callable[[], Mapping[str, int]]) -> None:
        """Counters of a producer (rejects, source drops) to include in every /capture/stats."""
        self._providers.append(provider)

    def count(self, name: str, n: int = 1) -> None:
        with self._cond:
            self._counters[name] += n

    def counters(self) -> dict[str, int]:
        with self._cond:
            out = dict(self._counters)
            dropped = dict(self._dropped)
            depth = len(self._q)
        for provider in self._providers:
            out.update(provider())
        out["recorder/queue_dropped"] = sum(dropped.values())
        for topic, n in dropped.items():
            out[f"recorder/dropped{topic}"] = n
        out["recorder/queue_depth"] = depth
        return out

    @property
    def written(self) -> dict[str, int]:
        return self._writer.counts if self._writer else {}

    @property
    def queue_depth(self) -> int:
        with self._cond:
            return len(self._q)

    # -- the writer thread ----------------------------------------------------------------------
    def _run(self) -> None:
        next_stats = time.monotonic() + self.stats_interval_s
        while True:
            with self._cond:
                if not self._closing:
                    self._cond.wait(max(0.0, min(self.batch_interval_s, next_stats - time.monotonic())))
                batch = list(self._q)
                self._q.clear()
                self._q_bytes = 0
                done = self._closing and not batch
            self._write_batch(batch)
            if done or time.monotonic() >= next_stats:
                self._write_stats()
                next_stats = time.monotonic() + self.stats_interval_s
            if done:
                return

    def _write_batch(self, batch: list[_Item]) -> None:
        if self.error is not None:
            with self._cond:
                for item in batch:
                    self._dropped[item.topic] += 1
            return
        assert self._writer is not None
        to_log = self.clock.to_log_ns
        for i, item in enumerate(batch):
            pub = None if item.publish_mono_ns is None else to_log(item.publish_mono_ns)
            try:
                self._writer.write(item.topic, item.msg, to_log(item.mono_ns), pub)
            except OSError as e:
                # The disk failed (full, gone): what is written stays readable (`levr recover`),
                # the rest is counted as dropped, and the capture loop sees `error` and stops.
                self.error = e
                self._write_batch(batch[i:])
                return

    def _write_stats(self) -> None:
        if self.error is not None or self._writer is None:
            return
        counters = self.counters()
        msg = pb.CaptureStats(queue_depth=counters.pop("recorder/queue_depth", 0))
        for name in sorted(counters):
            msg.counters.add(name=name, value=max(int(counters[name]), 0))
        try:
            self._writer.write(topics.CAPTURE_STATS, msg, self.clock.now_log_ns())
        except OSError as e:
            self.error = e


def stats_counters(msg: pb.CaptureStats) -> dict[str, int]:
    """A /capture/stats message as a dict (for summaries and tests)."""
    return {c.name: c.value for c in msg.counters}

