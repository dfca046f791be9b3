"""Session writer: one MCAP file per session, zstd chunks, bounded loss on a crash.

Crash-safety rules (measured, see spec/mcap.md):
- header, metadata and attachments are written and flushed before the first message, so a
  killed recorder always leaves a file that says what it was;
- in *live* mode the open chunk is closed and flushed whenever it holds data older than
  `flush_interval_s` (default 0.5 s), so a SIGKILL loses less than a second whatever the rate —
  without this, low-rate data sits in the open chunk and a 3 s recording is a 0-byte file;
- in *deterministic* mode (offline outputs) chunks close only by size, so the same messages give
  the same bytes whatever the machine load;
- a failed write (disk full, file too large) is kept: every later write, flush or finish raises it
  again (the background flusher just stops), so the caller stops on its next write and what reached
  the disk stays recoverable — no thread dies with a traceback.
"""

from __future__ import annotations

import contextlib
import os
import signal
import struct
import threading
import time
from collections import defaultdict
from collections.abc import Iterator, Mapping
from pathlib import Path

import mcap.writer
import zstandard
from google.protobuf.message import Message
from mcap.writer import CompressionType, Writer

from levr_log.log import schemas, topics

ROS2_STRING_SCHEMA = "std_msgs/msg/String"


class _ZstdPerWriter:
    """mcap's writer compresses chunks with `zstandard.compress(data)` (level 3, not settable).
    This stand-in for its `zstandard` module uses the level of the SessionWriter calling it on
    this thread, and level 3 — the same bytes as before — for everyone else. Capture needs
    level 1: on noisy camera frames it is 4x cheaper than 3 for the same size (B1)."""

    local = threading.local()

    def compress(self, data: bytes) -> bytes:
        return zstandard.compress(data, getattr(self.local, "level", 3))

    def __getattr__(self, name: str) -> object:
        return getattr(zstandard, name)


class _ZstdLevel:
    """`with`: this thread's chunks use `level`, then the previous level again."""

    __slots__ = ("level", "previous")

    def __init__(self, level: int) -> None:
        self.level, self.previous = level, 3  # previous: set by __enter__

    def __enter__(self) -> None:
        self.previous = getattr(_ZstdPerWriter.local, "level", 3)
        _ZstdPerWriter.local.level = self.level

    def __exit__(self, *exc: object) -> None:
        _ZstdPerWriter.local.level = self.previous


mcap.writer.zstandard = _ZstdPerWriter()


