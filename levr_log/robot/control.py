"""The 1 kHz control loop: targets in, Ruckig setpoints to the backend, samples out.

Connection threads only post targets (a few assignments under a lock) and read the latest
sample; the loop thread owns the bridges and the backend, and never touches a socket — samples
go to sinks that must not block (subscriber queues drop, the logger queues).

Holding means a controlled stop: velocity ramps to zero within the limits, then the position
where the joints came to rest is held. Triggers: STOP, the target owner's silence (watchdog),
the owner's disconnect, shutdown.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from levr_log.robot.backends.base import Backend, Reading
from levr_log.robot.bridge import Bridge
from levr_log.robot.follow import StreamState
from levr_log.robot.limits import MOVE_TO_START_SCALE, JointLimits
from levr_log.robot.protocol import SimSample, StreamSample

WATCHDOG_S = 0.5
# A device-smoothed MOVE_TO_START is done when the device's motion has ended this close to the
# target (its velocities are not used: a simulated FR3 reports noisy ones at rest).
MOVE_DONE_RAD = 2e-3
MOVE_SETTLE_S = 0.3
_RESYNC_BEHIND_NS = 100_000_000  # further behind than this, real time is re-anchored, not chased


@dataclass(slots=True)
class Tick:
    """What the loop publishes each period: the measured sample and the setpoints it commanded
    (treat as read-only; not frozen because one is built every millisecond)."""

    sample: StreamSample
    q_sp: np.ndarray
    dq_sp: np.ndarray
    hand_q_sp: np.ndarray
    hand_dq_sp: np.ndarray
    sim: SimSample | None = None  # the whole scene, for simulated backends


@dataclass(frozen=True)
class LoopEvent:
    t_ns: int  # the loop's clock, like the samples'
    kind: str  # "hold", "move_to_start", "move_done"
    text: str
    mono_ns: int  # host monotonic clock (the watchdog's)


class _Move:
    """A MOVE_TO_START in progress: the requesting thread waits on `done`; `ok` says how it ended,
    `reason` why it failed."""

    def __init__(self) -> None:
        self.done = threading.Event()
        self.ok = False
        self.reason = "move interrupted: another command or a hold came first"


class ControlLoop:
    def __init__(
        self,
        backend: Backend,
        arm_limits: JointLimits,
        hand_limits: JointLimits,
        *,
        realtime: bool = True,
        watchdog_s: float = WATCHDOG_S,
    ) -> None:
        self.backend = backend
        self.arm_limits = arm_limits
        self.hand_limits = hand_limits
        self.realtime = realtime
        self.watchdog_s = watchdog_s
        self.period_s = 1.0 / backend.rate_hz
        self.arm = Bridge(arm_limits, self.period_s)
        self.hand = Bridge(hand_limits, self.period_s)
        self.tick = 0
        self.overruns = 0
        self.sinks: list[Callable[[Tick], None]] = []
        self.event_sinks: list[Callable[[LoopEvent], None]] = []
        self._lock = threading.Lock()
        self._pending_arm: np.ndarray | None = None
        self._pending_follow: list[StreamState] = []  # every state counts, in order: not newest-wins
        self._pending_hand: np.ndarray | None = None
        self._pending_hold: str | None = None
        self._pending_move: tuple[np.ndarray, _Move] | None = None
        self._move: tuple[np.ndarray, _Move] | None = None
        self._near_ticks = 0  # ticks a device-smoothed move has rested at its target
        self._owner: int | None = None
        self._last_cmd_mono = 0.0
        self._latest: Tick | None = None
        self._qpos: np.ndarray | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._reading: Reading | None = None

    # -- lifecycle ----------------------------------------------------------------------------
    def begin(self) -> Tick:
        """Connect the backend and hold its measured pose; then call `step_once` (or `start`)."""
        self._reading = self.backend.start()
        if self.backend.smooths_arm:
            self.backend.apply_limits(self.arm_limits)
        self.arm.reset(self._reading.q)
        self.hand.reset(self._reading.hand_q)
        return self._publish(self._reading)

    def start(self) -> None:
        """`begin`, then run the loop on its own thread."""
        self.begin()
        self._thread = threading.Thread(target=self._run, name="levr-control", daemon=True)
        self._thread.start()

    def shutdown(self, timeout_s: float = 10.0) -> None:
        """Controlled stop, wait until at rest (bounded), then stop the loop and the backend."""
        if self._thread is None:
            return
        self.hold("shutdown")
        deadline = time.monotonic() + timeout_s
        time.sleep(3 * self.period_s)
        while time.monotonic() < deadline and self._thread.is_alive() and not self.at_rest():
            time.sleep(0.005)
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._thread = None
        self.backend.close()

    # -- requests (any thread) ----------------------------------------------------------------
    def submit(self, owner: int, arm: np.ndarray | None = None, hand: np.ndarray | None = None) -> None:
        """New targets from connection `owner` (already validated); the most recent one wins."""
        with self._lock:
            if arm is not None:
                self._pending_arm = np.array(arm, dtype=float)
                self._pending_follow = []
            if hand is not None:
                self._pending_hand = np.array(hand, dtype=float)
            self._owner = owner
            self._last_cmd_mono = time.monotonic()

    def follow(self, owner: int, state: StreamState, hand: np.ndarray | None = None) -> None:
        """A timed arm state from connection `owner` (validated) to pass through, and a hand target."""
        with self._lock:
            self._pending_follow.append(state)
            self._pending_arm = None
            if hand is not None:
                self._pending_hand = np.array(hand, dtype=float)
            self._owner = owner
            self._last_cmd_mono = time.monotonic()

    def move_to_start(self, owner: int, q: np.ndarray) -> _Move:
        move = _Move()
        with self._lock:
            self._pending_move = (np.array(q, dtype=float), move)
            self._pending_arm = None
            self._pending_follow = []
            self._owner = owner
            self._last_cmd_mono = time.monotonic()
        return move

    def hold(self, reason: str) -> None:
        with self._lock:
            self._pending_hold = reason
            self._pending_arm = self._pending_hand = None
            self._pending_follow = []
            self._owner = None

    def owner_gone(self, owner: int) -> None:
        """Connection `owner` closed: a controlled stop if it owned the current target."""
        with self._lock:
            mine = self._owner == owner
        if mine:
            self.hold("disconnect")

    @property
    def owner(self) -> int | None:
        """The connection whose target is being followed (None: holding)."""
        return self._owner

    @property
    def latest(self) -> Tick:
        tick = self._latest
        assert tick is not None, "the control loop has not started"
        return tick

    def sim_qpos(self) -> np.ndarray | None:
        q = self._qpos
        return None if q is None else q.copy()

    def at_rest(self, speed_rad_s: float = 1e-3) -> bool:
        """Setpoints finished and the measured joints (servos included) settled."""
        s = self.latest.sample
        return not (self.arm.moving or self.hand.moving) and float(np.abs(s.dq).max(initial=0.0)) < speed_rad_s

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- the loop -----------------------------------------------------------------------------
    def _run(self) -> None:
        period_ns = round(self.period_s * 1e9)
        next_ns = time.monotonic_ns()
        pace = self.realtime and self.backend.simulated
        try:
            while not self._stop.is_set():
                self.step_once()
                if pace:
                    next_ns += period_ns
                    delay = next_ns - time.monotonic_ns()
                    if delay > 0:
                        time.sleep(delay / 1e9)
                    elif delay < -_RESYNC_BEHIND_NS:
                        self.overruns += 1
                        next_ns = time.monotonic_ns()
        except Exception as e:  # noqa: BLE001 — a dead loop must say why, and hold the robot
            self._emit("hold", f"control loop failed: {type(e).__name__}: {e}")
            raise

    def step_once(self) -> Tick:
        """One period: take requests, watchdog, Ruckig, command, step, publish."""
        with self._lock:
            arm, hand = self._pending_arm, self._pending_hand
            hold, move, follow = self._pending_hold, self._pending_move, self._pending_follow
            self._pending_arm = self._pending_hand = self._pending_hold = self._pending_move = None
            if follow:
                self._pending_follow = []
            silent = (self._owner is not None and self._move is None and move is None
                      and self.watchdog_s != math.inf
                      and time.monotonic() - self._last_cmd_mono > self.watchdog_s)
            if silent:
                self._owner = None
        if silent:
            hold = "watchdog"
        if hold is not None:
            self._end_move(False)
            self._stop_all(hold)
        if move is not None:
            self._end_move(False)
            self._move = move
            self._near_ticks = 0
            self._arm_target(move[0], slow=True)
            self._emit("move_to_start", "")
        if arm is not None:
            self._end_move(False)
            self._arm_target(arm)
        if follow:
            self._end_move(False)
            if self.backend.smooths_arm:  # the device plans its own path: it gets positions
                self._arm_target(follow[-1].q)
            else:
                for state in follow:
                    self.arm.follow(state)
        if hand is not None:
            self.hand.set_target(hand)
        self.arm.step()
        self.hand.step()
        if self._move is not None:
            self._check_move(self._move[0])
        self.backend.command(self.arm.q, self.arm.dq, self.hand.q, self.hand.dq)
        reading = self.backend.step()
        self.tick += 1
        return self._publish(reading)

    def _arm_target(self, q: np.ndarray, slow: bool = False) -> None:
        if self.backend.smooths_arm:
            self.backend.set_arm_target(q, slow)
            self.arm.target = q
        else:
            self.arm.set_target(q, MOVE_TO_START_SCALE if slow else 1.0)

    def _check_move(self, target: np.ndarray) -> None:
        """End a MOVE_TO_START that arrived (or that the device aborted)."""
        if not self.backend.smooths_arm:
            if not self.arm.moving:
                self._end_move(True)
                self._emit("move_done", "")
            return
        running, err = self.backend.motion_status()
        if err:
            # The device gave up (a reflex, a lost connection): the waiting client hears why, now.
            self._end_move(False, f"the robot aborted the move: {err}")
            self._emit("hold", f"the robot aborted the move: {err}")
            return
        near = self._reading is not None and np.abs(self._reading.q - target).max() <= MOVE_DONE_RAD
        self._near_ticks = self._near_ticks + 1 if near else 0
        # Arrived: the device's motion ended there, or the joints have rested there a while (a
        # device may keep "moving" towards a target its servo error never quite lets it reach).
        if near and (not running or self._near_ticks * self.period_s >= MOVE_SETTLE_S):
            self._end_move(True)
            self._emit("move_done", "")

    def _stop_all(self, reason: str) -> None:
        if self.backend.smooths_arm:
            self.backend.set_arm_target(None)
        self.arm.stop()
        self.hand.stop()
        self._emit("hold", reason)

    def _end_move(self, ok: bool, reason: str = "") -> None:
        if self._move is not None:
            self._move[1].ok = ok
            if reason:
                self._move[1].reason = reason
            self._move[1].done.set()
            self._move = None

    def _emit(self, kind: str, text: str) -> None:
        r = self._reading
        now = time.monotonic_ns()
        event = LoopEvent(r.t_ns if r else now, kind, text, now)
        for sink in self.event_sinks:
            sink(event)

    def _publish(self, r: Reading) -> Tick:
        self._reading = r
        sample = StreamSample(self.tick, r.t_ns, r.q, r.dq, r.tau, r.T_base_ee, r.hand_q, r.hand_dq, r.hand_effort)
        sim = None
        if self.backend.simulated:
            self._qpos = self.backend.sim_qpos()
            sim = SimSample(self.tick, self.backend.sim_time_ns(), r.t_ns, time.monotonic_ns(), self._qpos)
        tick = Tick(sample, self.arm.q, self.arm.dq, self.hand.q, self.hand.dq, sim)
        self._latest = tick
        for sink in self.sinks:
            sink(tick)
        return tick
