"""The robot I/O wire format (docs/robot-protocol.md): format and parse every line. Pure, no I/O.

Numbers go out as `%.6f`; on input any finite decimal is accepted (`.` only, optional exponent),
nothing else — Python's `float()` would also take "1_0", "infinity" and " 1 ", which a C++
server would not, so a strict pattern decides what a number is.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

ARM_DOF = 7  # the reference server's (a FER); levr's server says its own in HELLO
PROTOCOL_VERSION = 1
MAX_LINE_BYTES = 4096  # a 19-joint SET_ALL is ~250 bytes; anything near this is garbage
UNKNOWN = "Unknown command"  # the reference server's exact text, which clients key on

# Requests with the number of floats they carry ("arm", "hand", "all" resolve at parse time).
REFERENCE_COMMANDS = ("GET_STATE", "SET_POSITION", "MOVE_TO_START", "STOP", "DISCONNECT")
EXTENSION_COMMANDS = (
    "HELLO", "AUTH", "LIMITS", "GET_HAND_STATE", "SET_HAND", "SET_ALL", "SIM_QPOS", "SIM_SCENE", "SUBSCRIBE",
    "UNSUBSCRIBE", "FOLLOW",
)
CAPS = ("hand", "stream", "limits", "all", "follow")
SIM_CAP = "sim"  # a simulated backend: SIM_QPOS, SIM_SCENE and SIM lines in a subscription

_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


class ProtocolError(ValueError):
    """A line that breaks the protocol; `str(e)` is the one-sentence reason sent after `ERROR `."""


@dataclass(frozen=True)
class Request:
    command: str
    values: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the numbers, if any
    text: str = ""  # HELLO's client version, AUTH's secret
    arm_dof: int = ARM_DOF

    def arm(self) -> np.ndarray:
        return self.values[:self.arm_dof]

    def hand(self) -> np.ndarray:
        if self.command == "FOLLOW":
            return self.values[1 + 4 * self.arm_dof:]
        return self.values[self.arm_dof:] if self.command == "SET_ALL" else self.values

    def arm_state(self) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """FOLLOW's (time s, position rad, velocity rad/s, acceleration rad/s², goal rad) of the arm."""
        v, a = self.values, self.arm_dof
        return float(v[0]), v[1:1 + a], v[1 + a:1 + 2 * a], v[1 + 2 * a:1 + 3 * a], v[1 + 3 * a:1 + 4 * a]


@dataclass(frozen=True)
class ArmState:
    q: np.ndarray  # (arm_dof,) rad
    dq: np.ndarray  # (arm_dof,) rad/s
    T_base_ee: np.ndarray  # (4, 4) O_T_EE, metres

    def line(self) -> str:
        return "STATE " + fmt(self.q, self.dq, self.T_base_ee.ravel(order="F"))


@dataclass(frozen=True)
class HandState:
    q: np.ndarray
    dq: np.ndarray
    effort: np.ndarray

    def line(self) -> str:
        return "HAND_STATE " + fmt(self.q, self.dq, self.effort)


@dataclass(slots=True)
class StreamSample:
    """One control-loop sample: what a STREAM line carries. (Not frozen: one is built every
    millisecond, and a frozen dataclass's __init__ costs several times more.)"""

    tick: int
    t_ns: int  # the server's control-loop clock
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    T_base_ee: np.ndarray
    hand_q: np.ndarray
    hand_dq: np.ndarray
    hand_effort: np.ndarray

    def line(self) -> str:
        return (f"STREAM {self.tick} {self.t_ns} "
                + fmt(self.q, self.dq, self.tau, self.T_base_ee.ravel(order="F"),
                      self.hand_q, self.hand_dq, self.hand_effort))

    @property
    def arm(self) -> ArmState:
        return ArmState(self.q, self.dq, self.T_base_ee)

    @property
    def hand(self) -> HandState:
        return HandState(self.hand_q, self.hand_dq, self.hand_effort)


@dataclass(slots=True)
class SimSample:
    """The whole sim scene at one tick: what a SIM line carries (a subscription with a sim rate)."""

    tick: int
    sim_ns: int  # simulated time since the scene's reset
    t_ns: int  # the control loop's clock (the STREAM lines' t_ns)
    host_ns: int  # the server host's monotonic clock when the loop stepped this tick
    qpos: np.ndarray  # (nq,) MuJoCo qpos of the scene

    def line(self) -> str:
        return f"SIM {self.tick} {self.sim_ns} {self.t_ns} {self.host_ns} {self.qpos.size} " + fmt(self.qpos)


