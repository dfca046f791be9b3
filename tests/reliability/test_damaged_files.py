"""A session cut at any byte or with bytes flipped inside a chunk: `levr recover` / `levr info` never crash
(a LogError sentence at worst) and recover keeps every message of every chunk the damage left intact."""

from __future__ import annotations

import random
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from levr_log.log import SessionWriter, topics
from levr_log.log.info import file_info
from levr_log.log.pb import levr_pb2 as pb
from levr_log.log.recover import recover
from tests.reliability.damage import check_damaged, chunk_map, cli_sentence, flip_in_chunk, truncations

T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp("damage") / "s.mcap"
    # Small chunks: many of them, so a cut or a flip has intact chunks on both sides.
    with SessionWriter(path, metadata={"levr.session": {"kind": "test"}}, attachments={"a.yaml": b"a: 1\n"},
                       live=False, chunk_size=2048) as w:
        for i in range(1200):
            w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.NOTE, text=f"event {i}"), T0 + i * 10**6)
            if i % 3 == 0:
                w.write(topics.VR_RAW, pb.RawLine(data=f"line {i} ".encode() * 8), T0 + i * 10**6)
    spans = chunk_map(path)
    assert len(spans) > 20 and sum(s.messages for s in spans) == 1600
    return path


@settings(max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fraction=st.floats(0.0, 1.0))
def test_a_cut_anywhere_keeps_every_complete_chunk(session, tmp_path_factory, fraction):
    size = session.stat().st_size
    off = max(1, min(size - 1, int(fraction * size)))
    [(_, outcome)] = list(truncations(session, tmp_path_factory.mktemp("cut"), [off]))
    assert outcome.ok, outcome.why
    assert outcome.kept >= outcome.intact


# The damage a random run once found (see the test below), as the chunk's index in the fixture and
# each flipped byte's place in that chunk's records with its XOR mask.
ONCE_CRASHED = dict(chunk=19, spots=[(112, 0x31), (186, 0xC8), (409, 0x03)])


# A flip inside the chunk that declares the schemas and channels: the later chunks' messages on those
# channels are kept too, from the declarations the finished file's summary section repeats.
@settings(max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(chunk=st.integers(0, 2**16),
       spots=st.lists(st.tuples(st.integers(0, 2**20), st.integers(1, 255)), min_size=1, max_size=4))
@example(**ONCE_CRASHED)
def test_flipped_bytes_lose_only_their_chunk(session, tmp_path_factory, chunk, spots):
    spans = chunk_map(session)
    span = spans[chunk % len(spans)]
    width = span.records_end - span.records_start
    changes = {span.records_start + at % width: mask for at, mask in spots}
    outcome = flip_in_chunk(session, tmp_path_factory.mktemp("flip"), span, sorted(changes.items()))
    assert outcome.ok, f"chunk at {span.start}, (byte, xor) {sorted(changes.items())}: {outcome.why}"


def test_the_flip_that_once_crashed_levr_info(session, tmp_path):
    """Bytes 23677 ^ 0x31, 23751 ^ 0xc8 and 23974 ^ 0x03 of the fixture as it was then (since schemas/levr.proto
    grew by a hold reason, FOLLOW's fields and FRAME_SKIPPED, 141 bytes later: 23818, 23892, 24115), all in its 20th chunk:
    read without its CRC checked, that chunk decoded into a message whose log time was beyond 2⁶³ ns and
    `levr info` died of an OverflowError. Now the CRC fails, info summarises the other 46 chunks and
    names the damaged one, and the exit is one sentence."""
    span = chunk_map(session)[ONCE_CRASHED["chunk"]]
    assert span.start == 23653, "the fixture's layout changed: find this damage's new place"
    data = bytearray(session.read_bytes())
    for at, mask in ONCE_CRASHED["spots"]:
        data[span.records_start + at] ^= mask
    assert [span.records_start + at for at, _ in ONCE_CRASHED["spots"]] == [23818, 23892, 24115]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))

    info = file_info(bad)
    assert info.damage == ["chunk at byte 23653: its CRC does not match its contents"]
    assert sum(t.count for t in info.topics) == 1600 - span.messages and info.messages_unread == span.messages

    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "info", str(bad)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    [line] = r.stderr.strip().splitlines()
    assert line.startswith("levr: ") and "damaged" in line and "levr recover" in line
    assert "/session/events" in r.stdout and "damaged chunk at byte 23653" in r.stdout