class SessionWriter:
    """Writes levr messages to one MCAP file.

    Thread-safe: capture threads may call `write` concurrently; a lock serialises the MCAP writer.
    `zstd_level` sets the chunk compression (capture uses 1); the default 3 gives the same bytes
    as mcap's own writer.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        attachments: Mapping[str, bytes | tuple[bytes, str]] | None = None,
        live: bool = True,
        flush_interval_s: float = 0.5,
        chunk_size: int = 1 << 20,
        zstd_level: int = 3,
    ) -> None:
        self.path = Path(path)
        self._zstd = _ZstdLevel(zstd_level)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 — closed in finish()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._lock = threading.Lock()
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._sequence: dict[int, int] = defaultdict(int)
        self._counts: dict[str, int] = defaultdict(int)
        self._dirty_since: float | None = None
        self._finished = False
        self.failed: OSError | None = None
        self._writer.start(profile="", library=f"levr {_levr_version()}")
        for name, record in (metadata or {}).items():
            self._writer.add_metadata(name, {str(k): str(v) for k, v in record.items()})
        for name, value in (attachments or {}).items():
            data, media_type = value if isinstance(value, tuple) else (value, _media_type(name))
            self._writer.add_attachment(
                create_time=0, log_time=0, name=name, media_type=media_type, data=data
            )
        self._writer.flush()
        self._flusher: threading.Thread | None = None
        self._stop = threading.Event()
        self._flush_interval_s = flush_interval_s
        if live:
            self._flusher = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
            self._flusher.start()

    # -- channels -------------------------------------------------------------------------------
    def _schema_id(self, name: str) -> int:
        sid = self._schema_ids.get(name)
        if sid is None:
            if name == ROS2_STRING_SCHEMA:
                sid = self._writer.register_schema(name, "ros2msg", b"string data")
            else:
                cls = schemas.message_class(name)
                if cls is None:
                    raise KeyError(f"schema {name!r} is not registered in levr_log/log/schemas.py")
                sid = self._writer.register_schema(name, "protobuf", schemas.file_descriptor_set(cls))
            self._schema_ids[name] = sid
        return sid

    def _channel_id(self, topic: str, schema_name: str) -> int:
        cid = self._channel_ids.get(topic)
        if cid is None:
            spec = topics.spec_for(topic)
            if spec is None:
                raise topics.UnknownTopicError(f"{topic!r} is not a levr topic (see levr_log/log/topics.py)")
            if schema_name not in spec.schemas:
                raise ValueError(f"topic {topic} takes {' or '.join(spec.schemas)}, not {schema_name}")
            encoding = "cdr" if schema_name == ROS2_STRING_SCHEMA else "protobuf"
            cid = self._writer.register_channel(topic, encoding, self._schema_id(schema_name))
            self._channel_ids[topic] = cid
        return cid

    # -- writing --------------------------------------------------------------------------------
    def write(self, topic: str, msg: Message, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Serialise and append one message. Times are epoch ns (see SessionClock)."""
        self.write_bytes(topic, schemas.encode(msg), msg.DESCRIPTOR.full_name, log_time_ns, publish_time_ns)

    def write_bytes(
        self,
        topic: str,
        data: bytes,
        schema_name: str,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        with self._lock:
            if self._finished:
                raise RuntimeError(f"{self.path}: write after finish()")
            self._check_failed()
            cid = self._channel_id(topic, schema_name)
            seq = self._sequence[cid]
            self._sequence[cid] = seq + 1
            with self._zstd, self._failing():
                self._writer.add_message(
                    channel_id=cid,
                    log_time=int(log_time_ns),
                    data=data,
                    publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
                    sequence=seq & 0xFFFFFFFF,
                )
            self._counts[topic] += 1
            if self._dirty_since is None:
                self._dirty_since = time.monotonic()

    def write_robot_description(self, urdf: str, log_time_ns: int) -> None:
        """Log the URDF as a ROS 2 std_msgs/String on /robot_description (what Rerun reads)."""
        self.write_bytes(topics.ROBOT_DESCRIPTION, ros2_string_cdr(urdf), ROS2_STRING_SCHEMA, log_time_ns)

    def add_attachment(self, name: str, data: bytes, media_type: str | None = None, log_time_ns: int = 0) -> None:
        with self._lock:
            self._check_failed()
            with self._failing():
                self._writer.add_attachment(
                    create_time=0, log_time=log_time_ns, name=name,
                    media_type=media_type or _media_type(name), data=data,
                )

    def add_metadata(self, name: str, record: Mapping[str, str]) -> None:
        with self._lock:
            self._check_failed()
            with self._failing():
                self._writer.add_metadata(name, {str(k): str(v) for k, v in record.items()})

    def _check_failed(self) -> None:
        if self.failed is not None:
            raise OSError(self.failed.errno, f"{self.failed.strerror or self.failed} (an earlier write failed)")

    @contextlib.contextmanager
    def _failing(self) -> Iterator[None]:
        """Keep the first OSError: after it the MCAP writer's state no longer matches the file."""
        try:
            yield
        except OSError as e:
            self.failed = self.failed or e
            raise

    @property
    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)

    def flush(self) -> None:
        with self._lock:
            if not self._finished:
                self._check_failed()
                with self._zstd, self._failing():
                    self._writer.flush()
                self._dirty_since = None

    def _flush_loop(self) -> None:
        period = max(self._flush_interval_s / 4, 0.01)
        while not self._stop.wait(period):
            dirty = self._dirty_since
            if dirty is not None and time.monotonic() - dirty >= self._flush_interval_s:
                try:
                    self.flush()
                except OSError:
                    return  # kept in `failed`: the writer's next write raises it to the caller

    def finish(self) -> None:
        """Write the summary and close the file. Idempotent."""
        self._stop.set()
        if self._flusher is not None and self._flusher is not threading.current_thread():
            self._flusher.join(timeout=2)
        with self._lock:
            if self._finished:
                return
            self._finished = True
            if self.failed is not None:
                with contextlib.suppress(OSError):  # its buffer cannot reach the disk either
                    self._file.close()
                self._check_failed()
            try:
                with self._zstd, self._failing():
                    self._writer.finish()
                    self._file.flush()
                    os.fsync(self._file.fileno())
            finally:
                with contextlib.suppress(OSError):
                    self._file.close()

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()


def ros2_string_cdr(text: str) -> bytes:
    """CDR (little-endian) encoding of std_msgs/String: header, length incl. NUL, bytes, NUL."""
    body = text.encode("utf-8") + b"\x00"
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(body)) + body


def _media_type(name: str) -> str:
    suffix = Path(name).suffix.lower()
    return {
        ".yaml": "application/yaml",
        ".yml": "application/yaml",
        ".json": "application/json",
        ".urdf": "application/xml",
        ".xml": "application/xml",
        ".txt": "text/plain",
    }.get(suffix, "application/octet-stream")


def _levr_version() -> str:
    from levr_log import __version__

    return __version__


@contextlib.contextmanager
def graceful_signals() -> Iterator[None]:
    """Turn SIGTERM into KeyboardInterrupt for the duration, so `with SessionWriter(...)` blocks
    finish their file on Ctrl-C and on `kill` alike (SIGKILL cannot be caught: see recover)."""

    def _raise(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