@dataclass(frozen=True)
class Limits:
    arm_min: np.ndarray
    arm_max: np.ndarray
    hand_min: np.ndarray
    hand_max: np.ndarray

    def line(self) -> str:
        return "LIMITS " + fmt(self.arm_min, self.arm_max, self.hand_min, self.hand_max)


@dataclass(frozen=True)
class ServerInfo:
    """What `HELLO` told the client (`reference()` when the server answered `ERROR Unknown command`).

    `embodiment` and `joints` (arm joints, then the end effector's) say which robot the numbers are
    for; a server that does not say (an older levr) leaves them empty."""

    protocol: int
    arm_dof: int
    hand_dof: int
    rate_hz: float
    backend: str
    auth_required: bool
    caps: frozenset[str]
    embodiment: str = ""
    joints: tuple[str, ...] = ()

    @classmethod
    def reference(cls) -> ServerInfo:
        return cls(0, ARM_DOF, 0, 1000.0, "reference", False, frozenset())

    @property
    def extended(self) -> bool:
        return self.protocol >= 1

    def line(self) -> str:
        return (f"OK levr/{self.protocol} arm_dof={self.arm_dof} hand_dof={self.hand_dof} "
                f"rate_hz={self.rate_hz:g} backend={self.backend} "
                f"auth={'required' if self.auth_required else 'none'} caps={','.join(sorted(self.caps))}"
                + (f" embodiment={self.embodiment}" if self.embodiment else "")
                + (f" joints={','.join(self.joints)}" if self.joints else ""))


@dataclass(frozen=True)
class Ok:
    """An `OK` reply; `clamped` names the joints a `--clamp` server moved into its limits."""

    clamped: tuple[str, ...] = ()

    def line(self) -> str:
        return "OK clamped " + ",".join(self.clamped) if self.clamped else "OK"


# -- formatting ---------------------------------------------------------------------------------

def fmt(*arrays: np.ndarray) -> str:
    """Numbers as `%.6f`, space-separated, in the order given."""
    flat = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays]) if arrays else np.zeros(0)
    return " ".join(f"{v:.6f}" for v in flat.tolist())


def request_line(command: str, values: np.ndarray | None = None, text: str = "") -> str:
    """One request line without its newline. FOLLOW's numbers go out exact (the shortest decimal
    that reads back as the same double): its states are joined in exactly their interval, and a
    state rounded to 1e-6 is off its own path by more than the jerk limit can absorb in 14 ms."""
    parts = [command]
    if text:
        parts.append(text)
    if values is not None and np.asarray(values).size:
        parts.append(" ".join(map(repr, np.asarray(values, dtype=float).ravel().tolist())) if command == "FOLLOW"
                     else fmt(values))
    return " ".join(parts)


def error_line(reason: str) -> str:
    return f"ERROR {reason}"


def sim_qpos_line(qpos: np.ndarray) -> str:
    return f"SIM_QPOS {len(qpos)} " + fmt(qpos)


def sim_scene_line(xml: str) -> str:
    """`SIM_SCENE <sha256> <base64 of the MJCF>`: one line however long the scene is."""
    import base64
    import hashlib

    data = xml.encode("utf-8")
    return f"SIM_SCENE {hashlib.sha256(data).hexdigest()} {base64.b64encode(data).decode('ascii')}"


def parse_sim_scene(line: str) -> str:
    import base64
    import binascii
    import hashlib

    tokens = line.split()
    if len(tokens) != 3 or tokens[0] != "SIM_SCENE":
        raise ProtocolError(f"expected a SIM_SCENE line, got {_show(line[:40])}")
    try:
        data = base64.b64decode(tokens[2], validate=True)
    except (binascii.Error, ValueError):
        raise ProtocolError("SIM_SCENE is not base64") from None
    if hashlib.sha256(data).hexdigest() != tokens[1]:
        raise ProtocolError("SIM_SCENE does not match its sha256")
    return data.decode("utf-8", errors="replace")


# -- parsing ------------------------------------------------------------------------------------

_DECIMAL_CHARS = re.compile(r"[0-9eE+\-. ]*")