def test_two_hundred_random_offsets(session, tmp_path):
    rng = random.Random(16)
    offsets = sorted(rng.sample(range(1, session.stat().st_size), 200))
    results = list(truncations(session, tmp_path, offsets))
    bad = [(off, o.why) for off, o in results if not o.ok]
    assert not bad, bad[:5]
    assert sum(o.kept for _, o in results) >= sum(o.intact for _, o in results) > 0


def test_the_cli_says_one_sentence_on_a_cut_file(session, tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(session.read_bytes()[: session.stat().st_size // 2])
    assert cli_sentence("info", str(cut)) == ""
    assert cli_sentence("recover", str(cut), str(tmp_path / "fixed.mcap")) == ""
    head = tmp_path / "head.mcap"
    head.write_bytes(session.read_bytes()[:20])  # inside the header: nothing to recover
    assert cli_sentence("recover", str(head), str(tmp_path / "fixed2.mcap")) == ""
    assert check_damaged(head, tmp_path / "fixed3.mcap", 0).ok


def test_a_killed_file_without_summary_cannot_name_a_channel_declared_only_in_a_damaged_chunk(session, tmp_path):
    """The limit: levr's writer (like mcap's) declares a channel once, in the chunk where it is first used;
    a killed recorder's file has no summary to repeat it. Every later message of that channel is intact but
    unnamed: recover counts it (`messages_undeclared`) and keeps everything else."""
    spans = chunk_map(session)
    data = bytearray(session.read_bytes()[: spans[-1].end])  # as a killed recorder leaves it: no summary
    first = spans[0]
    data[(first.records_start + first.records_end) // 2] ^= 0x5A
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bytes(data))
    rep = recover(cut, tmp_path / "fixed.mcap")
    intact = sum(s.messages for s in spans[1:])
    assert rep.chunks_damaged == 1 and not rep.complete
    assert rep.messages_undeclared > 0 and rep.messages + rep.messages_undeclared == intact
    # The same damage in the finished file loses only the damaged chunk.
    whole = bytearray(session.read_bytes())
    whole[(first.records_start + first.records_end) // 2] ^= 0x5A
    cut.write_bytes(bytes(whole))
    rep = recover(cut, tmp_path / "fixed2.mcap")
    assert rep.messages == intact and rep.messages_undeclared == 0 and rep.complete


def test_a_flipped_attachment_is_damage_not_a_crash(tmp_path):
    """Found by the B16 campaign (catalog, seed 16, files 1742 and 1907 of a `levr capture` of two hands):
    bytes flipped inside the embodiment's YAML attachment. mcap's reader does not check an attachment's
    CRC, so the robot description decoded into bytes that are not UTF-8 and `levr catalog` printed a
    UnicodeDecodeError. Now the CRC is checked: the reader says the attachment is corrupt, catalog gives
    the session a `discard` row with that sentence, and retarget refuses in one sentence."""
    from levr_log.embodiment import load_embodiment
    from levr_log.embodiment.session import record
    from levr_log.log import LogError, LogFile

    meta, files = record(load_embodiment("franka_xhand"))
    src = tmp_path / "s.mcap"
    with SessionWriter(src, metadata={"levr.session": {"kind": "test"}, "levr.embodiment": meta},
                       attachments=files, live=False) as w:
        for i in range(10):
            w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.NOTE, text=f"e{i}"), T0 + i * 10**6)
    with LogFile(src) as lf:
        ai = next(a for a in lf.summary.attachment_indexes if a.name == "embodiment.yaml")
    data = bytearray(src.read_bytes())
    data[ai.offset + ai.length - 40] ^= 0x8C  # inside the YAML text, before the CRC
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with LogFile(bad) as lf, pytest.raises(LogError, match="attachment is corrupt .its CRC does not match"):
        lf.attachments()
    assert cli_sentence("catalog", str(bad), "--out", str(tmp_path / "c.parquet")) == ""
    import pyarrow.parquet as pq

    [row] = pq.read_table(tmp_path / "c.parquet").to_pylist()
    assert row["verdict"] == "discard" and "attachment is corrupt" in str(row["reasons"])
    assert cli_sentence("retarget", str(bad), "--out", str(tmp_path / "r")) == ""
