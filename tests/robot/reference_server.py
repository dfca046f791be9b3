"""A stand-in for the lab's reference C++ Franka server: its replies, byte for byte, per
spec/robot-io-protocol.md — no hand, no HELLO (`ERROR Unknown command`), MOVE_TO_START only
before streaming, targets beyond limits accepted (it only warns), 0.5 s hold.

The arm is a fake that behaves like one: it moves toward the target at the reference's
velocity limits and reports `O_T_EE` column-major from GeoFIK's forward kinematics. Its line
handling is correct (the real one's first-token-per-recv quirk is not copied; its replies are).
Like the real single-threaded server, it serves **one connection at a time**: a second client's
TCP connection is accepted by the kernel (the listen backlog) but gets no reply until the first
one has gone.
"""

from __future__ import annotations

import socket
import threading
import time

import geofikpy
import numpy as np

from levr_log.models import franka

V_MAX = np.array([1.5, 1.5, 1.8, 1.8, 2.0, 2.0, 2.0])


class ReferenceServer:
    def __init__(self, port: int = 0) -> None:
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", port))
        self.sock.listen(4)
        self.port = self.sock.getsockname()[1]
        self.q = np.array(franka.Q_HOME_RAD)
        self.target = self.q.copy()
        self.last_cmd = 0.0
        self.received: list[str] = []
        self.lock = threading.Lock()
        self._t = time.monotonic()
        self._conns: list[socket.socket] = []
        self._closing = False
        self.connections_served = 0
        threading.Thread(target=self._accept, daemon=True).start()

    def _advance(self) -> np.ndarray:
        now = time.monotonic()
        dt, self._t = now - self._t, now
        if now - self.last_cmd > 0.5:
            self.target = self.q.copy()  # watchdog: hold
        step = np.clip(self.target - self.q, -V_MAX * dt, V_MAX * dt)
        self.q = self.q + step
        return step / dt if dt > 0 else np.zeros(7)

    def state_line(self) -> str:
        with self.lock:
            dq = self._advance()
            T = geofikpy.franka_fk(self.q.tolist(), "F")
            vals = np.concatenate([self.q, dq, np.asarray(T).ravel(order="F")])
        return "STATE " + " ".join(f"{v:.6f}" for v in vals)

    def _accept(self) -> None:
        while not self._closing:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self._conns.append(c)
            self._serve(c)  # in this thread: the next connection waits until this one is done
            self.connections_served += 1

    def drop_clients(self) -> None:
        """Close every client connection (a server restart, a cable pulled)."""
        for c in self._conns:
            try:
                c.shutdown(socket.SHUT_RDWR)
                c.close()
            except OSError:
                pass
        self._conns.clear()

    def _serve(self, c: socket.socket) -> None:
        f = c.makefile("rb")
        streaming = False
        try:
            for raw in f:
                line = raw.decode("ascii", "replace").strip()
                with self.lock:
                    self.received.append(line)
                tokens = line.split()
                cmd = tokens[0] if tokens else ""
                if cmd == "GET_STATE":
                    reply = self.state_line()
                elif cmd in ("SET_POSITION", "MOVE_TO_START"):
                    try:
                        p = np.array([float(t) for t in tokens[1:]])
                        ok = p.size == 7 and np.isfinite(p).all()
                    except ValueError:
                        ok = False
                    if not ok:
                        reply = f"ERROR Invalid {cmd} command"
                    elif cmd == "MOVE_TO_START" and streaming:
                        reply = "ERROR MOVE_TO_START is only allowed before streaming"
                    else:
                        with self.lock:
                            self._advance()
                            self.target, self.last_cmd = p, time.monotonic()
                        if cmd == "MOVE_TO_START":
                            with self.lock:
                                self.q = p.copy()
                        else:
                            streaming = True
                        reply = "OK"
                elif cmd == "STOP":
                    with self.lock:
                        self._advance()
                        self.target = self.q.copy()
                    reply = "OK"
                elif cmd == "DISCONNECT":
                    c.sendall(b"OK\n")
                    break
                else:
                    reply = "ERROR Unknown command"
                c.sendall(reply.encode() + b"\n")
        except OSError:
            pass
        finally:
            try:
                c.close()
            except OSError:
                pass

    def close(self) -> None:
        self._closing = True
        self.sock.close()
        self.drop_clients()
