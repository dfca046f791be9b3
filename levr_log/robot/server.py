"""The robot I/O server: one thread per TCP connection in front of one ControlLoop.

Every request gets exactly one reply line; a refused request changes nothing. Loopback is the
default bind; any other address needs a shared secret, and with a secret every command but
HELLO/AUTH waits for a successful AUTH. Streaming (SUBSCRIBE) runs on its own sender thread fed
by a bounded queue, so a slow reader loses samples (tick gaps) and never stalls the loop.
"""

from __future__ import annotations

import hmac
import ipaddress
import itertools
import queue
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np

from levr_log.embodiment.limits import OutOfLimits
from levr_log.errors import UserError
from levr_log.log.pb import levr_pb2 as pb
from levr_log.robot import protocol as P
from levr_log.robot.control import ControlLoop, Tick
from levr_log.robot.follow import StreamState, check_state
from levr_log.robot.statelog import StateLog

MAX_BAD_SECRETS = 3
STREAM_QUEUE = 1000  # samples buffered per subscriber (1 s at 1 kHz) before ticks are dropped
STREAM_SNDBUF = 64 * 1024  # a stream socket should not hoard seconds of stale state either
SECRET_ENV = "LEVR_ROBOT_SECRET"


@dataclass(frozen=True)
class ServerConfig:
    host: str = "127.0.0.1"
    port: int = 5000  # 0: an ephemeral port (tests)
    secret: str = ""
    clamp: bool = False  # clamp out-of-limit targets (and say so) instead of refusing them
    backend_name: str = "sim"


def is_loopback(host: str) -> bool:
    if not host:
        return False  # "" binds every interface
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return all(ipaddress.ip_address(a[4][0]).is_loopback for a in socket.getaddrinfo(host, None))
        except OSError:
            return False


