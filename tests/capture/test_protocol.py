"""The Quest line parser: the spec's examples, format → parse round trips, and garbage that must
be rejected with a stable reason (never an exception)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from levr_log.capture.quest import protocol as P
from levr_log.capture.quest.protocol import (
    HTS,
    LEGACY,
    ParsedLine,
    Reject,
    format_fist_line,
    format_head_line,
    format_landmarks_line,
    format_wrist_line,
    parse_line,
)

SPEC_WRIST = b"Right wrist:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970"


def _landmarks_line(label: str = "Right landmarks", n: int = 63, start: float = 0.0) -> bytes:
    vals = [0.0, 0.0, 0.0] + [round(start + 0.001 * i, 4) for i in range(n - 3)]
    return (label + ":, " + ", ".join(f"{v:.4f}" for v in vals)).encode()


def test_spec_hts_wrist_line():
    p = parse_line(SPEC_WRIST)
    assert isinstance(p, ParsedLine)
    assert (p.side, p.kind) == ("right", "wrist")
    assert p.values.tolist() == [0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970]
    assert p.frame is None and p.time_ns is None and p.left_fist is None
    assert p.dialect_hint == HTS


def test_spec_hts_landmarks_line_starts_at_the_wrist_origin():
    line = b"Right landmarks:, 0.0000, 0.0000, 0.0000, -0.0275, -0.0197, 0.0362" + b", 0.0100" * 57
    p = parse_line(line)
    assert isinstance(p, ParsedLine) and p.kind == "landmarks" and p.values.shape == (63,)
    assert p.values[:6].tolist() == [0.0, 0.0, 0.0, -0.0275, -0.0197, 0.0362]
    assert p.dialect_hint is None  # a landmarks line alone does not say which build sent it


def test_spec_debug_header_carries_frame_and_device_time():
    p = parse_line(b"Right wrist | f = 123 | t = 123456789012345:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970")
    assert isinstance(p, ParsedLine)
    assert (p.frame, p.time_ns) == (123, 123456789012345)
    assert p.values[0] == 0.2502


def test_spec_head_pose_line():
    p = parse_line(b"Head pose:, 0.0100, 1.6200, -0.0300, 0.000, 0.707, 0.000, 0.707")
    assert isinstance(p, ParsedLine) and (p.side, p.kind) == ("head", "pose")
    assert p.values.tolist() == [0.01, 1.62, -0.03, 0.0, 0.707, 0.0, 0.707]


@pytest.mark.parametrize("state", ["open", "closed", "unknown"])
def test_spec_legacy_wrist_line_with_left_fist(state):
    p = parse_line(f"Right wrist:, 0.250, 1.064, 0.254, 0.194, -0.116, 0.094, -0.970, leftFist: {state}".encode())
    assert isinstance(p, ParsedLine)
    assert p.left_fist == state and p.values.shape == (7,) and p.dialect_hint == LEGACY


def test_spec_legacy_udp_fist_broadcast():
    p = parse_line(b"Fist: closed")
    assert isinstance(p, ParsedLine) and (p.kind, p.left_fist) == ("fist", "closed")


def test_spec_empty_line_marks_a_packet_without_wrist():
    for data in (b"", b"\r", b"   "):
        p = parse_line(data)
        assert isinstance(p, ParsedLine) and p.kind == "empty" and p.dialect_hint == HTS


def test_tolerates_trailing_commas_spaces_and_crlf():
    p = parse_line(SPEC_WRIST + b", ,  \r")
    assert isinstance(p, ParsedLine) and p.values[-1] == -0.970
    p = parse_line(b"Left wrist:,0.1,0.2,0.3,0,0,0,1")
    assert isinstance(p, ParsedLine) and p.side == "left"


GARBAGE = [
    (b"Right wrist:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094", P.WRONG_COUNT),
    (_landmarks_line(n=62), P.WRONG_COUNT),
    (_landmarks_line(n=64), P.WRONG_COUNT),
    (b"Right wrist:, nan, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.NON_FINITE),
    (b"Right wrist:, NaN, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.NON_FINITE),
    (b"Right wrist:, 0.2502, Infinity, 0.2540, 0.194, -0.116, 0.094, -0.970", P.NON_FINITE),
    ("Right wrist:, 0.2502, -∞, 0.2540, 0.194, -0.116, 0.094, -0.970".encode(), P.NON_FINITE),
    (b"Right wrist:, 1e999, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.NON_FINITE),
    (b"Right wrist:, 0,2502, 1,0635, 0,2540, 0,194, -0,116, 0,094, -0,970", P.COMMA_DECIMAL),
    (b"Head wrist:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.BAD_LABEL),
    (b"Right pose:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.BAD_LABEL),
    (b"Middle wrist:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.BAD_LABEL),
    (b"Right wrist extra:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.BAD_LABEL),
    (b"Right wrist | f = x:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.BAD_HEADER),
    (b"Right wrist | f 12:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.BAD_HEADER),
    (b"Right wrist | f = 1 | f = 2:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.BAD_HEADER),
    (b"Right wrist | t = -5:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.BAD_HEADER),
    (b"Right wrist:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970, leftFist: maybe", P.BAD_FIST),
    (b"Right wrist:, 0.2502, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970, rightFist: open", P.BAD_FIST),
    (b"Fist: ajar", P.BAD_FIST),
    (b"Right wrist:, 0.2502, abc, 0.2540, 0.194, -0.116, 0.094, -0.970", P.NOT_A_NUMBER),
    (b"Right wrist:, 0.2502, 1_0, 0.2540, 0.194, -0.116, 0.094, -0.970", P.NOT_A_NUMBER),
    (b"Right wrist:, 0.2502, , 0.2540, 0.194, -0.116, 0.094, -0.970", P.NOT_A_NUMBER),
    (b"Right wrist:, 0.2502, 1.0635, 0.2540, 0.0, 0.0, 0.0, 0.0", P.BAD_QUATERNION),
    (b"Right wrist 0.2502 1.0635", P.NO_LABEL),
    (b"\xff\xfeRight wrist:, 1", P.NOT_UTF8),
    (b"Right wrist:, 0.25\xe9, 1.0635, 0.2540, 0.194, -0.116, 0.094, -0.970", P.NOT_UTF8),
    (b"Right landmarks:, " + b"0.0000, " * 200_000, P.TOO_LONG),  # ~1.6 MB
    (b"x" * (1 << 20), P.TOO_LONG),
]


@pytest.mark.parametrize(("data", "reason"), GARBAGE, ids=[r for _, r in GARBAGE])
def test_garbage_is_rejected_with_its_reason(data, reason):
    r = parse_line(data)
    assert isinstance(r, Reject), r
    assert r.reason == reason, r
    assert r.reason in P.REASONS and r.detail


def test_rejects_are_countable_by_reason():
    counts = Counter(r.reason for r in map(parse_line, [d for d, _ in GARBAGE]) if isinstance(r, Reject))
    expected = Counter(reason for _, reason in GARBAGE)
    assert counts == expected


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=2000))
def test_arbitrary_bytes_never_raise(data):
    r = parse_line(data)
    assert isinstance(r, ParsedLine | Reject)
    if isinstance(r, Reject):
        assert r.reason in P.REASONS


_VALID = [SPEC_WRIST, _landmarks_line(), b"Head pose:, 0.0100, 1.6200, -0.0300, 0.000, 0.707, 0.000, 0.707",
          b"Right wrist | f = 7 | t = 99:, 0.250, 1.064, 0.254, 0.194, -0.116, 0.094, -0.970, leftFist: open"]


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(_VALID), st.data())
def test_mutated_valid_lines_never_raise(line, data):
    """Flip, insert or delete bytes of a valid line: every result is a line or a reasoned reject."""
    b = bytearray(line)
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["flip", "insert", "delete"]))
        i = data.draw(st.integers(0, max(len(b) - 1, 0)))
        if op == "flip" and b:
            b[i] = data.draw(st.integers(0, 255))
        elif op == "insert":
            b.insert(i, data.draw(st.sampled_from(list(b",.:| =-e\x00\xff9n"))))
        elif b:
            del b[i]
    r = parse_line(bytes(b))
    assert isinstance(r, ParsedLine | Reject)
    if isinstance(r, ParsedLine) and r.values.size:
        assert np.isfinite(r.values).all()
        assert r.values.size == P.EXPECTED_COUNT[r.kind]


coord = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False)
unit_quat = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: math.sqrt(sum(v * v for v in q)) > 0.2).map(lambda q: np.array(q) / np.linalg.norm(q))
header = st.one_of(st.none(), st.integers(0, 2**40))


def _dec(v: float, d: int) -> float:
    return float(f"{v:.{d}f}")


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["left", "right"]), st.lists(coord, min_size=3, max_size=3), unit_quat, header, header)
def test_hts_wrist_round_trip(side, p, q, f, t):
    line = format_wrist_line(side, np.array(p), q, dialect=HTS, frame=f, time_ns=t)
    r = parse_line(line)
    assert isinstance(r, ParsedLine), (line, r)
    assert (r.side, r.kind, r.frame, r.time_ns, r.left_fist) == (side, "wrist", f, t, None)
    assert r.values.tolist() == [_dec(v, 4) for v in p] + [_dec(v, 3) for v in q]


@settings(max_examples=300, deadline=None)
@given(st.lists(coord, min_size=3, max_size=3), unit_quat, st.sampled_from(P.FIST_STATES))
def test_legacy_wrist_round_trip(p, q, fist):
    r = parse_line(format_wrist_line("right", np.array(p), q, dialect=LEGACY, left_fist=fist))
    assert isinstance(r, ParsedLine) and r.left_fist == fist and r.dialect_hint == LEGACY
    assert r.values.tolist() == [_dec(v, 3) for v in (*p, *q)]


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(["left", "right"]), st.lists(st.floats(-0.3, 0.3, allow_nan=False), min_size=63, max_size=63),
       st.sampled_from([HTS, LEGACY]), header)
def test_landmarks_round_trip(side, values, dialect, f):
    r = parse_line(format_landmarks_line(side, np.array(values), dialect=dialect, frame=f))
    assert isinstance(r, ParsedLine) and r.kind == "landmarks"
    assert r.values.tolist() == [_dec(v, 4) for v in values]
    assert r.frame == (f if dialect == HTS else None)


@settings(max_examples=100, deadline=None)
@given(st.lists(coord, min_size=3, max_size=3), unit_quat, header)
def test_head_round_trip(p, q, f):
    r = parse_line(format_head_line(np.array(p), q, frame=f))
    assert isinstance(r, ParsedLine) and (r.side, r.kind, r.frame) == ("head", "pose", f)
    assert r.values.tolist() == [_dec(v, 4) for v in p] + [_dec(v, 3) for v in q]


def test_formatter_reproduces_the_apps_decimals():
    line = format_wrist_line("right", np.array([0.25024, 1.06349, 0.254]), np.array([0.1944, -0.1161, 0.0939, -0.9701]))
    assert line == SPEC_WRIST
    legacy = format_wrist_line("right", np.array([0.25024, 1.06349, 0.254]), np.array([0.1944, -0.1161, 0.0939, -0.9701]),
                               dialect=LEGACY, left_fist="open")
    assert legacy == b"Right wrist:, 0.250, 1.063, 0.254, 0.194, -0.116, 0.094, -0.970, leftFist: open"
    assert format_landmarks_line("left", np.zeros(63)).startswith(b"Left landmarks:, 0.0000, 0.0000, ")
    assert format_landmarks_line("right", -1e-6 * np.ones(63)).count(b"-") == 0  # no "-0.0000"
    assert format_fist_line("open") == b"Fist: open"
    assert parse_line(format_fist_line("closed")).left_fist == "closed"


def test_header_numbers_wider_than_the_packet_fields_are_refused():
    """Found by benchmarks/b10_fuzz.py: `t = 6736225767362257346` with digits repeated overflowed
    the packet's int64 and killed capture's receiver thread."""
    from levr_log.capture.quest.protocol import BAD_HEADER, Reject, parse_line

    ok = b"Head pose | f = 18446744073709551615 | t = 9223372036854775807:, 0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0"
    assert not isinstance(parse_line(ok), Reject)
    for bad in (b"| f = 18446744073709551616", b"| t = 9223372036854775808", b"| t = " + b"9" * 400):
        r = parse_line(b"Head pose " + bad + b":, 0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0")
        assert isinstance(r, Reject) and r.reason == BAD_HEADER and len(r.detail) < 80


def test_a_huge_quaternion_is_refused_without_a_warning():
    import warnings

    from levr_log.capture.quest.protocol import BAD_QUATERNION, parse_line

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = parse_line(b"Right wrist:, 0.1, 1.2, 0.3, 1e200, 0.0, 0.0, 1.0")
    assert r.reason == BAD_QUATERNION
