"""TCP and UDP receivers for the Quest stream: every line to `/vr/raw`, packets to `/vr/*`.

One selector thread serves the TCP listener, every TCP connection and the UDP socket: the
traffic is a few hundred lines a second, and one thread keeps the per-connection order without
locks. Everything is handed to `emit(topic, msg, mono_ns)` — the recorder's `put`, or live mode's
fan-out — which must not block.
"""

from __future__ import annotations

import errno
import ipaddress
import selectors
import socket
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from google.protobuf.message import Message

from levr_log.capture.quest.pairing import Output, Pairer, TrackingWatch
from levr_log.capture.quest.protocol import MAX_LINE_BYTES, TOO_LONG, Reject, parse_line
from levr_log.errors import UserError
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb

Emit = Callable[[str, Message, int], None]
INCOMPLETE = "incomplete"  # the connection closed in the middle of a line


@dataclass
class QuestServerConfig:
    bind: str = "127.0.0.1"
    tcp_port: int | None = 8000  # None: no TCP listener
    udp_port: int | None = 9000  # None: no UDP socket
    max_line_bytes: int = MAX_LINE_BYTES
    tracking_timeout_s: float = 0.5
    pinky_shifted: bool | None = None  # None: from the dialect
    allow: tuple[str, ...] = ()  # peer addresses taken (`--allow`); empty: any


def parse_allow(values: list[str] | tuple[str, ...] | None) -> tuple[str, ...]:
    """`--allow ADDR` values as normalised IP addresses, or one sentence naming the bad one."""
    out = []
    for v in values or ():
        try:
            out.append(str(ipaddress.ip_address(v.strip())))
        except ValueError:
            raise UserError(f"--allow {v!r} is not an IP address (give the headset's, e.g. --allow 192.168.1.42)") from None
    return tuple(dict.fromkeys(out))


def exposure_warning(config: QuestServerConfig) -> str | None:
    """The warning for a receiver that strangers can reach, or None (loopback, or an --allow list)."""
    if _is_loopback(config.bind):
        return None
    if config.allow:
        return None
    return (f"warning: the Quest receiver listens on {config.bind or 'every interface'}: anyone on the network "
            f"can inject hand poses (in teleop, robot motion); pass --allow HEADSET_ADDR to take only the headset")


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def _peer_ip(addr: tuple) -> str:
    ip = ipaddress.ip_address(addr[0])
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return str(ip)


@dataclass
class _Conn:
    id: int
    sock: socket.socket
    peer: str
    buf: bytearray = field(default_factory=bytearray)
    lines: int = 0
    reads: int = 0
    bytes: int = 0


