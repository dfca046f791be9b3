"""Robot state from the robot I/O server: a `SUBSCRIBE` stream on a connection of its own
(`levr_log.robot.client`), logged as `/robot/arm/joint_state` (with O_T_EE) and
`/robot/hand/joint_state`. A reference server (no extensions) is polled with `GET_STATE` on the one
connection this process holds to it (`RobotClient.shared`: live mode's commands use it too, because
such a server serves one connection at a time).

`log_time` is when the sample reached capture; `publish_time` is when the server's loop took
it, moved onto the host clock by the smallest receive-minus-server-time offset seen so far (a
minimum-delay estimate: exact on one host, the clock offset plus the fastest network delay on two).
"""

from __future__ import annotations

import socket
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from levr_log.errors import UserError
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.robot import protocol as P
from levr_log.robot.client import RobotClient, RobotError
from levr_log.robot.protocol import StreamSample

Emit = Callable[..., bool | None]  # emit(topic, msg, mono_ns, publish_mono_ns=None)
# A reference server is polled with GET_STATE on the one connection levr holds to it, between the
# commands: at most this rate, and at most half the round-trip rate (levr_log/robot/client.py).
_POLL_MAX_HZ = 1000.0
_RETRY_S = 1.0
_HAND_EFFORT_UNIT = {"xhand": "mA", "sim": "Nm"}
_TRICKLE_LINES = 4
_NAP_S = 0.005


@dataclass
class RobotStateConfig:
    address: str  # "host:port" of the robot I/O server
    rate_hz: float = 1000.0  # requested stream rate (at most the server's control rate)
    hand_rate_hz: float = 100.0  # the XHand's own rate; the stream repeats it at the arm's rate
    timeout_s: float = 2.0
    # A sim server's whole scene state (`/sim/state`) at this rate (0: not logged); what `levr
    # render` draws camera frames from. Every tick by default, so every frame is a logged state.
    sim_rate_hz: float = 0.0
    # The joint names of the robot's groups, in the server's order (the embodiment's).
    arm_names: tuple[str, ...] = ()
    hand_names: tuple[str, ...] = ()


def split_address(address: str, default_port: int = 5000) -> tuple[str, int]:
    host, sep, port = address.rpartition(":")
    if not sep:
        return address, default_port
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"robot address {address!r} is not HOST:PORT")
    return host or "127.0.0.1", int(port)


class _Stream:
    """The subscription connection of an extended server: HELLO (+ AUTH), SUBSCRIBE, then
    STREAM lines; `close` unsubscribes and keeps every line sent before the server's OK."""

    def __init__(self, client: RobotClient, rate_hz: float, sim_rate_hz: float = 0.0,
                 stop: threading.Event | None = None) -> None:
        self.hand_dof, self.arm_dof = client.hand_dof, client.arm_dof
        self.stop = stop or threading.Event()  # checked between batches: a batch is never cut
        self.sock = socket.create_connection((client.host, client.port), timeout=client.timeout_s)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.buf = b""
        self.closed = False
        self.bad_lines = 0
        try:
            P.parse_hello(self._request("HELLO levr/capture"))
            if client.info.auth_required and self._request(f"AUTH {client.secret}") != "OK":
                raise RobotError(f"the robot server at {client.address} refused the secret")
            reply = self._request(f"SUBSCRIBE {rate_hz:g}" + (f" {sim_rate_hz:g}" if sim_rate_hz else ""))
            if reply != "OK":
                raise RobotError(f"the robot server at {client.address} refused SUBSCRIBE: {reply}")
        except (OSError, P.ProtocolError) as e:
            self.sock.close()
            raise RobotError(f"cannot open a state stream to {client.address} ({e})") from None
        except BaseException:
            self.sock.close()
            raise
        self.sock.settimeout(0.5)

    def _recv(self) -> None:
        data = self.sock.recv(1 << 16)
        if not data:
            raise RobotError("the robot server closed the state stream")
        self.buf += data

    def _request(self, line: str) -> str:
        self.sock.sendall(line.encode("ascii") + b"\n")
        while b"\n" not in self.buf:
            self._recv()
        head, _, self.buf = self.buf.partition(b"\n")
        return head.decode("ascii", "replace").strip()

    def lines(self) -> list[str]:
        """Every complete line that has arrived (waits up to 0.5 s for one)."""
        if b"\n" not in self.buf:
            try:
                self._recv()
            except TimeoutError:
                return []
        *lines, self.buf = self.buf.split(b"\n")
        return [x.decode("ascii", "replace") for x in lines]

    def __iter__(self) -> Iterator[StreamSample | P.SimSample]:
        while not self.closed and not self.stop.is_set():
            try:
                batch = self.lines()
            except OSError as e:
                if self.closed:
                    return
                raise RobotError(f"the state stream broke ({e})") from None
            yield from self._parse(batch)
            if len(batch) < _TRICKLE_LINES:
                # Caught up with what the kernel holds: nap so the next read takes a batch (one
                # wake-up per 1 kHz line costs more CPU than parsing it); a backlog never naps.
                time.sleep(_NAP_S)

    def _parse(self, lines: list[str]) -> Iterator[StreamSample | P.SimSample]:
        for line in lines:
            try:
                if line.startswith("STREAM"):
                    yield P.parse_stream(line.strip(), self.hand_dof, self.arm_dof)
                elif line.startswith("SIM "):
                    yield P.parse_sim(line.strip())
            except P.ProtocolError:
                self.bad_lines += 1  # one garbled line is not a reason to drop the stream

    def drain(self) -> Iterator[StreamSample | P.SimSample]:
        """UNSUBSCRIBE, then the samples the server sent before its OK."""
        self.sock.sendall(b"UNSUBSCRIBE\n")
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            lines = self.lines()
            done = [x.strip() for x in lines].count("OK") > 0
            if done:
                lines = lines[: [x.strip() for x in lines].index("OK")]
            yield from self._parse(lines)
            if done:
                return

    def close(self) -> None:
        self.closed = True
        self.sock.close()


