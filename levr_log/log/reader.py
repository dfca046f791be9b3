"""Session reader: typed iteration by topic and time window, merged across files.

A session is often several files (the capture plus derived retargeting outputs); readers want
one stream in log-time order. Every problem with a file is a `LogError` whose message names the
file and says what is wrong in one sentence — no tracebacks for users.

Nothing read from a file is trusted: every chunk's CRC is checked before its records are used, and
a value that cannot be what it claims — a time at or beyond 2⁶³ ns, a message outside its chunk's
declared span, a chunk index pointing past the end of the file, a count no file could hold — is
damage, whatever the CRC says (a CRC of zero means "not computed", and a summary section has none
that this reader checks). `LogFile.scan` walks a damaged file's chunks one by one and says which
it skipped; the ordered readers stop at the first damage with one sentence.
"""

from __future__ import annotations

import heapq
import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zstandard
from google.protobuf.message import DecodeError, Message
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Chunk, ChunkIndex
from mcap.records import Message as McapMessage
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap.summary import Summary

from levr_log.errors import UserError
from levr_log.log import schemas, topics

MCAP_MAGIC = b"\x89MCAP0\r\n"
CHUNK_OPCODE = 0x06
ATTACHMENT_OPCODE = 0x09
# Every time and count levr handles is a signed 64-bit integer downstream (numpy, Arrow, Parquet).
INT64_END = 2**63


class LogError(UserError):
    """A file that cannot be read as a levr log; the message is one sentence for the user."""


@dataclass
class LoggedMessage:
    topic: str
    schema_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes
    file: Path
    _decoded: Message | None = field(default=None, repr=False)

    @property
    def msg(self) -> Message:
        """The decoded protobuf message (decoded once, on first access)."""
        if self._decoded is None:
            try:
                self._decoded = schemas.decode(self.schema_name, self.data)
            except KeyError:
                raise LogError(
                    f"{self.file}: topic {self.topic} uses schema {self.schema_name}, which levr cannot decode"
                ) from None
            except DecodeError as e:
                raise LogError(f"{self.file}: a {self.topic} message at {self.log_time_ns} ns is corrupt ({e})") from None
        return self._decoded


@dataclass(frozen=True)
class Damage:
    """One part of a file that could not be read: where it lies and why, in words."""

    offset: int  # the record's first byte (-1: the section as a whole)
    what: str  # "chunk", "metadata", "attachments"
    why: str

    def __str__(self) -> str:
        at = f" at byte {self.offset}" if self.offset >= 0 else ""
        return f"{self.what}{at}: {self.why}"


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    count: int


