"""Ways a session file gets damaged, as pure functions of its bytes and a seeded RNG.

Each kind returns the damaged bytes and the byte ranges of the original it touched, so a campaign
can say which chunks the damage left intact (their messages are what `levr recover` must keep):
    flip       1–8 bytes anywhere XORed with a random mask (a bad sector, a cosmic ray)
    flip_chunk 1–4 bytes inside one chunk's compressed records (its CRC must catch it)
    cut        the file ends at a random byte (a killed writer, a full disk, a partial copy)
    zero       a range of 1 B–64 KiB set to zero (a hole a filesystem left)
    duplicate  a range copied over another place, or inserted there (a confused copy tool)
    splice     the head of this session followed by the tail of another one
    chunk_len  a chunk record's length prefix rewritten
    chunk_hdr  a chunk's start/end time, uncompressed size, CRC or records length rewritten
    summary    a field of a summary-section record (statistics, an index, the footer) rewritten: a
               summary section that lies about a file whose data is intact
"""

from __future__ import annotations

import random
import struct
from collections.abc import Callable
from dataclasses import dataclass

from tests.reliability.damage import ChunkSpan

DATA_END, FOOTER = 0x0F, 0x02


@dataclass(frozen=True)
class Layout:
    """Where a finished file's records lie: its chunks and its summary section's records."""

    size: int
    chunks: list[ChunkSpan]
    summary: list[tuple[int, int, int]]  # (opcode, body start, body end) from DataEnd's successor to the footer
    data_end: int  # offset of the DataEnd record (the summary section starts after it)


def layout(data: bytes, chunks: list[ChunkSpan]) -> Layout:
    pos = chunks[-1].end if chunks else 8
    recs, data_end = [], len(data)
    while pos + 9 <= len(data) - 8:
        op, n = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == DATA_END:
            data_end = pos
        elif data_end < len(data):
            recs.append((op, pos + 9, pos + 9 + n))
        pos += 9 + n
    return Layout(len(data), chunks, recs, data_end)


@dataclass(frozen=True)
class Damaged:
    kind: str
    data: bytes
    touched: list[tuple[int, int]]  # [start, end) ranges of the original whose bytes changed or went
    note: str

    def intact_messages(self, lay: Layout) -> int:
        """Messages of chunks the damage did not touch (a stream reader may still not reach them all)."""
        return sum(c.messages for c in lay.chunks if not any(a < c.end and c.start < b for a, b in self.touched))


def _u64_lie(rng: random.Random, old: int) -> int:
    return rng.choice([0, 1, 2**63, 2**64 - 1, 2**63 - 1, max(0, old - 1), old + 1, old * 2, old // 2,
                       rng.getrandbits(64), rng.getrandbits(32)]) % 2**64


def flip(data, lay, rng, other):
    b = bytearray(data)
    spots = sorted({rng.randrange(len(b)) for _ in range(rng.randint(1, 8))})
    for s in spots:
        b[s] ^= rng.randrange(1, 256)
    return Damaged("flip", bytes(b), [(s, s + 1) for s in spots], f"bytes {spots}")


def flip_chunk(data, lay, rng, other):
    c = rng.choice(lay.chunks)
    b = bytearray(data)
    spots = sorted({rng.randrange(c.records_start, c.records_end) for _ in range(rng.randint(1, 4))})
    for s in spots:
        b[s] ^= rng.randrange(1, 256)
    return Damaged("flip_chunk", bytes(b), [(s, s + 1) for s in spots], f"chunk at {c.start}, bytes {spots}")


def cut(data, lay, rng, other):
    at = rng.randrange(1, len(data))
    return Damaged("cut", data[:at], [(at, len(data))], f"cut at {at}")


def zero(data, lay, rng, other):
    n = min(len(data) - 1, int(2 ** rng.uniform(0, 16)))
    a = rng.randrange(0, len(data) - n)
    return Damaged("zero", data[:a] + bytes(n) + data[a + n:], [(a, a + n)], f"{n} bytes zeroed at {a}")


def duplicate(data, lay, rng, other):
    n = min(len(data) // 2, int(2 ** rng.uniform(0, 16)))
    src, dst = rng.randrange(0, len(data) - n), rng.randrange(0, len(data) - n)
    piece = data[src:src + n]
    if rng.random() < 0.5:
        return Damaged("duplicate", data[:dst] + piece + data[dst + n:], [(dst, dst + n)],
                       f"{n} bytes from {src} written over {dst}")
    # Inserted: every byte from dst on has moved, so no chunk after it is where the index says.
    return Damaged("duplicate", data[:dst] + piece + data[dst:], [(dst, len(data))], f"{n} bytes from {src} inserted at {dst}")


def splice(data, lay, rng, other):
    a, b = rng.randrange(1, len(data)), rng.randrange(0, len(other))
    return Damaged("splice", data[:a] + other[b:], [(a, len(data))], f"head to {a}, other's tail from {b}")


def chunk_len(data, lay, rng, other):
    c = rng.choice(lay.chunks)
    old = struct.unpack_from("<Q", data, c.start + 1)[0]
    new = _u64_lie(rng, old)
    b = bytearray(data)
    struct.pack_into("<Q", b, c.start + 1, new)
    return Damaged("chunk_len", bytes(b), [(c.start, c.end)] if new != old else [], f"chunk at {c.start}: length {old} → {new}")


def chunk_hdr(data, lay, rng, other):
    c = rng.choice(lay.chunks)
    body = c.start + 9
    field, off, width = rng.choice([("start time", 0, 8), ("end time", 8, 8), ("uncompressed size", 16, 8),
                                    ("crc", 24, 4), ("records length", c.records_start - 8 - body, 8)])
    fmt = "<Q" if width == 8 else "<I"
    old = struct.unpack_from(fmt, data, body + off)[0]
    new = _u64_lie(rng, old) % 2 ** (8 * width)
    b = bytearray(data)
    struct.pack_into(fmt, b, body + off, new)
    return Damaged("chunk_hdr", bytes(b), [(c.start, c.end)] if new != old else [],
                   f"chunk at {c.start}: {field} {old} → {new}")


def summary(data, lay, rng, other):
    if not lay.summary:
        return flip(data, lay, rng, other)
    op, a, z = rng.choice(lay.summary)
    if z - a < 8:
        at = a
        b = bytearray(data)
        b[at] ^= rng.randrange(1, 256)
        return Damaged("summary", bytes(b), [], f"record 0x{op:02x} byte {at} flipped")
    at = a + rng.randrange(0, z - a - 7)
    old = struct.unpack_from("<Q", data, at)[0]
    new = _u64_lie(rng, old)
    b = bytearray(data)
    struct.pack_into("<Q", b, at, new)
    # The data section is untouched: every chunk is intact, whatever the summary now says.
    return Damaged("summary", bytes(b), [], f"record 0x{op:02x}: 8 bytes at {at} {old} → {new}")


KINDS: dict[str, Callable[..., Damaged]] = {
    f.__name__: f for f in (flip, flip_chunk, cut, zero, duplicate, splice, chunk_len, chunk_hdr, summary)}


def damage(data: bytes, lay: Layout, rng: random.Random, other: bytes, kind: str | None = None) -> Damaged:
    """One damaged copy of `data` (of `kind`, or one drawn at random); `other` is a second session for splices."""
    return KINDS[kind or rng.choice(sorted(KINDS))](data, lay, rng, other)