class RobotServer:
    def __init__(self, loop: ControlLoop, config: ServerConfig, log: StateLog | None = None) -> None:
        if not is_loopback(config.host) and not config.secret:
            self._refuse_open_bind(config.host)
        self.loop = loop
        self.config = config
        self.log = log
        self._ids = itertools.count(1)
        self._seq = itertools.count()
        self._closing = threading.Event()
        self._conns: dict[int, socket.socket] = {}
        self._conns_lock = threading.Lock()
        self._sock = socket.socket(socket.AF_INET6 if ":" in config.host else socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._sock.bind((config.host, config.port))
        except OSError as e:
            self._sock.close()
            raise UserError(f"cannot listen on {config.host}:{config.port} ({e.strerror})") from None
        self._sock.listen(16)
        self.port = self._sock.getsockname()[1]
        self._accept_thread: threading.Thread | None = None
        b = loop.backend
        self.hand_dof, self.arm_dof = b.hand_dof, b.arm_dof
        caps = set(P.CAPS) | ({P.SIM_CAP} if b.simulated else set())
        self.info = P.ServerInfo(P.PROTOCOL_VERSION, self.arm_dof, self.hand_dof, b.rate_hz,
                                 config.backend_name, bool(config.secret), frozenset(caps),
                                 b.embodiment_name, tuple(loop.arm_limits.names) + tuple(loop.hand_limits.names))

    @staticmethod
    def _refuse_open_bind(host: str) -> None:
        raise UserError(
            f"refusing to listen on {host or 'all interfaces'} without a shared secret: "
            f"pass --secret or set {SECRET_ENV} (or bind 127.0.0.1)"
        )

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> RobotServer:
        self._accept_thread = threading.Thread(target=self._accept, name="levr-accept", daemon=True)
        self._accept_thread.start()
        return self

    def close(self) -> None:
        """Stop accepting, drop every connection (each disconnect holds), stop the loop."""
        self._closing.set()
        try:
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._sock.close()
        with self._conns_lock:
            conns = list(self._conns.values())
        for c in conns:
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self.loop.shutdown()
        if self.log is not None:
            self.log.close()

    def _accept(self) -> None:
        while not self._closing.is_set():
            try:
                conn, peer = self._sock.accept()
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            cid = next(self._ids)
            with self._conns_lock:
                self._conns[cid] = conn
            threading.Thread(target=self._serve, args=(cid, conn, peer), name=f"levr-conn-{cid}",
                             daemon=True).start()

    # -- one connection -----------------------------------------------------------------------
    def _serve(self, cid: int, conn: socket.socket, peer: tuple) -> None:
        session = _Connection(self, cid, conn, f"{peer[0]}:{peer[1]}")
        if self.log:
            self.log.note(pb.SessionEvent.CLIENT_CONNECTED, session.peer, source=f"robot/conn{cid}")
        how = "ended"
        try:
            how = session.run()
        finally:
            session.end_stream()
            self.loop.owner_gone(cid)
            with self._conns_lock:
                self._conns.pop(cid, None)
            try:
                conn.close()
            except OSError:
                pass
            if self.log:
                self.log.note(pb.SessionEvent.CLIENT_DISCONNECTED, f"{session.peer}: {how}", source=f"robot/conn{cid}")


class _Connection:
    def __init__(self, server: RobotServer, cid: int, conn: socket.socket, peer: str) -> None:
        self.server = server
        self.loop = server.loop
        self.cid = cid
        self.conn = conn
        self.peer = peer
        self.authed = not server.config.secret
        self.bad_secrets = 0
        self._send_lock = threading.Lock()
        self._stream: _Stream | None = None
        self.done = False

    def send(self, line: str) -> None:
        with self._send_lock:
            self.conn.sendall(line.encode("ascii") + b"\n")

    def run(self) -> str:
        """Serve until the client goes; returns how it went (for the disconnect note)."""
        buf = b""
        while True:
            try:
                chunk = self.conn.recv(65536)
            except OSError as e:
                return f"gone ({e.strerror or type(e).__name__})"
            if not chunk:
                return "closed"
            buf += chunk
            try:
                while b"\n" in buf:
                    raw, buf = buf.split(b"\n", 1)
                    recv_ns = time.monotonic_ns()
                    if not self.handle(raw.rstrip(b"\r"), recv_ns):
                        return "disconnected"
                if len(buf) > P.MAX_LINE_BYTES:
                    self.send(P.error_line(f"line too long: over {P.MAX_LINE_BYTES} bytes without a newline"))
                    return "sent a line that was too long"
            except OSError as e:  # the client vanished while we replied: a disconnect like any other
                return f"went away during a reply ({e.strerror or type(e).__name__})"

    def handle(self, raw: bytes, recv_ns: int) -> bool:
        """Reply to one line; False ends the connection."""
        try:
            req = P.parse_request(raw, self.server.hand_dof, self.server.arm_dof)
        except P.ProtocolError as e:
            self.send(P.error_line(str(e)))
            return True
        if self._stream is not None and req.command not in ("UNSUBSCRIBE", "DISCONNECT"):
            self.send(P.error_line("subscribed: this connection takes only UNSUBSCRIBE or DISCONNECT"))
            return True
        if not self.authed and req.command not in ("HELLO", "AUTH", "DISCONNECT"):
            self.send(P.error_line("auth required"))
            return True
        try:
            reply = getattr(self, "do_" + req.command.lower())(req, recv_ns)
        except P.ProtocolError as e:
            reply = P.error_line(str(e))
        if reply is not None:  # None: the handler replied itself
            self.send(reply)
        return not self.done

    # -- reference commands -------------------------------------------------------------------
    def do_get_state(self, req: P.Request, recv_ns: int) -> str:
        s = self.loop.latest.sample
        return P.ArmState(s.q, s.dq, s.T_base_ee).line()

    def _targets(self, req: P.Request) -> tuple[np.ndarray | None, np.ndarray | None, P.Ok]:
        clamp = self.server.config.clamp
        arm = hand = None
        names: tuple[str, ...] = ()
        try:
            if req.command in ("SET_POSITION", "SET_ALL", "MOVE_TO_START"):
                arm, n1 = self.loop.arm_limits.check(req.arm(), clamp)
                names += n1
            if req.command in ("SET_HAND", "SET_ALL"):
                hand, n2 = self.loop.hand_limits.check(req.hand(), clamp)
                names += n2
        except OutOfLimits as e:
            raise P.ProtocolError(str(e)) from None
        return arm, hand, P.Ok(names)

    def _log_command(self, req: P.Request, arm, hand, reply: str, recv_ns: int, source: str) -> None:
        log = self.server.log
        if log is None:
            return
        seq = next(self.server._seq)
        if req.command in ("SET_POSITION", "SET_ALL", "MOVE_TO_START"):
            log.command("arm", req.arm() if arm is None else arm, source, reply, recv_ns, seq)
        if req.command in ("SET_HAND", "SET_ALL"):
            log.command("hand", req.hand() if hand is None else hand, source, reply, recv_ns, seq)

    def _set(self, req: P.Request, recv_ns: int) -> str:
        try:
            arm, hand, ok = self._targets(req)
        except P.ProtocolError as e:
            self._log_command(req, None, None, P.error_line(str(e)), recv_ns, "received")
            raise
        previous = self.loop.owner
        self.loop.submit(self.cid, arm, hand)
        if previous not in (None, self.cid) and self.server.log:
            # Two streaming clients fight over the arm: allowed (the newest wins), but on record.
            self.server.log.note(pb.SessionEvent.NOTE, f"second client: {self.peer} took over from connection {previous}")
        self._log_command(req, arm, hand, ok.line(), recv_ns, "received")
        return ok.line()

    do_set_position = do_set_hand = do_set_all = _set

    def do_follow(self, req: P.Request, recv_ns: int) -> str:
        t_s, q, dq, ddq, goal = req.arm_state()
        clamp = self.server.config.clamp
        try:
            state, names = check_state(self.loop.arm_limits, StreamState(t_s, q, dq, ddq, goal), clamp)
            hand, n2 = self.loop.hand_limits.check(req.hand(), clamp) if self.loop.hand_limits.dof else (None, ())
        except OutOfLimits as e:
            self._log_follow(req, q, None, P.error_line(str(e)), recv_ns)
            raise P.ProtocolError(str(e)) from None
        self.loop.follow(self.cid, state, hand)
        ok = P.Ok(names + n2).line()
        self._log_follow(req, state.q, hand, ok, recv_ns)
        return ok

    def _log_follow(self, req: P.Request, arm, hand, reply: str, recv_ns: int) -> None:
        log = self.server.log
        if log is None:
            return
        seq = next(self.server._seq)
        log.command("arm", arm, "received", reply, recv_ns, seq)
        if self.loop.hand_limits.dof:
            log.command("hand", req.hand() if hand is None else hand, "received", reply, recv_ns, seq)

    def do_move_to_start(self, req: P.Request, recv_ns: int) -> str:
        arm, _, ok = self._targets(req)
        move = self.loop.move_to_start(self.cid, arm)
        self._log_command(req, arm, None, ok.line(), recv_ns, "move_to_start")
        while not move.done.wait(0.05):
            if not self.loop.running:
                return P.error_line("the control loop stopped")
        return ok.line() if move.ok else P.error_line(move.reason)

    def do_stop(self, req: P.Request, recv_ns: int) -> str:
        self.loop.hold("stop")
        if self.server.log:
            self.server.log.note(pb.SessionEvent.NOTE, f"STOP from {self.peer}")
        return "OK"

    def do_disconnect(self, req: P.Request, recv_ns: int) -> str:
        self.end_stream()
        self.done = True
        return "OK"

    # -- extensions ---------------------------------------------------------------------------
    def do_hello(self, req: P.Request, recv_ns: int) -> str:
        return self.server.info.line()

    def do_auth(self, req: P.Request, recv_ns: int) -> str:
        secret = self.server.config.secret
        if secret and hmac.compare_digest(req.text.encode(), secret.encode()):
            self.authed = True
            return "OK"
        if not secret:
            return "OK"
        self.bad_secrets += 1
        self.done = self.bad_secrets >= MAX_BAD_SECRETS
        return P.error_line("bad secret")

    def do_limits(self, req: P.Request, recv_ns: int) -> str:
        a, h = self.loop.arm_limits, self.loop.hand_limits
        return P.Limits(a.q_min, a.q_max, h.q_min, h.q_max).line()

    def do_get_hand_state(self, req: P.Request, recv_ns: int) -> str:
        s = self.loop.latest.sample
        return P.HandState(s.hand_q, s.hand_dq, s.hand_effort).line()

    def do_sim_qpos(self, req: P.Request, recv_ns: int) -> str:
        qpos = self.loop.sim_qpos()
        if qpos is None:
            raise P.ProtocolError("not a sim backend")
        return P.sim_qpos_line(qpos)

    def do_sim_scene(self, req: P.Request, recv_ns: int) -> str:
        xml = self.loop.backend.scene_xml()
        if xml is None:
            raise P.ProtocolError("not a sim backend")
        return P.sim_scene_line(xml)

    def do_subscribe(self, req: P.Request, recv_ns: int) -> None:
        top = self.loop.backend.rate_hz
        rates = [float(v) for v in req.values]
        for rate in rates:
            if rate > top:
                raise P.ProtocolError(f"bad rate: at most {top:g} Hz, got {rate:g}")
        if len(rates) == 2 and not self.loop.backend.simulated:
            raise P.ProtocolError("not a sim backend: no SIM lines to stream")
        self.send("OK")  # before the first STREAM line
        every_sim = max(1, round(top / rates[1])) if len(rates) == 2 else 0
        self._stream = _Stream(self, max(1, round(top / rates[0])), every_sim)
        return None

    def do_unsubscribe(self, req: P.Request, recv_ns: int) -> str:
        self.end_stream()
        return "OK"

    def end_stream(self) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None


class _Stream:
    """Decimated samples of the loop to one connection, on a sender thread: STREAM lines every
    `every` ticks and, from a sim backend, SIM lines (the whole scene) every `every_sim` ticks."""

    def __init__(self, conn: _Connection, every: int, every_sim: int = 0) -> None:
        self.conn = conn
        self.every = every
        self.every_sim = every_sim
        self.q: queue.Queue[Tick | None] = queue.Queue(maxsize=STREAM_QUEUE)
        self.loop = conn.loop
        conn.conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, STREAM_SNDBUF)
        self.loop.sinks = [*self.loop.sinks, self.push]  # swapped, never mutated: the loop iterates it
        self.thread = threading.Thread(target=self._send, name=f"levr-stream-{conn.cid}", daemon=True)
        self.thread.start()

    def push(self, tick: Tick) -> None:
        n = tick.sample.tick
        if n % self.every == 0 or (self.every_sim and n % self.every_sim == 0):
            try:
                self.q.put_nowait(tick)
            except queue.Full:
                pass  # the client reads too slowly: the tick gap tells it so

    def _send(self) -> None:
        while True:
            tick = self.q.get()
            if tick is None:
                return
            n = tick.sample.tick
            lines = []
            if n % self.every == 0:
                lines.append(tick.sample.line())
            if self.every_sim and n % self.every_sim == 0 and tick.sim is not None:
                lines.append(tick.sim.line())
            try:
                self.conn.send("\n".join(lines))
            except OSError:
                return

    def close(self) -> None:
        self.loop.sinks = [s for s in self.loop.sinks if s != self.push]
        while True:  # drop what is queued, then tell the sender to stop
            try:
                self.q.get_nowait()
            except queue.Empty:
                break
        self.q.put(None)
        self.thread.join(timeout=2.0)