class QuestServer:
    def __init__(self, config: QuestServerConfig, emit: Emit) -> None:
        self.config = config
        self._emit = emit
        self.pairer = Pairer(pinky_shifted=config.pinky_shifted)
        self._watch = TrackingWatch(config.tracking_timeout_s)
        self._sel = selectors.DefaultSelector()
        self._tcp: socket.socket | None = None
        self._udp: socket.socket | None = None
        self._conns: dict[socket.socket, _Conn] = {}
        self._udp_ids: dict[tuple, int] = {}
        self._udp_datagrams: Counter[int] = Counter()
        self._next_id = 1
        self._counters: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._allow = frozenset(config.allow)
        self._refused_peers: set[str] = set()

    # -- lifecycle ------------------------------------------------------------------------------
    def bind(self) -> QuestServer:
        """Open the sockets (fails on a busy port); nothing is read until `start`, and what
        arrives meanwhile waits in the kernel (listen backlog, UDP buffer)."""
        if self._tcp is not None or self._udp is not None:
            return self
        cfg = self.config
        if cfg.tcp_port is None and cfg.udp_port is None:
            raise UserError("the Quest receiver needs a TCP or a UDP port")
        try:
            if cfg.tcp_port is not None:
                self._tcp = _bind(socket.SOCK_STREAM, cfg.bind, cfg.tcp_port)
                self._tcp.listen(16)
                self._tcp.setblocking(False)
                self._sel.register(self._tcp, selectors.EVENT_READ, "accept")
            if cfg.udp_port is not None:
                self._udp = _bind(socket.SOCK_DGRAM, cfg.bind, cfg.udp_port)
                self._udp.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
                self._udp.setblocking(False)
                self._sel.register(self._udp, selectors.EVENT_READ, "udp")
        except BaseException:
            self._close_sockets()
            raise
        return self

    def start(self) -> QuestServer:
        self.bind()
        warning = exposure_warning(self.config)
        if warning or self._allow:
            self._event(pb.SessionEvent.NOTE, warning or f"Quest receiver on {self.config.bind} takes only "
                        f"{', '.join(sorted(self._allow))} (--allow)", "quest")
        self._thread = threading.Thread(target=self._run, name="quest-server", daemon=True)
        self._thread.start()
        return self

    @property
    def tcp_address(self) -> tuple[str, int] | None:
        return self._tcp.getsockname()[:2] if self._tcp else None

    @property
    def udp_address(self) -> tuple[str, int] | None:
        return self._udp.getsockname()[:2] if self._udp else None

    def stop(self) -> None:
        """Stop reading, emit the packets still pending, close every socket. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        self._close_sockets()

    def __enter__(self) -> QuestServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def counters(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counters)

    def _count(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counters[name] += n

    # -- the loop -------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                for key, _ in self._sel.select(timeout=0.05):
                    if key.data == "accept":
                        self._accept()
                    elif key.data == "udp":
                        self._read_udp()
                    else:
                        self._read_tcp(key.data)
                now = time.monotonic_ns()
                for ev in self._watch.poll(now):
                    self._emit(topics.SESSION_EVENTS, ev, now)
            for conn in list(self._conns.values()):
                self._drop(conn, "the capture stopped")
            self._emit_packets(self.pairer.close_all())
        except Exception as e:  # noqa: BLE001 — a receiver bug must be recorded, not kill capture silently
            self._count("vr/server_errors")
            self._event(pb.SessionEvent.ERROR, f"Quest receiver stopped: {type(e).__name__}: {e}", "quest")
            raise

    def _accept(self) -> None:
        assert self._tcp is not None
        while True:
            try:
                sock, addr = self._tcp.accept()
            except (BlockingIOError, InterruptedError):
                return
            if not self._allowed(addr, "tcp"):
                sock.close()
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn = _Conn(id=self._new_id(), sock=sock, peer=_peer(addr))
            self._conns[sock] = conn
            self._sel.register(sock, selectors.EVENT_READ, conn)
            self._count("vr/connections")
            self._event(pb.SessionEvent.CLIENT_CONNECTED, f"tcp {conn.peer}", f"quest/{conn.id}")

    def _read_tcp(self, conn: _Conn) -> None:
        try:
            data = conn.sock.recv(1 << 16)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as e:
            self._drop(conn, f"read failed: {e.strerror or e}")
            return
        if not data:
            self._drop(conn, "closed by the headset")
            return
        mono, wall = time.monotonic_ns(), time.time_ns()
        packet = conn.reads
        conn.reads += 1
        conn.bytes += len(data)
        conn.buf += data
        *lines, rest = bytes(conn.buf).split(b"\n")
        conn.buf = bytearray(rest)
        for line in lines:
            self._line(conn.id, conn.lines, packet, line, pb.RawLine.TCP, conn.peer, mono, wall, udp=False)
            conn.lines += 1
        if len(conn.buf) > self.config.max_line_bytes:
            # An endless line: keep its head as evidence and hang up before it eats the memory.
            head = bytes(conn.buf[: self.config.max_line_bytes])
            conn.buf.clear()
            self._record_unparsed(conn, packet, head, TOO_LONG, mono, wall)
            self._drop(conn, f"a line longer than {self.config.max_line_bytes} bytes")

    def _read_udp(self) -> None:
        assert self._udp is not None
        while True:
            try:
                data, addr = self._udp.recvfrom(1 << 16)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self._count("vr/udp_errors")
                return
            if self._allowed(addr, "udp"):
                self.datagram(data, addr, time.monotonic_ns(), time.time_ns())

    def datagram(self, data: bytes, addr: tuple, mono: int, wall: int) -> None:
        """One UDP datagram from `addr`, received at `mono`/`wall` (ns). Lockstep collection
        (levr_log/sim/collect.py) hands the stand-in's datagrams in here on simulation time."""
        cid = self._udp_ids.get(addr)
        if cid is None:
            cid = self._udp_ids[addr] = self._new_id()
            self._emit(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.CLIENT_CONNECTED,
                                                              text=f"udp {_peer(addr)}", source=f"quest/{cid}"), mono)
        packet = self._udp_datagrams[cid]
        self._udp_datagrams[cid] += 1
        self._count("vr/datagrams")
        lines = data.split(b"\n")
        if len(lines) > 1 and lines[-1] == b"":
            lines.pop()  # tolerate a trailing newline (the app sends none)
        for i, line in enumerate(lines):
            self._line(cid, i, packet, line, pb.RawLine.UDP, _peer(addr), mono, wall, udp=True)
        self._emit_packets(self.pairer.end_packet(cid))

    def _allowed(self, addr: tuple, transport: str) -> bool:
        """True for a peer on the --allow list (or with no list); a refused connection or datagram
        is counted, and each refused address is one event."""
        if not self._allow:
            return True
        ip = _peer_ip(addr)
        if ip in self._allow:
            return True
        self._count(f"vr/refused/{transport}")
        if ip not in self._refused_peers:
            self._refused_peers.add(ip)
            self._event(pb.SessionEvent.NOTE, f"refused {transport} from {ip}: not in --allow ({', '.join(sorted(self._allow))}); "
                        "later packets from it are only counted", "quest")
        return False

    # -- per line -------------------------------------------------------------------------------
    def _line(
        self, cid: int, index: int, packet: int, data: bytes, transport: int, peer: str, mono: int, wall: int,
        *, udp: bool,
    ) -> None:
        if data.endswith(b"\r"):
            data = data[:-1]
        parsed = parse_line(data)
        truncated = len(data) > self.config.max_line_bytes
        raw = pb.RawLine(
            data=data[: self.config.max_line_bytes] if truncated else data,
            transport=transport, peer=peer, connection_id=cid, line_index=index, packet_index=packet,
            recv_mono_ns=mono, recv_wall_ns=wall, truncated=truncated,
        )
        if truncated and not isinstance(parsed, Reject):
            parsed = Reject(TOO_LONG, f"{len(data)} bytes")
        self._count("vr/lines")
        if isinstance(parsed, Reject):
            raw.reject_reason = parsed.reason
            self._count(f"vr/rejected/{parsed.reason}")
        self._emit(topics.VR_RAW, raw, mono)
        self._emit_packets(self.pairer.feed(cid, parsed, mono, udp=udp))

    def _record_unparsed(self, conn: _Conn, packet: int, data: bytes, reason: str, mono: int, wall: int) -> None:
        raw = pb.RawLine(data=data, transport=pb.RawLine.TCP, peer=conn.peer, connection_id=conn.id,
                         line_index=conn.lines, packet_index=packet, recv_mono_ns=mono, recv_wall_ns=wall,
                         reject_reason=reason, truncated=True)
        conn.lines += 1
        self._count("vr/lines")
        self._count(f"vr/rejected/{reason}")
        self._emit(topics.VR_RAW, raw, mono)
        self._emit_packets(self.pairer.feed(conn.id, Reject(reason, ""), mono))

    def _emit_packets(self, outputs: list[Output]) -> None:
        for topic, msg, mono in outputs:
            if isinstance(msg, pb.HandTracking):
                side = "left" if msg.side == pb.LEFT else "right"
                self._count(f"vr/packets/{side}")
                for ev in self._watch.seen(side, mono):
                    self._emit(topics.SESSION_EVENTS, ev, mono)
            else:
                self._count("vr/packets/head")
            self._emit(topic, msg, mono)

    def _drop(self, conn: _Conn, why: str) -> None:
        if conn.buf:
            # Bytes after the last newline never became a line: keep them, flagged.
            mono, wall = time.monotonic_ns(), time.time_ns()
            self._record_unparsed(conn, conn.reads - 1, bytes(conn.buf), INCOMPLETE, mono, wall)
            conn.buf.clear()
        self._emit_packets(self.pairer.close(conn.id))
        self._conns.pop(conn.sock, None)
        try:
            self._sel.unregister(conn.sock)
        except (KeyError, ValueError):
            pass
        conn.sock.close()
        if conn.bytes == 0:
            self._count("vr/probes")
        self._event(pb.SessionEvent.CLIENT_DISCONNECTED,
                    f"tcp {conn.peer}: {why}; {conn.lines} lines, {conn.bytes} bytes", f"quest/{conn.id}")

    def _event(self, kind: int, text: str, source: str) -> None:
        self._emit(topics.SESSION_EVENTS, pb.SessionEvent(kind=kind, text=text, source=source), time.monotonic_ns())

    def _new_id(self) -> int:
        cid, self._next_id = self._next_id, self._next_id + 1
        return cid

    def _close_sockets(self) -> None:
        for s in (self._tcp, self._udp):
            if s is not None:
                try:
                    self._sel.unregister(s)
                except (KeyError, ValueError):
                    pass
                s.close()
        self._tcp = self._udp = None
        for conn in list(self._conns.values()):
            conn.sock.close()
        self._conns.clear()


def _bind(kind: int, host: str, port: int) -> socket.socket:
    proto = "TCP" if kind == socket.SOCK_STREAM else "UDP"
    try:
        infos = socket.getaddrinfo(host, port, type=kind)
    except socket.gaierror:
        raise UserError(f"cannot bind the Quest receiver to {host!r}: not a known address") from None
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, kind)
    if kind == socket.SOCK_STREAM:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(addr)
    except OSError as e:
        sock.close()
        if e.errno == errno.EADDRINUSE:
            flag = "--tcp-port" if proto == "TCP" else "--udp-port"
            raise UserError(f"{proto} port {port} on {host} is already in use (another capture?); choose another with {flag}") from None
        raise UserError(f"cannot bind the Quest receiver to {proto} {host}:{port}: {e.strerror or e}") from None
    return sock


def _peer(addr: tuple) -> str:
    return f"{addr[0]}:{addr[1]}"

