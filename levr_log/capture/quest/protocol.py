"""The Quest hand-tracking wire protocol: a pure line parser for both app dialects, and the
formatter the stand-in Quest uses (spec/quest-protocol.md).

A line is `<Side> <kind>[ | k = v ...]:, v0, v1, ...` (legacy wrist lines end with
`, leftFist: open|closed|unknown`; legacy also sends `Fist: open|closed` over UDP). The parser
never raises on input: every line is either a `ParsedLine` or a `Reject` with a stable
snake_case reason that capture counts and stores in `/vr/raw`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

# Longest line accepted (bytes). A real landmarks line is ~600 bytes; anything near this is junk.
MAX_LINE_BYTES = 16 * 1024

LEGACY = "legacy_tcp"
HTS = "hts_v1"

EXPECTED_COUNT = {"wrist": 7, "landmarks": 63, "pose": 7}
_STREAMS = {("right", "wrist"), ("right", "landmarks"), ("left", "wrist"), ("left", "landmarks"), ("head", "pose")}
FIST_STATES = ("open", "closed", "unknown")

# Reject reasons (stable: they are stored in files and counted in /capture/stats).
TOO_LONG = "too_long"
NOT_UTF8 = "not_utf8"
NO_LABEL = "no_label"
BAD_LABEL = "bad_label"
BAD_HEADER = "bad_header"
BAD_FIST = "bad_fist"
COMMA_DECIMAL = "comma_decimal"
WRONG_COUNT = "wrong_count"
NOT_A_NUMBER = "not_a_number"
NON_FINITE = "non_finite"
BAD_QUATERNION = "bad_quaternion"
REASONS = (TOO_LONG, NOT_UTF8, NO_LABEL, BAD_LABEL, BAD_HEADER, BAD_FIST, COMMA_DECIMAL, WRONG_COUNT,
           NOT_A_NUMBER, NON_FINITE, BAD_QUATERNION)

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
# The app writes fixed-point numbers ("F4"), so an invariant line always has '.'; a comma-decimal
# locale writes "0,2502" and no '.' at all. Digit-comma-digit without any '.' is that locale.
_COMMA_DECIMAL = re.compile(r"\d,\d", re.ASCII)
_NON_FINITE_WORDS = ("nan", "inf", "infinity", "∞")
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)


@dataclass(frozen=True, slots=True)
class ParsedLine:
    """One valid line. `values` are the numbers as sent (wrist/pose: x y z qx qy qz qw, Unity
    world; landmarks: 63 wrist-local values, metres)."""

    side: str  # "right" | "left" | "head"; "" for the empty line
    kind: str  # "wrist" | "landmarks" | "pose" | "fist" | "empty"
    values: np.ndarray = field(default_factory=lambda: _EMPTY, repr=False)
    frame: int | None = None  # debug header `f`
    time_ns: int | None = None  # debug header `t` (headset clock)
    left_fist: str | None = None  # legacy: the left hand's fist state

    @property
    def dialect_hint(self) -> str | None:
        """The dialect this line proves, if any (legacy is right hand only, HTS never sends leftFist)."""
        if self.left_fist is not None or self.kind == "fist":
            return LEGACY
        if self.frame is not None or self.time_ns is not None or self.kind in ("pose", "empty") or self.side == "left":
            return HTS
        if self.kind == "wrist":
            return HTS  # a legacy wrist line always ends with leftFist
        return None


@dataclass(frozen=True, slots=True)
class Reject:
    reason: str
    detail: str


def parse_line(data: bytes) -> ParsedLine | Reject:
    """Parse one line (without its `\\n`). Never raises on any input."""
    if len(data) > MAX_LINE_BYTES:
        return Reject(TOO_LONG, f"{len(data)} bytes, the limit is {MAX_LINE_BYTES}")
    if data.endswith(b"\r"):
        data = data[:-1]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        return Reject(NOT_UTF8, f"invalid UTF-8 at byte {e.start}")
    if not text.strip():
        # HTS: a packet whose wrist pose failed starts with an empty line.
        return ParsedLine(side="", kind="empty")
    colon = text.find(":")
    if colon < 0:
        return Reject(NO_LABEL, "no ':' after a label")
    label, payload = text[:colon], text[colon + 1 :]
    parts = label.split("|")
    header = _parse_header(parts[1:])
    if isinstance(header, Reject):
        return header
    frame, time_ns = header
    words = parts[0].lower().split()
    if words == ["fist"]:
        state = payload.strip().lower()
        if state not in FIST_STATES:
            return Reject(BAD_FIST, f"fist state {payload.strip()!r} is not open, closed or unknown")
        return ParsedLine(side="left", kind="fist", left_fist=state, frame=frame, time_ns=time_ns)
    if len(words) != 2 or (words[0], words[1]) not in _STREAMS:
        return Reject(BAD_LABEL, f"{parts[0].strip()!r} is not a known stream")
    side, kind = words
    return _parse_values(side, kind, payload, frame, time_ns)


_HEADER_MAX = {"f": 2**64 - 1, "t": 2**63 - 1}


def _parse_header(items: list[str]) -> tuple[int | None, int | None] | Reject:
    seen: dict[str, str] = {}
    for item in items:
        key, eq, value = item.partition("=")
        key, value = key.strip().lower(), value.strip()
        if not eq or not key or not value:
            return Reject(BAD_HEADER, f"header item {item.strip()!r} is not 'key = value'")
        if key in seen:
            return Reject(BAD_HEADER, f"header key {key!r} appears twice")
        if key in ("f", "t") and not (value.isascii() and value.isdigit()):
            return Reject(BAD_HEADER, f"header {key} = {value!r} is not a non-negative integer")
        if key in _HEADER_MAX and int(value) > _HEADER_MAX[key]:
            # The packet stores f as uint64 and t as int64: a wider number once killed the receiver.
            return Reject(BAD_HEADER, f"header {key} = {value[:24]} is too large")
        seen[key] = value
    f, t = seen.get("f"), seen.get("t")
    return (int(f) if f is not None else None, int(t) if t is not None else None)


def _parse_values(side: str, kind: str, payload: str, frame: int | None, time_ns: int | None) -> ParsedLine | Reject:
    if "." not in payload and _COMMA_DECIMAL.search(payload):
        return Reject(COMMA_DECIMAL, "a number uses a decimal comma (the headset's locale); refusing to guess")
    tokens = [t.strip() for t in payload.split(",")]
    if tokens and tokens[0] == "":
        tokens.pop(0)  # the ":, " after the label
    while tokens and tokens[-1] == "":
        tokens.pop()  # trailing commas and spaces
    left_fist = None
    if kind == "wrist" and tokens and ":" in tokens[-1]:
        key, _, value = tokens.pop().partition(":")
        state = value.strip().lower()
        if key.strip().lower() != "leftfist" or state not in FIST_STATES:
            return Reject(BAD_FIST, f"trailer {key.strip()}:{value} is not 'leftFist: open|closed|unknown'")
        left_fist = state
    expected = EXPECTED_COUNT[kind]
    if len(tokens) != expected:
        return Reject(WRONG_COUNT, f"{side} {kind} takes {expected} numbers, got {len(tokens)}")
    for i, tok in enumerate(tokens):
        if not _NUMBER.fullmatch(tok):
            word = tok.lower().lstrip("+-")
            if word in _NON_FINITE_WORDS or word.startswith("nan"):
                return Reject(NON_FINITE, f"value {i} is {tok!r}")
            return Reject(NOT_A_NUMBER, f"value {i} is {tok!r}")
    values = np.array([float(t) for t in tokens])
    if not np.isfinite(values).all():
        i = int(np.flatnonzero(~np.isfinite(values))[0])
        return Reject(NON_FINITE, f"value {i} ({tokens[i]}) overflows")
    if kind != "landmarks":
        norm = math.hypot(*values[3:7].tolist())  # no overflow warning for a 1e200 component
        if not 0.5 < norm < 1.5:
            return Reject(BAD_QUATERNION, f"quaternion norm {norm:.3f} is not near 1")
    values.setflags(write=False)
    return ParsedLine(side=side, kind=kind, values=values, frame=frame, time_ns=time_ns, left_fist=left_fist)


# -- formatting (the stand-in Quest) ----------------------------------------------------------------
def _num(v: float, decimals: int) -> str:
    s = f"{v:.{decimals}f}"
    # The app formats -0.00001 as 0.0000; Python keeps the sign of a rounded negative zero.
    return s[1:] if s.startswith("-") and not s.strip("-0.") else s


def _label(side: str, kind: str, frame: int | None, time_ns: int | None) -> str:
    text = f"{side.capitalize()} {kind}"
    if frame is not None:
        text += f" | f = {frame}"
    if time_ns is not None:
        text += f" | t = {time_ns}"
    return text + ":"


def _join(label: str, parts: list[str]) -> bytes:
    return (label + ", " + ", ".join(parts)).encode("ascii")


def format_wrist_line(
    side: str,
    p_unity_m: np.ndarray,
    q_unity_xyzw: np.ndarray,
    *,
    dialect: str = HTS,
    frame: int | None = None,
    time_ns: int | None = None,
    left_fist: str | None = None,
) -> bytes:
    """A wrist line as the app writes it (no newline): HTS 4 decimals for position, 3 for the
    quaternion; legacy 3 decimals throughout plus the `leftFist` trailer."""
    if dialect == LEGACY:
        parts = [_num(v, 3) for v in (*p_unity_m, *q_unity_xyzw)]
        parts.append(f"leftFist: {left_fist or 'unknown'}")
        return _join(_label(side, "wrist", None, None), parts)
    parts = [_num(v, 4) for v in p_unity_m] + [_num(v, 3) for v in q_unity_xyzw]
    return _join(_label(side, "wrist", frame, time_ns), parts)


def format_landmarks_line(
    side: str,
    landmarks_m: np.ndarray,
    *,
    dialect: str = HTS,
    frame: int | None = None,
    time_ns: int | None = None,
) -> bytes:
    """A landmarks line (21×3 wrist-local values, 4 decimals) as the app writes it (no newline)."""
    flat = np.asarray(landmarks_m, dtype=float).reshape(-1)
    if flat.size != 63:
        raise ValueError(f"landmarks need 63 values, got {flat.size}")
    if dialect == LEGACY:
        frame = time_ns = None
    return _join(_label(side, "landmarks", frame, time_ns), [_num(v, 4) for v in flat])


def format_head_line(
    p_unity_m: np.ndarray, q_unity_xyzw: np.ndarray, *, frame: int | None = None, time_ns: int | None = None
) -> bytes:
    parts = [_num(v, 4) for v in p_unity_m] + [_num(v, 3) for v in q_unity_xyzw]
    return _join(_label("head", "pose", frame, time_ns), parts)


def format_fist_line(state: str) -> bytes:
    """The legacy build's UDP broadcast on a left-fist change."""
    if state not in FIST_STATES:
        raise ValueError(f"fist state must be one of {FIST_STATES}, not {state!r}")
    return f"Fist: {state}".encode("ascii")