class RobotStateSource:
    def __init__(self, config: RobotStateConfig, emit: Emit) -> None:
        self.config = config
        self.host, self.port = split_address(config.address)
        self._emit = emit
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.client: RobotClient | None = None
        self._sub = None  # _Stream, or the client's polled Subscription on a reference server
        self._counts: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._last_tick: int | None = None
        self._last_hand_t: int | None = None
        self._offset_ns: int | None = None
        self._host_offset_ns: int | None = None
        self._streamed_before = False
        self.scene_xml: str | None = None  # a sim server's MJCF, when the sim state is logged

    # -- lifecycle ------------------------------------------------------------------------------
    def connect(self) -> RobotStateSource:
        """Say HELLO now, so a wrong address fails before the recording starts; the stream
        itself starts with `start` (a backlog before the reader runs would cost samples)."""
        try:
            self.client = RobotClient.shared(self.host, self.port, timeout_s=self.config.timeout_s)
            if self.config.sim_rate_hz:
                if P.SIM_CAP not in self.client.info.caps:
                    raise UserError(
                        f"sim cameras need a sim robot server, but {self.client.address} runs "
                        f"{self.client.info.backend!r} ({self.client.mode} mode): start `levr serve-robot --backend sim`, "
                        "or record real cameras with --camera NAME=DEVICE")
                self.scene_xml = self.client.sim_scene()
        except RobotError as e:
            if self.client is not None:
                self.client.close()
                self.client = None
            raise UserError(f"cannot read robot state: {e}") from None
        except UserError:
            self.client.close()
            self.client = None
            raise
        return self

    def start(self) -> RobotStateSource:
        if self.client is None:
            self.connect()
        self._thread = threading.Thread(target=self._run, name="robot-state", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._sub is not None and not isinstance(self._sub, _Stream):
            self._sub.close()  # unblocks a polling reader; a stream reader notices within 0.5 s
        if self._thread is not None:
            self._thread.join(timeout=self.config.timeout_s + 3)
            self._thread = None
        self._close()

    def counters(self) -> dict[str, int]:
        with self._lock:
            out = dict(self._counts)
        if self._sub is not None and getattr(self._sub, "polled", False):
            out["robot/poll_rate_hz"] = round(self._sub.achieved_hz)  # what the round trip allowed
        bad = getattr(self._sub, "bad_lines", 0)
        if bad:
            out["robot/bad_lines"] = out.get("robot/bad_lines", 0) + bad
        return out

    def _count(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counts[name] += n

    # -- connection -----------------------------------------------------------------------------
    def _open(self) -> None:
        client = self.client or RobotClient.shared(self.host, self.port, timeout_s=self.config.timeout_s)
        self.client = None
        try:
            extended = "stream" in client.info.caps
            # Every sample the server's loop makes, at most: a LeRobot arm's loop runs at its bus's pace.
            rate = min(self.config.rate_hz, client.info.rate_hz) if extended else min(self.config.rate_hz, _POLL_MAX_HZ)
            sub = _Stream(client, rate, self.config.sim_rate_hz, self._stop) if extended else client.subscribe(rate)
        except BaseException:
            client.close()
            raise
        self.client, self._sub = client, sub
        self._last_tick = None
        mode = (f"stream at {rate:g} Hz" if extended else
                f"GET_STATE polled on the command connection, up to {rate:g} Hz as the round trip allows (reference server)")
        self._event(pb.SessionEvent.CLIENT_CONNECTED, f"{client.address}, backend {client.info.backend}, {mode}")

    def _close(self) -> None:
        if self._sub is not None:
            self._sub.close()
            bad = getattr(self._sub, "bad_lines", 0)
            if bad:
                self._count("robot/bad_lines", bad)
            self._sub = None
        if self.client is not None:
            self.client.close()
            self.client = None

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                if self._sub is None:
                    self._open()
                    if self._streamed_before:
                        self._count("robot/reconnects")
                    self._streamed_before = True
                assert self._sub is not None
                for sample in self._sub:
                    self._dispatch(sample, time.monotonic_ns())
                    if self._stop.is_set() and not isinstance(self._sub, _Stream):
                        break  # a stream ends by itself after its batch, then drains
            except (RobotError, OSError, ValueError) as e:
                if self._stop.is_set():
                    break
                self._count("robot/connection_errors")
                self._event(pb.SessionEvent.CLIENT_DISCONNECTED, f"{self.host}:{self.port}: {e}")
                self._close()
                self._stop.wait(_RETRY_S)
        if isinstance(self._sub, _Stream):
            try:
                for sample in self._sub.drain():
                    self._dispatch(sample, time.monotonic_ns())
            except (OSError, RobotError, ValueError):
                pass
        if self.client is not None:
            self._event(pb.SessionEvent.CLIENT_DISCONNECTED, f"{self.host}:{self.port}: capture stopped")

    # -- samples --------------------------------------------------------------------------------
    def _dispatch(self, s: StreamSample | P.SimSample, recv_mono: int) -> None:
        if isinstance(s, P.SimSample):
            self._publish_sim(s, recv_mono)
        else:
            self._publish(s, recv_mono)

    def _publish_sim(self, s: P.SimSample, recv_mono: int) -> None:
        # The server's host clock onto ours, like the loop clock below (exact on one host).
        offset = recv_mono - s.host_ns
        if self._host_offset_ns is None or offset < self._host_offset_ns:
            self._host_offset_ns = offset
        msg = pb.SimState(tick=s.tick, sim_time_ns=s.sim_ns, device_time_ns=s.t_ns, qpos=s.qpos.tolist())
        self._emit(topics.SIM_STATE, msg, recv_mono, s.host_ns + self._host_offset_ns)
        self._count("robot/sim_samples")

    def _publish(self, s: StreamSample, recv_mono: int) -> None:
        offset = recv_mono - s.t_ns
        if self._offset_ns is None or offset < self._offset_ns:
            self._offset_ns = offset
        acquired = s.t_ns + self._offset_ns
        info = self.client.info if self.client else None
        if self._last_tick is not None and info is not None and info.extended and s.tick > self._last_tick:
            step = max(1, round(info.rate_hz / min(self.config.rate_hz, info.rate_hz)))
            missed = (s.tick - self._last_tick) // step - 1
            if missed > 0:
                self._count("robot/missed_samples", missed)  # the server skipped them: we read too slowly
        self._last_tick = s.tick
        arm = pb.JointState(group="arm", names=self._names("arm", s.q.size), position=s.q.tolist(), velocity=s.dq.tolist(),
                            effort=s.tau.tolist(), effort_unit="Nm",
                            ee_pose=s.T_base_ee.ravel(order="F").tolist(), device_time_ns=s.t_ns, tick=s.tick)
        self._emit(topics.ROBOT_ARM_STATE, arm, recv_mono, acquired)
        self._count("robot/arm_samples")
        if s.hand_q.size == 0:
            return
        period = int(1e9 / self.config.hand_rate_hz)
        if self._last_hand_t is not None and s.t_ns - self._last_hand_t < period - period // 20:
            return
        self._last_hand_t = s.t_ns
        n = s.hand_q.size
        hand = pb.JointState(group="hand", names=self._names("hand", n), position=s.hand_q.tolist(), velocity=s.hand_dq.tolist(),
                             effort=s.hand_effort.tolist(),
                             effort_unit=_HAND_EFFORT_UNIT.get(info.backend if info else "", ""),
                             device_time_ns=s.t_ns, tick=s.tick)
        self._emit(topics.ROBOT_HAND_STATE, hand, recv_mono, acquired)
        self._count("robot/hand_samples")

    def _event(self, kind: int, text: str) -> None:
        self._emit(topics.SESSION_EVENTS, pb.SessionEvent(kind=kind, text=text, source="robot"), time.monotonic_ns())

    def _names(self, group: str, n: int) -> tuple[str, ...]:
        """The embodiment's joint names for a group of `n` values (generic names if they disagree)."""
        names = self.config.arm_names if group == "arm" else self.config.hand_names
        return tuple(names) if len(names) == n else tuple(f"{group}_joint_{i}" for i in range(n))
