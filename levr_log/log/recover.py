"""Recover a truncated or damaged MCAP file: keep every complete, intact chunk.

A killed recorder leaves a file without footer or summary, often ending in half a chunk. The
records are length-prefixed, so a stream read can walk the file up to the cut, keep each chunk
whose data decompresses and passes its CRC, and rewrite everything into a valid file.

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

        offset = fin.tell()
        in_summary = False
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
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception:  # noqa: BLE001 — a damaged chunk is skipped, not fatal
                        inner = None
                    # A chunk whose CRC was never computed (0) is checked by what its messages say.
                    if inner is None or not all(message_times_plausible(r, record) for r in inner
                                                if isinstance(r, Message)):
                        report.chunks_damaged += 1
                    else:
                        take(inner, offset)
                        report.chunks_kept += 1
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
        except Exception as e:  # noqa: BLE001 — the cut: anything after it is lost
            if not in_summary:  # a damaged summary costs nothing but the declarations it would repeat
                report.stopped_because = f"{type(e).__name__}: {e}".strip()[:160]
        if not header_written:
            fout.close()
            tmp.unlink(missing_ok=True)
            raise LogError(f"{src}: the file ends inside the MCAP header; there is nothing to recover")
        if not report.complete:
            report.bytes_read = max(report.bytes_read, min(fin.tell(), size))
        for at, indices in deferred.items():
            _write_deferred(fin, at, indices, size, ensure_channel, write, report)
        writer.finish()
    os.replace(tmp, dst)
    return report


def _write_deferred(fin, at: int, indices: list[int], size: int, ensure_channel, write, report: RecoverReport) -> None:
    """Read the intact chunk at `at` again and write its set-aside messages, now that every declaration the
    file still holds has been seen."""
    fin.seek(at)
    head = fin.read(9)
    (length,) = struct.unpack_from("<Q", head, 1)
    raw = io.BytesIO(head + fin.read(length))
    chunk = next(r for r in StreamReader(raw, skip_magic=True, emit_chunks=True, record_size_limit=size).records
                 if isinstance(r, Chunk))
    messages = [r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
    for i in indices:
        m = messages[i]
        cid = ensure_channel(m.channel_id)
        if cid is None:
            report.messages_undeclared += 1
        else:
            write(m, cid)