def parse_numbers(tokens: list[str], offset: int = 0) -> np.ndarray:
    """Strict decimal parsing; `offset` shifts the positions named in errors."""
    # Fast path (a 1 kHz STREAM line has 73 numbers): over these characters float()'s grammar is
    # exactly the decimal grammar above, so C-speed conversion plus a finiteness check decides;
    # anything else takes the token-by-token path that names the offender.
    if _DECIMAL_CHARS.fullmatch(" ".join(tokens)):
        try:
            fast = np.array(tokens, dtype=float)
        except ValueError:
            fast = None
        if fast is not None and np.isfinite(fast).all():
            return fast
    out = np.empty(len(tokens))
    for i, tok in enumerate(tokens):
        if _NONFINITE.fullmatch(tok):
            raise ProtocolError(f"not finite: {tok.lower().lstrip('+')} at position {i + offset}")
        if not _NUMBER.fullmatch(tok):
            raise ProtocolError(f"not a number: {_show(tok)}")
        v = float(tok)
        if not np.isfinite(v):
            raise ProtocolError(f"not finite: {tok} at position {i + offset}")
        out[i] = v
    return out


def _show(tok: str) -> str:
    return ascii(tok if len(tok) <= 24 else tok[:21] + "...")  # ASCII: it may go on the wire


def value_count(command: str, hand_dof: int, arm_dof: int = ARM_DOF) -> int | None:
    """How many numbers a request carries (None: it carries a word, not numbers)."""
    return {
        "SET_POSITION": arm_dof, "MOVE_TO_START": arm_dof, "SET_HAND": hand_dof,
        "SET_ALL": arm_dof + hand_dof, "SUBSCRIBE": 1, "FOLLOW": 1 + 4 * arm_dof + hand_dof,
    }.get(command, 0 if command in REFERENCE_COMMANDS + EXTENSION_COMMANDS else None)


def parse_request(line: str | bytes, hand_dof: int, arm_dof: int = ARM_DOF) -> Request:
    """A request line (without `\\n`) → Request, or ProtocolError with the reply's reason."""
    if isinstance(line, bytes):
        if len(line) > MAX_LINE_BYTES:
            raise ProtocolError(f"line too long: {len(line)} bytes, the limit is {MAX_LINE_BYTES}")
        # A byte that is not ASCII stays visible as `\xNN` (never a valid token), and keeps every
        # reason ASCII: the reason goes back on the wire, which is ASCII.
        line = line.decode("ascii", errors="backslashreplace")
    tokens = line.split()
    if not tokens:
        raise ProtocolError(UNKNOWN)
    command, args = tokens[0], tokens[1:]
    n = value_count(command, hand_dof, arm_dof)
    if n is None:
        raise ProtocolError(UNKNOWN)
    if command in ("HELLO", "AUTH"):
        if len(args) != 1:
            raise ProtocolError(f"wrong count: {command} takes 1 word, got {len(args)}")
        return Request(command, text=args[0])
    if command == "SUBSCRIBE" and len(args) == 2:
        n = 2  # SUBSCRIBE <rate_hz> <sim_rate_hz>: SIM lines too, from a sim backend
    if len(args) != n:
        unit = "number" if n == 1 else "numbers"
        what = "1 or 2 numbers" if command == "SUBSCRIBE" else f"{n} {unit}"
        raise ProtocolError(f"wrong count: {command} takes {what}, got {len(args)}")
    values = parse_numbers(args)
    if command == "SUBSCRIBE" and not values[0] > 0:
        raise ProtocolError(f"bad rate: SUBSCRIBE takes a rate above 0 Hz, got {args[0]}")
    if command == "SUBSCRIBE" and values.size == 2 and not values[1] > 0:
        raise ProtocolError(f"bad rate: SUBSCRIBE takes a sim rate above 0 Hz, got {args[1]}")
    return Request(command, values, arm_dof=arm_dof)


def _split(line: str, keyword: str, count: int | None = None) -> np.ndarray:
    tokens = line.split()
    if not tokens or tokens[0] != keyword:
        raise ProtocolError(f"expected a {keyword} line, got {_show(line)}")
    if count is not None and len(tokens) - 1 != count:
        raise ProtocolError(f"wrong count: {keyword} has {count} numbers, got {len(tokens) - 1}")
    return parse_numbers(tokens[1:])


def parse_state(line: str, arm_dof: int = ARM_DOF) -> ArmState:
    a = arm_dof
    v = _split(line, "STATE", 2 * a + 16)
    return ArmState(v[:a], v[a:2 * a], v[2 * a:2 * a + 16].reshape(4, 4, order="F"))


def parse_hand_state(line: str, hand_dof: int) -> HandState:
    v = _split(line, "HAND_STATE", 3 * hand_dof)
    return HandState(v[:hand_dof], v[hand_dof:2 * hand_dof], v[2 * hand_dof:])


