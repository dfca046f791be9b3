"""RobotClient: talks to `levr serve-robot` (extended mode) or a lab's reference server.

`HELLO` decides the mode: a reference server answers `ERROR Unknown command`, and the client then
sticks to the five reference commands (no hand, state by polling). A simple reference server is
single-threaded and serves one connection at a time, so everything one process says to a server
goes over one connection: `RobotClient.shared(host, port)` hands every user in the process (teleop,
capture's state logging, replay, the LeRobot plugins) the same thread-safe client, and a reference
server's state is polled with `GET_STATE` on that connection, between the commands. Fail-closed rules:
- a target is checked (count, finite) *before* anything is sent; a bad one raises `InvalidTarget`
  and nothing goes on the wire — the robot keeps its last target and the server's watchdog holds
  it, which is how an exception upstream can never become an all-zero command;
- a refused target (`ERROR ...`) raises `RobotRefused`; the robot did not move for it;
- a lost connection is re-established (bounded attempts) and the request sent once more —
  every request is idempotent — else `RobotError`.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from levr_log import __version__
from levr_log.errors import UserError
from levr_log.models import franka
from levr_log.robot import protocol as P

SECRET_ENV = "LEVR_ROBOT_SECRET"
MOVE_TIMEOUT_S = 300.0  # MOVE_TO_START replies when the slow move has finished
ONE_CONNECTION_HINT = ("a simple reference server serves one connection at a time: is another client "
                       "(levr teleop, capture, replay, LeRobot) connected to it?")


class RobotError(UserError):
    """The robot server cannot be reached or broke the protocol (one sentence)."""


class RobotRefused(RobotError):
    """The server answered `ERROR <reason>`: nothing moved for this request."""


class InvalidTarget(RobotError):
    """A target the client refused to send (wrong count, NaN/inf, None)."""


class _Lines:
    """A TCP connection read and written in `\\n`-terminated lines."""

    def __init__(self, host: str, port: int, timeout_s: float) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.buf = b""

    def send(self, line: str) -> None:
        self.sock.sendall(line.encode("ascii") + b"\n")

    def read(self, timeout_s: float) -> str:
        self.sock.settimeout(timeout_s)
        while b"\n" not in self.buf:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("the server closed the connection")
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.rstrip(b"\r").decode("ascii", errors="replace")

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


def checked(values: object, n: int, what: str) -> np.ndarray:
    """`values` as n finite floats, or InvalidTarget (nothing is sent)."""
    if values is None:
        raise InvalidTarget(f"not sent: the {what} target is missing")
    try:
        v = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InvalidTarget(f"not sent: the {what} target is not numbers") from None
    if v.size != n:
        raise InvalidTarget(f"not sent: the {what} target needs {n} numbers, got {v.size}")
    if not np.isfinite(v).all():
        i = int(np.flatnonzero(~np.isfinite(v))[0])
        raise InvalidTarget(f"not sent: the {what} target is not finite at position {i}")
    return v


class RobotClient:
    _registry: ClassVar[dict[tuple[str, int], RobotClient]] = {}
    _registry_lock: ClassVar[threading.Lock] = threading.Lock()

    @classmethod
    def shared(cls, host: str = "127.0.0.1", port: int = 5000, **options) -> RobotClient:
        """The process's one client (one connection) to `host:port`; each call must be paired with a
        `close()`, and the connection closes with the last one. The first caller's options win."""
        with cls._registry_lock:
            c = cls._registry.get((host, port))
            if c is not None:
                c._users += 1
                return c
            c = cls(host, port, **options)
            c._users = 1
            cls._registry[(host, port)] = c
            return c

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 5000,
        *,
        secret: str | None = None,
        timeout_s: float = 2.0,
        reconnect_attempts: int = 3,
    ) -> None:
        self.host, self.port = host, port
        self.secret = secret if secret is not None else os.environ.get(SECRET_ENV, "")
        self.timeout_s = timeout_s
        self.reconnect_attempts = reconnect_attempts
        self.info = P.ServerInfo.reference()
        self._conn: _Lines | None = None
        self._lock = threading.RLock()  # one request and its reply at a time, from any thread
        self._users = 0  # >0: a shared client (see `shared`)
        self.reconnects = 0
        self.last_sent_mono_ns = 0  # when the latest request left for the socket (latency reports)
        self.connect()

    # -- connection ---------------------------------------------------------------------------
    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    @property
    def mode(self) -> str:
        return "extended" if self.info.extended else "reference"

    @property
    def hand_dof(self) -> int:
        return self.info.hand_dof

    @property
    def arm_dof(self) -> int:
        return self.info.arm_dof

    def connect(self) -> None:
        with self._lock:
            self._disconnect()
            try:
                self._conn, self.info = self._open(self.timeout_s)
            except TimeoutError:
                raise RobotError(f"the robot server at {self.address} accepted the connection but did not answer "
                                 f"within {self.timeout_s:g} s; {ONE_CONNECTION_HINT}") from None
            except OSError as e:
                raise RobotError(f"cannot reach the robot server at {self.address} ({_why(e)})") from None

    def _open(self, timeout_s: float) -> tuple[_Lines, P.ServerInfo]:
        conn = _Lines(self.host, self.port, timeout_s)
        try:
            conn.send(f"HELLO levr/{__version__}")
            try:
                info = P.parse_hello(conn.read(timeout_s))
            except P.ProtocolError as e:
                raise RobotError(f"{self.address} is not a robot server ({e})") from None
            if info.auth_required:
                if not self.secret:
                    raise RobotError(f"the robot server at {self.address} requires a secret: "
                                     f"pass --secret or set {SECRET_ENV}")
                conn.send(f"AUTH {self.secret}")
                if conn.read(timeout_s) != "OK":
                    raise RobotError(f"the robot server at {self.address} refused the secret")
        except BaseException:
            conn.close()
            raise
        return conn, info

    def close(self) -> None:
        if self._users:
            with self._registry_lock:
                self._users -= 1
                if self._users:
                    return  # someone else in this process still talks over this connection
                if self._registry.get((self.host, self.port)) is self:
                    del self._registry[(self.host, self.port)]
        with self._lock:
            self._disconnect()

    def _disconnect(self) -> None:
        if self._conn is not None:
            try:
                self._conn.send("DISCONNECT")
                self._conn.read(0.5)
            except (OSError, ConnectionError):
                pass
            self._conn.close()
            self._conn = None

    def __enter__(self) -> RobotClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def request(self, line: str, timeout_s: float | None = None) -> str:
        """Send one line, return the reply; one reconnect-and-resend on a broken connection."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        with self._lock:
            for attempt in range(2):
                try:
                    if self._conn is None:
                        self._reconnect()
                    assert self._conn is not None
                    self._conn.send(line)
                    self.last_sent_mono_ns = time.monotonic_ns()
                    return self._conn.read(timeout_s)
                except TimeoutError:
                    self._drop()
                    raise RobotError(f"the robot server at {self.address} did not answer "
                                     f"{line.split()[0]} within {timeout_s:g} s") from None
                except (OSError, ConnectionError) as e:
                    self._drop()
                    if attempt == 1:
                        raise RobotError(f"lost the connection to the robot server at {self.address} ({_why(e)})") from None
                except BaseException:
                    # Interrupted between send and reply (Ctrl-C): the reply still on the wire would
                    # answer the next request, so start the next one on a fresh connection.
                    self._drop()
                    raise
        raise AssertionError("unreachable")

    def _drop(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def _reconnect(self) -> None:
        delay = 0.05
        for i in range(self.reconnect_attempts):
            try:
                self._conn, self.info = self._open(self.timeout_s)
                self.reconnects += 1
                return
            except OSError as e:
                if i == self.reconnect_attempts - 1:
                    raise RobotError(f"cannot reconnect to the robot server at {self.address} ({_why(e)})") from None
                time.sleep(delay)
                delay *= 2

    def _ok(self, line: str, timeout_s: float | None = None) -> P.Ok:
        reply = self.request(line, timeout_s)
        try:
            return P.parse_ok(reply)
        except P.ProtocolError as e:
            raise RobotRefused(f"the robot server refused {line.split()[0]}: {e}") from None

    def _need(self, cap: str, what: str) -> None:
        if cap not in self.info.caps:
            raise RobotError(f"the robot server at {self.address} ({self.mode} mode) cannot {what}")

    # -- reference commands -------------------------------------------------------------------
    def get_state(self) -> P.ArmState:
        return self._parse(lambda s: P.parse_state(s, self.arm_dof), self.request("GET_STATE"))

    def set_arm(self, q_arm: object) -> P.Ok:
        return self._ok(P.request_line("SET_POSITION", checked(q_arm, self.arm_dof, "arm")))

    def move_to_start(self, q_arm: object, timeout_s: float = MOVE_TIMEOUT_S) -> P.Ok:
        return self._ok(P.request_line("MOVE_TO_START", checked(q_arm, self.arm_dof, "arm")), timeout_s)

    def stop(self) -> P.Ok:
        return self._ok("STOP")

    # -- extensions (reference mode degrades where it can) ------------------------------------
    def set_hand(self, q_hand: object) -> P.Ok:
        self._need("hand", "command a hand")
        return self._ok(P.request_line("SET_HAND", checked(q_hand, self.hand_dof, "hand")))

    def set_all(self, q_arm: object, q_hand: object | None = None) -> P.Ok:
        """Arm and hand in one round trip; a server without a hand gets the arm only."""
        arm = checked(q_arm, self.arm_dof, "arm")
        if "all" not in self.info.caps or not self.hand_dof:
            return self._ok(P.request_line("SET_POSITION", arm))
        hand = checked(q_hand, self.hand_dof, "hand")
        return self._ok(P.request_line("SET_ALL", np.concatenate([arm, hand])))

    @property
    def follows(self) -> bool:
        """Whether the server takes FOLLOW (else `follow` sends positions)."""
        return "follow" in self.info.caps

    def follow(self, t_s: float, q_arm: object, dq_arm: object, ddq_arm: object, goal_arm: object,
               q_hand: object | None = None) -> P.Ok:
        """Pass the arm through position `q_arm` with velocity `dq_arm` and acceleration `ddq_arm`,
        stamped `t_s` on this sender's clock (only intervals matter), on a path that comes to rest
        at `goal_arm`, and the hand to `q_hand`; a server that cannot follow (no `follow` cap: the
        reference) gets the positions (`set_all`)."""
        if not self.follows:
            return self.set_all(q_arm, q_hand)
        parts = [np.array([t_s], dtype=float), checked(q_arm, self.arm_dof, "arm"),
                 checked(dq_arm, self.arm_dof, "arm velocity"), checked(ddq_arm, self.arm_dof, "arm acceleration"),
                 checked(goal_arm, self.arm_dof, "arm goal")]
        if self.hand_dof:
            parts.append(checked(q_hand, self.hand_dof, "hand"))
        return self._ok(P.request_line("FOLLOW", np.concatenate(parts)))

    def get_hand_state(self) -> P.HandState:
        self._need("hand", "report a hand")
        return self._parse(lambda s: P.parse_hand_state(s, self.hand_dof), self.request("GET_HAND_STATE"))

    def limits(self) -> P.Limits:
        """Position limits; a reference server does not say, so the FER's datasheet range is assumed."""
        if "limits" not in self.info.caps:
            e = np.zeros(0)
            return P.Limits(np.array(franka.Q_MIN_RAD), np.array(franka.Q_MAX_RAD), e, e)
        return self._parse(lambda s: P.parse_limits(s, self.hand_dof, self.arm_dof), self.request("LIMITS"))

    def sim_qpos(self) -> np.ndarray:
        return self._parse(P.parse_sim_qpos, self.request("SIM_QPOS"))

    def sim_scene(self) -> str:
        """The MJCF a sim backend runs (so its state can be rendered elsewhere)."""
        self._need(P.SIM_CAP, "send its sim scene (it is not a sim backend)")
        return self._parse(P.parse_sim_scene, self.request("SIM_SCENE"))

    def subscribe(self, rate_hz: float) -> Subscription:
        """State samples at `rate_hz`: a stream on a connection of its own from levr's server; from a
        reference server, `GET_STATE` polled on this client's connection between its commands."""
        return Subscription(self, rate_hz)

    def _parse(self, parse, reply: str):
        try:
            return parse(reply)
        except P.ProtocolError as e:
            if reply.startswith("ERROR"):
                raise RobotRefused(f"the robot server at {self.address} said: {reply}") from None
            raise RobotError(f"the robot server at {self.address} sent a bad reply ({e})") from None


