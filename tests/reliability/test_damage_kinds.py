"""Every kind of damage the B16 campaign makes (tests/reliability/mutate.py), a few seeded copies each,
through the readers in process: `levr info`'s summary, `levr recover` and the catalog's row never raise
anything but a one-sentence LogError, and recover keeps what it reports."""

from __future__ import annotations

import random

import pytest

from levr_log.catalog.build import describe_file
from levr_log.errors import UserError
from levr_log.log import SessionWriter, topics
from levr_log.log.info import file_info
from levr_log.log.pb import levr_pb2 as pb
from levr_log.log.recover import recover
from tests.reliability.damage import chunk_map
from tests.reliability.mutate import KINDS, damage, layout

T0 = 1_750_000_000_000_000_000


def _session(path, n, salt):
    with SessionWriter(path, metadata={"levr.session": {"kind": "test"}}, attachments={"a.yaml": b"a: 1\n"},
                       live=False, chunk_size=4096) as w:
        for i in range(n):
            w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.NOTE, text=f"{salt} {i}"), T0 + i * 10**6)
            w.write(topics.VR_RAW, pb.RawLine(data=f"{salt} line {i} ".encode() * 4), T0 + i * 10**6 + 1)
    return path


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("kinds")
    return _session(d / "a.mcap", 900, "a"), _session(d / "b.mcap", 500, "b")


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_each_kind_of_damage_is_read_or_refused_in_one_sentence(pair, tmp_path, kind):
    a, b = pair
    data, other = a.read_bytes(), b.read_bytes()
    lay = layout(data, chunk_map(a))
    assert lay.summary and len(lay.chunks) > 10
    rng = random.Random(f"kinds:{kind}")
    for i in range(6):
        d = damage(data, lay, rng, other, kind)
        bad = tmp_path / f"{i}.mcap"
        bad.write_bytes(d.data)
        for read in (file_info, describe_file):
            try:
                read(bad)
            except UserError as e:
                assert "\n" not in str(e) and str(e).startswith(str(bad)), str(e)
        try:
            rep = recover(bad, tmp_path / f"{i}.fixed.mcap")
        except UserError:
            assert len(d.data) < 40, f"{d.note}: recover refused a file with a header"
            continue
        fixed = file_info(tmp_path / f"{i}.fixed.mcap")
        assert not fixed.damage and sum(t.count for t in fixed.topics) == rep.messages, d.note
        if kind not in ("duplicate", "splice"):  # all but these leave every intact chunk where the index says
            assert rep.messages >= d.intact_messages(lay), d.note


def test_a_damaged_file_does_not_stop_the_catalog(pair, tmp_path):
    """The corpus is catalogued; the damaged and the cut file are rows of their own, verdict discard with the
    reader's sentence, so `--where "verdict = 'keep'"` leaves them out."""
    import subprocess
    import sys

    import pyarrow.parquet as pq

    a, _ = pair
    data = a.read_bytes()
    lay = layout(data, chunk_map(a))
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    (corpus / "good.mcap").write_bytes(data)
    (corpus / "flipped.mcap").write_bytes(damage(data, lay, random.Random(1), b"", "flip_chunk").data)
    (corpus / "cut.mcap").write_bytes(data[: len(data) // 2])
    out = tmp_path / "catalog.parquet"
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "catalog", str(corpus), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = {x["name"]: x for x in pq.read_table(out).to_pylist()}
    # (this bare test session is judged on its own merits: no reason of its says it is unreadable)
    assert rows["good.mcap"]["kind"] == "session" and not any("unreadable" in x for x in rows["good.mcap"]["reasons"])
    assert rows["cut.mcap"]["kind"] == "unreadable" and "truncated" in rows["cut.mcap"]["reasons"][0]
    # Its summary is intact, so the row is a session's; judging it reads the damaged chunk.
    assert rows["flipped.mcap"]["verdict"] == "discard"
    assert "CRC does not match" in rows["flipped.mcap"]["reasons"][0]
    assert "unreadable, catalogued as discard" in r.stdout