class LogFile:
    """One validated MCAP file. Opening checks magic, footer and summary up front."""

    def __init__(self, path: str | os.PathLike[str], *, check_schemas: bool = True) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise LogError(f"{self.path}: no such file")
        if self.path.is_dir():
            raise LogError(f"{self.path}: is a directory, not an MCAP file")
        size = self.path.stat().st_size
        if size == 0:
            raise LogError(f"{self.path}: the file is empty (0 bytes)")
        with open(self.path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                raise LogError(f"{self.path}: not an MCAP file (it does not start with the MCAP magic bytes)")
            f.seek(max(size - len(MCAP_MAGIC), 0))
            tail = f.read(len(MCAP_MAGIC))
        if tail != MCAP_MAGIC or size < 2 * len(MCAP_MAGIC) + 30:
            raise LogError(
                f"{self.path}: the file is truncated (no MCAP footer; the recorder was probably killed) — "
                f"`levr recover {self.path} OUT.mcap` rewrites every complete chunk into a valid file"
            )
        self.size = size
        self._fh = open(self.path, "rb")  # noqa: SIM115 — closed in close()
        try:
            self._reader = SeekingReader(self._fh, validate_crcs=True, record_size_limit=size)
            summary = self._reader.get_summary()
            self.header = self._reader.get_header()
        except (McapError, ValueError, OSError, EOFError, KeyError, Exception) as e:  # noqa: B014
            self._fh.close()
            raise LogError(f"{self.path}: the MCAP structure is corrupt ({_short(e)})") from None
        if summary is None:
            self._fh.close()
            raise LogError(f"{self.path}: the file has no summary section; `levr recover` can rebuild one")
        self.summary: Summary = summary
        why = _summary_lies(summary, size)
        if why:
            self._fh.close()
            raise LogError(f"{self.path}: the summary section is corrupt ({why}); `levr recover` rebuilds it from the chunks")
        if check_schemas:
            try:
                self._check_schemas()
            except LogError:
                self._fh.close()
                raise

    def _check_schemas(self) -> None:
        for ch in self.summary.channels.values():
            spec = topics.spec_for(ch.topic)
            if spec is None:
                continue
            schema = self.summary.schemas.get(ch.schema_id)
            name = schema.name if schema else "(none)"
            if name not in spec.schemas:
                raise LogError(
                    f"{self.path}: topic {ch.topic} has schema {name}, expected {' or '.join(spec.schemas)} "
                    f"— this is not a levr session file"
                )

    # -- summary views ----------------------------------------------------------------------------
    @property
    def channels(self) -> list[ChannelInfo]:
        counts = self.summary.statistics.channel_message_counts if self.summary.statistics else {}
        out = []
        for cid, ch in sorted(self.summary.channels.items()):
            schema = self.summary.schemas.get(ch.schema_id)
            out.append(
                ChannelInfo(
                    topic=ch.topic,
                    schema_name=schema.name if schema else "",
                    schema_encoding=schema.encoding if schema else "",
                    message_encoding=ch.message_encoding,
                    count=counts.get(cid, 0),
                )
            )
        return out

    @property
    def topics(self) -> list[str]:
        return sorted({c.topic for c in self.channels})

    @property
    def start_ns(self) -> int:
        st = self.summary.statistics
        return st.message_start_time if st and st.message_count else 0

    @property
    def end_ns(self) -> int:
        st = self.summary.statistics
        return st.message_end_time if st and st.message_count else 0

    @property
    def message_count(self) -> int:
        st = self.summary.statistics
        return st.message_count if st else 0

    def metadata(self) -> dict[str, dict[str, str]]:
        try:
            return {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}
        except Exception as e:  # noqa: BLE001
            raise LogError(f"{self.path}: a metadata record is corrupt ({_short(e)})") from None

    def attachments(self) -> list[Attachment]:
        """Every attachment the summary indexes, each checked against its CRC (mcap's reader does not)."""
        try:
            return [self._read_attachment(ai) for ai in self.summary.attachment_indexes]
        except Exception as e:  # noqa: BLE001
            why = e.args[0] if isinstance(e, LogError) else _short(e)
            raise LogError(f"{self.path}: an attachment is corrupt ({why}); `levr recover` keeps the messages") from None

    def _read_attachment(self, ai) -> Attachment:
        # opcode, u64 length, then log time, create time, name, media type, data and a CRC-32 of those
        if ai.offset + ai.length > self.size or ai.length < 9 + 8 + 8 + 4 + 4 + 8 + 4:
            raise LogError("its index points outside the file")
        self._fh.seek(ai.offset)
        rec = self._fh.read(ai.length)
        if rec[0] != ATTACHMENT_OPCODE or 9 + int.from_bytes(rec[1:9], "little") != ai.length:
            raise LogError("its index points at something that is not an attachment")
        body, crc = rec[9:-4], int.from_bytes(rec[-4:], "little")
        if crc and zlib.crc32(body) != crc:
            raise LogError("its CRC does not match its contents")
        log_time, create_time = struct.unpack_from("<QQ", body, 0)
        at = 16
        fields = []
        for _ in range(2):
            (n,) = struct.unpack_from("<I", body, at)
            fields.append(body[at + 4 : at + 4 + n].decode("utf-8"))
            at += 4 + n
        (n,) = struct.unpack_from("<Q", body, at)
        if at + 8 + n != len(body):
            raise LogError("its lengths do not add up")
        return Attachment(create_time=create_time, log_time=log_time, name=fields[0], media_type=fields[1],
                          data=body[at + 8 :])

    def attachment(self, name: str) -> bytes | None:
        for a in self.attachments():
            if a.name == name:
                return a.data
        return None

    # -- messages ---------------------------------------------------------------------------------
    def messages(
        self,
        topics_: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        log_time_order: bool = True,
    ) -> Iterator[LoggedMessage]:
        """Messages in log-time order (ties: file position, as mcap orders them) or, cheaper for whole-file
        scans, file order; `end_ns` is exclusive. The first damaged chunk ends the stream with a LogError."""
        wanted = None if topics_ is None else set(topics_)
        if not self.summary.chunk_indexes:  # messages outside chunks (not levr's writer)
            yield from self._unchunked(wanted, start_ns, end_ns, log_time_order)
            return
        ids = None if wanted is None else {cid for cid, ch in self.summary.channels.items() if ch.topic in wanted}
        chunks = [ci for ci in self.summary.chunk_indexes if _may_hold(ci, ids, start_ns, end_ns)]

        def picked(ci: ChunkIndex) -> Iterator[tuple]:
            try:
                records = self._read_chunk(ci)
            except Exception as e:  # noqa: BLE001 — any failure reading a chunk means a damaged file
                why = _damage_said(e)
                raise LogError(f"{self.path}: a data chunk is corrupt ({why}); `levr recover` keeps the good ones") from None
            for r in records:
                if ((ids is None or r[0] in ids) and (start_ns is None or r[2] >= start_ns)
                        and (end_ns is None or r[2] < end_ns)):
                    yield r

        if not log_time_order:
            for ci in chunks:
                for r in picked(ci):
                    yield self._logged(r)
            return
        # A k-way merge on plain tuples (C comparisons): a chunk enters at its first message's time and is
        # decoded when it reaches the front, so at most the overlapping chunks are in memory at once.
        heap: list[tuple] = [(ci.message_start_time, ci.chunk_start_offset, -1, ci) for ci in chunks]
        heapq.heapify(heap)
        while heap:
            t, at, i, item = heapq.heappop(heap)
            if i >= 0:
                yield self._logged(item)
                continue
            for j, r in enumerate(picked(item)):
                heapq.heappush(heap, (r[2], at, j, r))

    def _logged(self, r: tuple) -> LoggedMessage:
        channel = self.summary.channels[r[0]]
        schema = self.summary.schemas.get(channel.schema_id)
        return LoggedMessage(topic=channel.topic, schema_name=schema.name if schema else "", log_time_ns=r[2],
                             publish_time_ns=r[3], sequence=r[1], data=r[4], file=self.path)

    def _unchunked(self, wanted, start_ns, end_ns, log_time_order) -> Iterator[LoggedMessage]:
        try:
            for schema, channel, m in self._reader.iter_messages(
                topics=None if wanted is None else list(wanted), starting_at=start_ns, ending_before=end_ns,
                log_time_order=log_time_order,
            ):
                if not message_times_plausible(m):
                    raise LogError(f"{self.path}: a {channel.topic} message has a time no clock gives "
                                   f"({m.log_time} ns); the file is damaged — `levr recover` keeps the good parts")
                yield LoggedMessage(topic=channel.topic, schema_name=schema.name if schema else "",
                                    log_time_ns=m.log_time, publish_time_ns=m.publish_time, sequence=m.sequence,
                                    data=m.data, file=self.path)
        except LogError:
            raise
        except Exception as e:  # noqa: BLE001 — any library failure here means a damaged file
            raise LogError(f"{self.path}: a record is corrupt ({_short(e)}); `levr recover` keeps the good ones") from None

    def scan(self, damage: list[Damage], topics_: Iterable[str] | None = None) -> Iterator[LoggedMessage]:
        """Every readable message in file order, chunk by chunk; each chunk that cannot be read is
        skipped and appended to `damage` instead. For whole-file summaries of possibly damaged files."""
        wanted = None if topics_ is None else set(topics_)
        indexes = sorted(self.summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        if not indexes:  # messages outside chunks (not levr's writer): one stream, no chunk to skip
            yield from self._unchunked(wanted, None, None, False)
            return
        for ci in indexes:
            try:
                records = self._read_chunk(ci)
            except Exception as e:  # noqa: BLE001 — any failure reading a chunk is that chunk's damage
                why = _damage_said(e)
                damage.append(Damage(ci.chunk_start_offset, "chunk", why))
                continue
            for r in records:
                if wanted is None or self.summary.channels[r[0]].topic in wanted:
                    yield self._logged(r)

    def _read_chunk(self, ci: ChunkIndex) -> list[tuple]:
        """The chunk's messages as (channel id, sequence, log time, publish time, data), checked: its record
        where the index says, its CRC, every message's channel declared and its times inside the span
        the chunk declares."""
        self._fh.seek(ci.chunk_start_offset)
        head = self._fh.read(9)
        if len(head) != 9 or head[0] != CHUNK_OPCODE:
            raise LogError("the index points at something that is not a chunk")
        length = int.from_bytes(head[1:], "little")
        if 9 + length != ci.chunk_length or ci.chunk_start_offset + ci.chunk_length > self.size:
            raise LogError(f"its length ({length} bytes) disagrees with the index or the file")
        chunk = Chunk.read(ReadDataStream(self._fh))
        if chunk.uncompressed_size > max(64 * length, 2**26):
            raise LogError(f"it claims {chunk.uncompressed_size} bytes uncompressed from {length}")
        out = _chunk_messages(chunk)
        channels, lo, hi = self.summary.channels, chunk.message_start_time, chunk.message_end_time
        for r in out:
            if r[0] not in channels:
                raise LogError(f"a message names channel {r[0]}, which the file does not declare")
            if not (lo <= r[2] <= hi < INT64_END and 0 <= r[3] < INT64_END):
                raise LogError(f"a message's time ({r[2]} ns) is outside the chunk's span")
        return out

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> LogFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SessionReader:
    """Several files read as one: messages merged in log-time order (ties: file order)."""

    def __init__(self, paths: Iterable[str | os.PathLike[str]], *, check_schemas: bool = True) -> None:
        self.files: list[LogFile] = []
        try:
            for p in paths:
                self.files.append(LogFile(p, check_schemas=check_schemas))
        except LogError:
            self.close()
            raise
        if not self.files:
            raise LogError("no input files were given")

    @property
    def topics(self) -> list[str]:
        return sorted({t for f in self.files for t in f.topics})

    def has_topic(self, topic: str) -> bool:
        return any(topic in f.topics for f in self.files)

    def messages(
        self,
        topics_: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[LoggedMessage]:
        wanted = None if topics_ is None else list(topics_)
        streams = [
            ((m.log_time_ns, i, n, m) for n, m in enumerate(f.messages(wanted, start_ns, end_ns)))
            for i, f in enumerate(self.files)
        ]
        for *_, m in heapq.merge(*streams, key=lambda t: (t[0], t[1], t[2])):
            yield m

    def close(self) -> None:
        for f in self.files:
            f.close()

    def __enter__(self) -> SessionReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_RECORD = struct.Struct("<BQ")  # opcode, length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time (then the data)
MESSAGE_OPCODE = 0x05


def _chunk_messages(chunk: Chunk) -> list[tuple]:
    """The messages of a chunk's records as (channel id, sequence, log time, publish time, data), its
    CRC checked. One struct unpack per record: the chunk is where every reader spends its time."""
    if chunk.compression == "zstd":
        buf = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "":
        buf = chunk.data
    else:  # lz4 and anything else mcap knows: its own (slower) path
        return [(r.channel_id, r.sequence, r.log_time, r.publish_time, r.data)
                for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, McapMessage)]
    if chunk.uncompressed_crc and zlib.crc32(buf) != chunk.uncompressed_crc:
        raise CRCValidationError(expected=chunk.uncompressed_crc, actual=zlib.crc32(buf), record=chunk)
    out, pos, n = [], 0, len(buf)
    record, message = _RECORD.unpack_from, _MESSAGE.unpack_from
    while pos < n:
        if pos + 9 > n:
            raise LogError("a record runs past the chunk's end")
        op, length = record(buf, pos)
        body, pos = pos + 9, pos + 9 + length
        if pos > n:
            raise LogError("a record runs past the chunk's end")
        if op == MESSAGE_OPCODE:
            if length < _MESSAGE.size:
                raise LogError("a message record is shorter than its header")
            out.append((*message(buf, body), bytes(buf[body + _MESSAGE.size: pos])))
    return out


def _may_hold(ci: ChunkIndex, ids: set[int] | None, start_ns: int | None, end_ns: int | None) -> bool:
    """Whether the chunk can hold messages of these channels in [start_ns, end_ns), by its index alone."""
    if start_ns is not None and ci.message_end_time < start_ns:
        return False
    if end_ns is not None and ci.message_start_time >= end_ns:
        return False
    # An index without message-index offsets does not say which channels the chunk holds.
    return ids is None or not ci.message_index_offsets or any(c in ids for c in ci.message_index_offsets)


def message_times_plausible(m: McapMessage, chunk: Chunk | None = None) -> bool:
    """Whether the message's times can be times (and lie in its chunk's declared span, when given)."""
    if not (0 <= m.log_time < INT64_END and 0 <= m.publish_time < INT64_END):
        return False
    return chunk is None or chunk.message_start_time <= m.log_time <= chunk.message_end_time


def _summary_lies(summary: Summary, size: int) -> str:
    """Why a summary section cannot be true ('' when it could): its times and counts must fit in a
    signed 64-bit integer, its span must run forwards, and its chunk indexes must point inside the file."""
    st = summary.statistics
    values = [] if st is None else [st.message_start_time, st.message_end_time, st.message_count,
                                    *st.channel_message_counts.values()]
    for ci in summary.chunk_indexes:
        values += [ci.message_start_time, ci.message_end_time]
        if not (0 < ci.chunk_start_offset and ci.chunk_length > 9 and ci.chunk_start_offset + ci.chunk_length <= size):
            return f"a chunk index points outside the file's {size} bytes"
        if ci.message_start_time > ci.message_end_time:
            return "a chunk index's span runs backwards"
    if any(not 0 <= v < INT64_END for v in values):
        return "a time or count no file could hold"
    if st is not None and st.message_count and st.message_start_time > st.message_end_time:
        return "its span runs backwards"
    return ""


def _damage_said(e: BaseException) -> str:
    """Why a chunk could not be read, in words."""
    return "its CRC does not match its contents" if isinstance(e, CRCValidationError) else _short(e)


def _short(e: BaseException) -> str:
    text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    return text[:160]