class Subscription:
    """Iterator of StreamSamples; `close()` (or leaving a `with`) ends it.

    Polling a reference server shares the client's one connection with its commands: each poll
    waits for the command in flight, and after each poll the connection is left free for at least as
    long as the poll took, so commands never queue behind polls. The rate is therefore at most
    `rate_hz` and at most half the round-trip rate; `achieved_hz` says what it was."""

    def __init__(self, client: RobotClient, rate_hz: float) -> None:
        self.client = client
        self.rate_hz = rate_hz
        self.hand_dof, self.arm_dof = client.hand_dof, client.arm_dof
        self.polled = "stream" not in client.info.caps
        self._closed = False
        self._conn: _Lines | None = None
        self.polls = 0
        self._t_first = self._t_last = 0
        if self.polled:
            return
        try:
            self._conn, _ = client._open(client.timeout_s)
            self._conn.send(f"SUBSCRIBE {rate_hz:g}")
            reply = self._conn.read(client.timeout_s)
            if reply != "OK":
                raise RobotRefused(f"the robot server at {client.address} refused SUBSCRIBE: {reply}")
        except OSError as e:
            raise RobotError(f"cannot open a state stream to {client.address} ({_why(e)})") from None

    @property
    def achieved_hz(self) -> float:
        """Samples per second so far (polled: what the round trip allowed)."""
        span = (self._t_last - self._t_first) / 1e9
        return (self.polls - 1) / span if self.polls > 1 and span > 0 else 0.0

    def __iter__(self) -> Iterator[P.StreamSample]:
        return self._polled() if self.polled else self._streamed()

    def _streamed(self) -> Iterator[P.StreamSample]:
        while not self._closed:
            try:
                line = self._conn.read(max(1.0, 20.0 / self.rate_hz))
            except (OSError, ConnectionError):
                if self._closed:
                    return
                raise RobotError(f"the state stream from {self.client.address} broke") from None
            if line.startswith("STREAM"):
                yield P.parse_stream(line, self.hand_dof, self.arm_dof)

    def _polled(self) -> Iterator[P.StreamSample]:
        period_ns = round(1e9 / self.rate_hz)
        nxt = time.monotonic_ns()
        e = np.zeros(0)
        while not self._closed:
            t0 = time.monotonic_ns()
            try:
                s = self.client.get_state()  # on the command connection, between the commands
            except RobotError as err:
                if self._closed:
                    return
                raise RobotError(f"polling state from {self.client.address} failed ({err})") from None
            t1 = time.monotonic_ns()
            if not self.polls:
                self._t_first = t1
            self._t_last = t1
            # The server read its state somewhere inside the round trip: the middle is the best guess.
            yield P.StreamSample(self.polls, (t0 + t1) // 2, s.q, s.dq, np.zeros(self.arm_dof), s.T_base_ee, e, e, e)
            self.polls += 1
            nxt = max(nxt + period_ns, t1 + (t1 - t0))
            time.sleep(max(0, nxt - time.monotonic_ns()) / 1e9)

    def close(self) -> None:
        self._closed = True
        if self._conn is None:
            return
        try:
            self._conn.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._conn.close()

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _why(e: BaseException) -> str:
    return getattr(e, "strerror", None) or str(e) or type(e).__name__
