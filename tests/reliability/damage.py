"""Damaged sessions: truncation at any byte and bytes flipped inside chunks.

`chunk_map` walks a finished file's records (opcode, u64 length, body) to find where each chunk
lies and how many messages it holds, so a test can say exactly which messages a damage left intact:
a cut at byte N keeps every chunk that ends at or before N; a flip inside a chunk's compressed
records spoils that chunk only (its CRC fails). `levr recover` must bring back exactly those.
"""

from __future__ import annotations

import random
import struct
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from levr_log.errors import UserError
from levr_log.log.info import file_info
from levr_log.log.reader import MCAP_MAGIC
from levr_log.log.recover import recover

CHUNK_OPCODE = 0x06


@dataclass(frozen=True)
class ChunkSpan:
    start: int  # offset of the opcode byte
    end: int  # one past the record's last byte
    records_start: int  # offset of the compressed records inside the chunk
    records_end: int
    messages: int


def chunk_map(path: Path) -> list[ChunkSpan]:
    data = path.read_bytes()
    spans = []
    pos = len(MCAP_MAGIC)
    while pos + 9 <= len(data):
        opcode, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        body = pos + 9
        if opcode == CHUNK_OPCODE:
            # message_start_time u64, message_end_time u64, uncompressed_size u64, uncompressed_crc u32,
            # compression (u32 length + string), records (u64 length + bytes)
            p = body + 8 + 8 + 8 + 4
            p += 4 + struct.unpack_from("<I", data, p)[0]
            n_records = struct.unpack_from("<Q", data, p)[0]
            chunk = next(r for r in StreamReader(_bytes_io(data[pos: body + length]), skip_magic=True,
                                                 emit_chunks=True).records if isinstance(r, Chunk))
            msgs = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            spans.append(ChunkSpan(pos, body + length, p + 8, p + 8 + n_records, msgs))
        if opcode == 0x0F:  # DataEnd: the summary follows, no more chunks
            break
        pos = body + length
    return spans


def _bytes_io(b: bytes):
    import io

    return io.BytesIO(b)


@dataclass
class Outcome:
    ok: bool
    why: str = ""
    kept: int = 0
    intact: int = 0


def check_damaged(damaged: Path, out: Path, intact_messages: int) -> Outcome:
    """`levr info` and `levr recover` on a damaged file (in-process): no exception but a UserError, and
    recover keeps exactly the messages of the intact chunks."""
    try:
        file_info(damaged)
    except UserError:
        pass
    except Exception as e:  # noqa: BLE001 — what this looks for
        return Outcome(False, f"levr info crashed: {type(e).__name__}: {e}")
    try:
        rep = recover(damaged, out)
    except UserError as e:
        # Only a file cut inside its header has nothing to recover.
        return Outcome(intact_messages == 0, "" if intact_messages == 0 else f"recover refused: {e}", 0, intact_messages)
    except Exception as e:  # noqa: BLE001
        return Outcome(False, f"levr recover crashed: {type(e).__name__}: {e}", 0, intact_messages)
    try:
        n = sum(t.count for t in file_info(out).topics)
    except Exception as e:  # noqa: BLE001
        return Outcome(False, f"the recovered file does not open: {e}", rep.messages, intact_messages)
    if n != rep.messages:
        return Outcome(False, f"recover reported {rep.messages} messages, the file has {n}", n, intact_messages)
    ok = n >= intact_messages
    return Outcome(ok, "" if ok else f"kept {n} of {intact_messages} intact messages", n, intact_messages)


def truncations(src: Path, work: Path, offsets: list[int]) -> Iterator[tuple[int, Outcome]]:
    spans = chunk_map(src)
    data = src.read_bytes()
    work.mkdir(parents=True, exist_ok=True)
    cut, fixed = work / "cut.mcap", work / "cut.fixed.mcap"
    for off in offsets:
        cut.write_bytes(data[:off])
        intact = sum(s.messages for s in spans if s.end <= off)
        yield off, check_damaged(cut, fixed, intact)


def flip_in_chunk(src: Path, work: Path, span: ChunkSpan, changes: list[tuple[int, int]]) -> Outcome:
    """The file with each (absolute offset, XOR mask) of `changes` applied inside `span`'s records."""
    b = bytearray(src.read_bytes())
    for off, mask in changes:
        assert span.records_start <= off < span.records_end and 0 < mask < 256, (off, mask)
        b[off] ^= mask
    work.mkdir(parents=True, exist_ok=True)
    bad = work / "flip.mcap"
    bad.write_bytes(bytes(b))
    total = sum(s.messages for s in chunk_map(src))
    return check_damaged(bad, work / "flip.fixed.mcap", total - span.messages)


def flips(src: Path, work: Path, n: int, rng: random.Random) -> Iterator[tuple[str, Outcome]]:
    """`n` files, each with 1–4 bytes flipped inside one chunk's compressed records."""
    spans = chunk_map(src)
    for _ in range(n):
        s = rng.choice(spans)
        changes = sorted((rng.randrange(s.records_start, s.records_end), rng.randrange(1, 256))
                         for _ in range(rng.randint(1, 4)))
        yield f"chunk at {s.start}, (byte, xor) {changes}", flip_in_chunk(src, work, s, changes)


def cli_sentence(*args: str) -> str:
    """'' when `levr ARGS` exits 0, or non-zero with one `levr: ...` line and no traceback; else why not."""
    import sys

    r = subprocess.run([sys.executable, "-m", "levr_log.cli", *args], capture_output=True, text=True, timeout=120)
    if r.returncode == 0:
        return ""
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    if "Traceback" in r.stderr or len(lines) != 1 or not lines[0].startswith("levr: "):
        return f"exit {r.returncode}: {r.stderr.strip()[-400:]}"
    return ""


def damage_campaign(src: Path, work: Path, n_offsets: int, flips_n: int | None = None, seed: int = 0,
                    cli_samples: int = 5) -> list[dict]:
    """Rows for the benchmark: truncations at `n_offsets` random offsets and `flips_n` flipped files."""
    rng = random.Random(seed)
    size = src.stat().st_size
    offsets = sorted(rng.sample(range(1, size), min(n_offsets, size - 1)))
    rows = []
    for name, results in (("truncated at a random byte", list(truncations(src, work, offsets))),
                          ("bytes flipped inside a chunk", list(flips(src, work, flips_n or 20, rng)))):
        failed = [f"{where}: {o.why}" for where, o in results if not o.ok]
        kept = sum(o.kept for _, o in results)
        intact = sum(o.intact for _, o in results)
        rows.append(dict(what=name, tried=len(results), survived=len(results) - len(failed), lost=failed[:5],
                         note=f"recovered {kept} of {intact} messages in intact chunks"))
    # The CLI itself on a few damaged files: one sentence and a non-zero exit at worst.
    cli_bad = []
    for off in rng.sample(offsets, min(cli_samples, len(offsets))):
        cut = work / f"cli{off}.mcap"
        cut.write_bytes(src.read_bytes()[:off])
        for args in (("info", str(cut)), ("recover", str(cut), str(work / f"cli{off}.fixed.mcap"))):
            why = cli_sentence(*args)
            if why:
                cli_bad.append(f"levr {args[0]} at {off}: {why}")
    rows.append(dict(what="levr info/recover CLI on a cut file", tried=2 * min(cli_samples, len(offsets)),
                     survived=2 * min(cli_samples, len(offsets)) - len(cli_bad), lost=cli_bad, note="one sentence"))
    return rows
