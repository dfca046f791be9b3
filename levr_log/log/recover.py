"""Recover a truncated or damaged MCAP file: keep every complete, intact chunk.

A killed recorder leaves a file without footer or summary, often ending in half a chunk. The
records are length-prefixed, so a stream read can walk the file up to the cut, keep each chunk
whose data decompresses and passes its CRC, and rewrite everything into a valid file.

A finished file whose chain of records breaks in the middle (a length prefix rewritten, a range
zeroed) keeps the chunks after the break too: the walk goes on at the next chunk the file's own
summary section indexes, and that chunk is checked like any other. A killed recorder's file has no
summary, so a break there ends the walk, as a cut does.

A channel (and its schema) is declared once, inside the chunk where it is first used; the summary
section of a finished file repeats every declaration. So when the declaring chunk is damaged, the
messages of later intact chunks on that channel are set aside (the chunk's offset and their
indices) until the walk has seen the summary, then read again and written. A killed recorder's file
has no summary: there, a channel whose only declaration was in a damaged chunk cannot be named, and
its messages are counted as `messages_undeclared` instead.
"""

from __future__ import annotations

import io
import os
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from levr_log.log.reader import MCAP_MAGIC, LogError, message_times_plausible


@dataclass
class RecoverReport:
    source: Path
    output: Path
    bytes_in: int
    bytes_read: int = 0
    chunks_kept: int = 0
    chunks_damaged: int = 0
    chunks_duplicate: int = 0  # byte-for-byte copies of a chunk already kept, left out
    # Where the chain of records broke and the walk went on at the next chunk the file's index names.
    resyncs: int = 0
    bytes_skipped: int = 0
    chunks_found_by_index: int = 0  # read where the index says, after the walk had passed them by
    messages: int = 0
    attachments: int = 0
    metadata: int = 0
    start_ns: int = 0
    end_ns: int = 0
    per_topic: Counter[str] = field(default_factory=Counter)
    # Messages of intact chunks whose channel is declared nowhere intact in the file (see the module doc).
    messages_undeclared: int = 0
    stopped_because: str = ""
    complete: bool = False

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.messages else 0.0


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> RecoverReport:
    src, dst = Path(src), Path(dst)
    if not src.exists():
        raise LogError(f"{src}: no such file")
    size = src.stat().st_size
    if size == 0:
        raise LogError(f"{src}: the file is empty (0 bytes); there is nothing to recover")
    with open(src, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise LogError(f"{src}: not an MCAP file (it does not start with the MCAP magic bytes)")
    if src.resolve() == dst.resolve():
        raise LogError(f"{dst}: the output must be a different file from the input")

    report = RecoverReport(source=src, output=dst, bytes_in=size)
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    channel_topic: dict[int, str] = {}
    pending_channels: dict[int, Channel] = {}
    schemas_seen: dict[int, Schema] = {}

    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(dst.name + ".partial")
    with open(src, "rb") as fin, open(tmp, "wb") as fout:
        writer = Writer(fout, compression=CompressionType.ZSTD)
        header_written = False
        chunk_offsets = _indexed_chunk_offsets(fin, size)
        fin.seek(0)
        reader = StreamReader(fin, emit_chunks=True, record_size_limit=size)
        # Intact chunks with messages on channels not (yet) declared: chunk offset -> message indices.
        deferred: dict[int, list[int]] = {}

        def ensure_schema(sid: int) -> int:
            if sid == 0:
                return 0
            if sid not in schema_map:
                s = schemas_seen[sid]
                schema_map[sid] = writer.register_schema(s.name, s.encoding, s.data)
            return schema_map[sid]

        def ensure_channel(cid: int) -> int | None:
            if cid in channel_map:
                return channel_map[cid]
            ch = pending_channels.get(cid)
            if ch is None or (ch.schema_id and ch.schema_id not in schemas_seen):
                return None
            channel_map[cid] = writer.register_channel(
                ch.topic, ch.message_encoding, ensure_schema(ch.schema_id), dict(ch.metadata)
            )
            channel_topic[cid] = ch.topic
            return channel_map[cid]

        def declare(r: object) -> None:
            if isinstance(r, Schema):
                schemas_seen.setdefault(r.id, r)
            elif isinstance(r, Channel):
                pending_channels.setdefault(r.id, r)

        def write(r: Message, cid: int) -> None:
            writer.add_message(cid, r.log_time, r.data, r.publish_time, r.sequence)
            report.messages += 1
            report.per_topic[channel_topic[r.channel_id]] += 1
            first = report.messages == 1
            report.start_ns = r.log_time if first else min(report.start_ns, r.log_time)
            report.end_ns = r.log_time if first else max(report.end_ns, r.log_time)

        def take(records: list, offset: int | None = None) -> None:
            """Write the messages whose channel is known; those of a chunk at `offset` that are not wait."""
            index = -1
            for r in records:
                declare(r)
                if isinstance(r, Message):
                    index += 1
                    cid = ensure_channel(r.channel_id)
                    if cid is not None:
                        write(r, cid)
                    elif offset is not None:
                        deferred.setdefault(offset, []).append(index)
                    else:
                        report.messages_undeclared += 1

        seen_chunks: set[tuple] = set()
        walked: set[int] = set()

        def keep_chunk(chunk: Chunk, at: int) -> None:
            inner = _records(chunk)
            key = (chunk.uncompressed_crc, chunk.message_start_time, chunk.message_end_time,
                   chunk.uncompressed_size, len(chunk.data))
            if inner is None:
                report.chunks_damaged += 1
            elif key in seen_chunks:  # a copy of a chunk already kept (a range written twice)
                report.chunks_duplicate += 1
            else:
                seen_chunks.add(key)
                take(inner, at)
                report.chunks_kept += 1

        offset = fin.tell()
        in_summary = False
        while True:
            try:
                for record in reader.records:
                    if not header_written:
                        writer.start(
                            profile=getattr(record, "profile", ""),
                            library=getattr(record, "library", "levr recover"),
                        )
                        header_written = True
                    elif in_summary:  # only the repeated declarations matter here
                        declare(record)
                        if isinstance(record, Footer):
                            break
                    elif isinstance(record, Chunk):
                        walked.add(offset)
                        keep_chunk(record, offset)
                    elif isinstance(record, (Schema, Channel)) or (isinstance(record, Message)
                                                                   and message_times_plausible(record)):
                        take([record])
                    elif isinstance(record, Attachment):
                        writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
                        report.attachments += 1
                    elif isinstance(record, Metadata):
                        writer.add_metadata(record.name, dict(record.metadata))
                        report.metadata += 1
                    elif type(record).__name__ == "DataEnd":
                        report.complete = True
                        in_summary = True
                    offset = fin.tell()
                    if not in_summary:
                        report.bytes_read = offset
                break
            except Exception as e:  # noqa: BLE001 — the records stop parsing here
                if in_summary:  # a damaged summary costs nothing but the declarations it would repeat
                    break
                # Damage that breaks the chain of records (a length rewritten, a range zeroed) need not cost
                # the chunks after it: the file's own chunk index says where the next one starts.
                later = [o for o in chunk_offsets if o > offset]
                if not later or not header_written:
                    report.stopped_because = f"{type(e).__name__}: {e}".strip()[:160]
                    break
                report.bytes_skipped += later[0] - offset
                report.resyncs += 1
                offset = later[0]
                fin.seek(offset)
                reader = StreamReader(fin, skip_magic=True, emit_chunks=True, record_size_limit=size)
        if not header_written:
            fout.close()
            tmp.unlink(missing_ok=True)
            raise LogError(f"{src}: the file ends inside the MCAP header; there is nothing to recover")
        if not report.complete:
            report.bytes_read = max(report.bytes_read, min(fin.tell(), size))
        # Chunks the index names that the walk never reached (a garbage record's length can swallow them).
        for at in chunk_offsets:
            if at not in walked:
                chunk = _chunk_at(fin, at, size)
                if chunk is not None:
                    report.chunks_found_by_index += 1
                    keep_chunk(chunk, at)
        for at, indices in deferred.items():
            _write_deferred(fin, at, indices, size, ensure_channel, write, report)
        writer.finish()
    os.replace(tmp, dst)
    return report


def _indexed_chunk_offsets(fin, size: int) -> list[int]:
    """Where the summary section says the chunks start ([] without a readable one, as a killed
    recorder leaves). Only a guide: every chunk found there is checked like any other."""
    try:
        fin.seek(0)
        summary = SeekingReader(fin, record_size_limit=size).get_summary()
    except Exception:  # noqa: BLE001 — a damaged summary only means no guide
        return []
    return sorted({ci.chunk_start_offset for ci in summary.chunk_indexes if 0 < ci.chunk_start_offset < size}) if summary else []


def _records(chunk: Chunk) -> list | None:
    """The chunk's records if it is intact: CRC (when computed) and every message's times plausible."""
    try:
        inner = breakup_chunk(chunk, validate_crc=True)
    except Exception:  # noqa: BLE001 — a damaged chunk is skipped, not fatal
        return None
    # A chunk whose CRC was never computed (0) is checked by what its messages say.
    if not all(message_times_plausible(r, chunk) for r in inner if isinstance(r, Message)):
        return None
    return inner


def _chunk_at(fin, at: int, size: int) -> Chunk | None:
    """The chunk record at byte `at`, or None when there is none (its records are not checked here)."""
    try:
        fin.seek(at)
        head = fin.read(9)
        if len(head) != 9 or head[0] != 0x06:
            return None
        (length,) = struct.unpack_from("<Q", head, 1)
        if at + 9 + length > size:
            return None
        raw = io.BytesIO(head + fin.read(length))
        return next((r for r in StreamReader(raw, skip_magic=True, emit_chunks=True, record_size_limit=size).records
                     if isinstance(r, Chunk)), None)
    except Exception:  # noqa: BLE001
        return None


def _write_deferred(fin, at: int, indices: list[int], size: int, ensure_channel, write, report: RecoverReport) -> None:
    """Read the intact chunk at `at` again and write its set-aside messages, now that every declaration the
    file still holds has been seen."""
    chunk = _chunk_at(fin, at, size)
    messages = [r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
    for i in indices:
        m = messages[i]
        cid = ensure_channel(m.channel_id)
        if cid is None:
            report.messages_undeclared += 1
        else:
            write(m, cid)