def parse_limits(line: str, hand_dof: int, arm_dof: int = ARM_DOF) -> Limits:
    v = _split(line, "LIMITS", 2 * arm_dof + 2 * hand_dof)
    a, h = arm_dof, hand_dof
    return Limits(v[:a], v[a:2 * a], v[2 * a:2 * a + h], v[2 * a + h:])


def parse_sim_qpos(line: str) -> np.ndarray:
    tokens = line.split()
    if len(tokens) < 2 or tokens[0] != "SIM_QPOS":
        raise ProtocolError(f"expected a SIM_QPOS line, got {_show(line)}")
    nq = parse_numbers(tokens[1:2])[0]
    if nq != int(nq) or len(tokens) - 2 != int(nq):
        raise ProtocolError(f"wrong count: SIM_QPOS says {tokens[1]} numbers, got {len(tokens) - 2}")
    return parse_numbers(tokens[2:])


def parse_stream(line: str, hand_dof: int, arm_dof: int = ARM_DOF) -> StreamSample:
    tokens = line.split()
    a = arm_dof
    n = 3 * a + 16 + 3 * hand_dof
    if len(tokens) != n + 3 or tokens[0] != "STREAM":
        raise ProtocolError(f"expected a STREAM line with {n + 2} fields, got {_show(line[:40])}")
    if not (tokens[1].isdigit() and tokens[2].lstrip("-").isdigit()):
        raise ProtocolError(f"bad STREAM header: {_show(' '.join(tokens[1:3]))}")
    v = parse_numbers(tokens[3:])
    h, e = hand_dof, 3 * a + 16
    return StreamSample(int(tokens[1]), int(tokens[2]), v[:a], v[a:2 * a], v[2 * a:3 * a],
                        v[3 * a:e].reshape(4, 4, order="F"), v[e:e + h], v[e + h:e + 2 * h], v[e + 2 * h:])


def parse_sim(line: str) -> SimSample:
    tokens = line.split()
    if len(tokens) < 6 or tokens[0] != "SIM":
        raise ProtocolError(f"expected a SIM line, got {_show(line[:40])}")
    if not all(t.lstrip("-").isdigit() for t in tokens[1:6]):
        raise ProtocolError(f"bad SIM header: {_show(' '.join(tokens[1:6]))}")
    nq = int(tokens[5])
    if len(tokens) - 6 != nq:
        raise ProtocolError(f"wrong count: SIM says {nq} numbers, got {len(tokens) - 6}")
    return SimSample(int(tokens[1]), int(tokens[2]), int(tokens[3]), int(tokens[4]), parse_numbers(tokens[6:]))


def parse_hello(line: str) -> ServerInfo:
    """A `HELLO` reply. `ERROR Unknown command` (a reference server) gives `ServerInfo.reference()`."""
    line = line.strip()
    if line == error_line(UNKNOWN):
        return ServerInfo.reference()
    tokens = line.split()
    if len(tokens) < 2 or tokens[0] != "OK" or not tokens[1].startswith("levr/"):
        raise ProtocolError(f"not a HELLO reply: {_show(line)}")
    fields = dict(t.split("=", 1) for t in tokens[2:] if "=" in t)
    try:
        return ServerInfo(
            protocol=int(tokens[1].removeprefix("levr/")),
            arm_dof=int(fields.get("arm_dof", ARM_DOF)),
            hand_dof=int(fields.get("hand_dof", 0)),
            rate_hz=float(fields.get("rate_hz", 1000)),
            backend=fields.get("backend", ""),
            auth_required=fields.get("auth") == "required",
            caps=frozenset(c for c in fields.get("caps", "").split(",") if c),
            embodiment=fields.get("embodiment", ""),
            joints=tuple(j for j in fields.get("joints", "").split(",") if j),
        )
    except ValueError:
        raise ProtocolError(f"not a HELLO reply: {_show(line)}") from None


def parse_ok(line: str) -> Ok:
    """`OK` / `OK clamped a,b` → Ok; `ERROR <reason>` → ProtocolError(reason)."""
    line = line.strip()
    if line == "OK":
        return Ok()
    if line.startswith("OK clamped "):
        return Ok(tuple(line.removeprefix("OK clamped ").split(",")))
    if line.startswith("ERROR"):
        raise ProtocolError(line.removeprefix("ERROR").strip() or "error without a reason")
    raise ProtocolError(f"unexpected reply: {_show(line)}")