def build_server(
    backend: str = "sim",
    *,
    host: str = "127.0.0.1",
    port: int = 5000,
    secret: str = "",
    clamp: bool = False,
    realtime: bool = True,
    log_path: str | None = None,
    limits_path: str | None = None,
    **backend_options: object,
) -> RobotServer:
    """Backend + limits + control loop + (log) + listening socket; call `.start()` to serve."""
    from levr_log.robot.backends import make_backend
    from levr_log.robot.limits import load_limits

    if not is_loopback(host) and not secret:
        # Checked before the backend starts, so a refused bind never moves a robot.
        RobotServer._refuse_open_bind(host)
    embodiment = backend_options.pop("embodiment", None)
    if embodiment is not None:
        from levr_log.embodiment import load_embodiment

        robot = load_embodiment(embodiment)
        if backend not in robot.spec.backends:
            raise UserError(f"embodiment {robot.name} has no {backend} backend "
                            f"(it runs on: {', '.join(robot.spec.backends)})")
        if backend in ("sim", "lerobot"):
            backend_options["embodiment"] = embodiment
        elif robot.name != "franka_xhand" or backend != "xhand":
            raise UserError(f"the {backend} backend drives the robot it was built for; "
                            f"--embodiment {robot.name} needs --backend sim")
    b = make_backend(backend, **backend_options)
    arm, hand = b.limits()
    if limits_path:
        arm, hand = load_limits(limits_path, arm, hand)
    loop = ControlLoop(b, arm, hand, realtime=realtime)
    log = StateLog(log_path, arm, hand, backend=backend, effort_unit=b.effort_unit) if log_path else None
    if log is not None:
        loop.sinks.append(log.tick)
        loop.event_sinks.append(log.event)
    try:
        server = RobotServer(loop, ServerConfig(host, port, secret, clamp, backend), log)
    except UserError:
        if log is not None:
            log.close()
        raise
    loop.start()
    return server


def serve_until_interrupted(server: RobotServer, say=print) -> None:
    """Serve until SIGINT/SIGTERM, then stop in a controlled way and summarise."""
    from levr_log.log import graceful_signals

    server.start()
    loop = server.loop
    mode = "real time" if loop.realtime or not loop.backend.simulated else "as fast as possible"
    say(f"levr serve-robot: backend {server.config.backend_name} on {server.config.host}:{server.port} "
        f"({loop.backend.rate_hz:g} Hz, {mode}, {server.info.embodiment or 'embodiment unnamed'}: "
        f"arm_dof={server.arm_dof} hand_dof={server.hand_dof}, "
        f"{'clamping' if server.config.clamp else 'refusing'} out-of-limit targets, "
        f"auth {'required' if server.config.secret else 'off'}); Ctrl-C stops")
    t0 = time.monotonic()
    with graceful_signals():
        try:
            while loop.running:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        finally:
            say("levr serve-robot: stopping (controlled stop, then hold)")
            server.close()
    logged = f", log {server.log.writer.path} ({server.log.dropped} dropped)" if server.log else ""
    say(f"levr serve-robot: {loop.tick} ticks in {time.monotonic() - t0:.1f} s, "
        f"{loop.overruns} overruns{logged}")
