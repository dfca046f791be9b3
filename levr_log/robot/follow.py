"""Following a stream of timed joint states: the targets a retargeting limiter made (position,
velocity, acceleration at the frame's time, levr_log/retarget/limiter.py), played back a fixed delay
late, each two consecutive states joined by a Ruckig segment as long as the interval between them.

Why not plan to each target at rest, as the reference server does: its robot then trails the stream
by about the braking distance (p95 0.48 rad on collected sessions, docs/export.md). Joining the
stream's own states reproduces its path, so the robot is where the target said about `delay_s`
later. A segment that cannot be as short as its interval (a stream that breaks the limits) takes the
time it needs, and the playback falls behind by that much; the time a stream rests in one place is
given back, so the delay returns to `delay_s` at the next pause. When the stream runs dry the
caller heads for the last state's goal at rest, as the sender's limiter would with no new frame (or,
without a goal, stops the joints within the limits), and the delay doubles; the next state
starts the playback again, joined from wherever the joints are, if that can be done on time — else
the caller heads for the path's goal at rest until the path pauses (`Bridge.follow`). Pure: no
clock, no I/O — the caller says what time it is.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from levr_log.embodiment.limits import JointLimits, OutOfLimits

# How late the stream is played: one tracking interval (~14 ms at 72 Hz) plus room for the network
# and the sender's jitter. The robot is this much behind the targets, every frame. Each time the
# stream runs dry anyway (a sender on a busy host stalls for tens of ms) the delay doubles, up to
# MAX_DELAY_S, so it comes to cover the stalls that host has; lockstep collection is never dry and
# stays at 30 ms.
FOLLOW_DELAY_S = 0.03
MAX_DELAY_S = 0.12
MAX_LATE_S = 0.1  # a (re)start later than this waits for the path to rest (Follower.push)
MAX_QUEUE = 256  # states waiting to be played (seconds of a 72 Hz stream); older ones are dropped


@dataclass(frozen=True)
class StreamState:
    t_s: float  # the sender's clock; only differences matter
    q: np.ndarray  # rad
    dq: np.ndarray  # rad/s
    ddq: np.ndarray  # rad/s²
    goal: np.ndarray | None = None  # rad: where the path comes to rest (the limiter's input)

    @property
    def at_rest(self) -> bool:
        return not (self.dq.any() or self.ddq.any())


def check_state(limits: JointLimits, state: StreamState, clamp: bool) -> tuple[StreamState, tuple[str, ...]]:
    """A state the joints may pass through, or OutOfLimits naming the first offender: its position
    in range (with `clamp` moved to the bound, that joint then at rest), its velocity and
    acceleration within the limits, and a stop from it — what a dry stream ends in — inside the
    position range."""
    q, names = limits.check(state.q, clamp)
    goal = None if state.goal is None else limits.check(state.goal, clamp)[0]
    dq, ddq = state.dq, state.ddq
    if names:
        moved = q != state.q
        dq, ddq = np.where(moved, 0.0, dq), np.where(moved, 0.0, ddq)
    # (ASCII only: the reason goes on the wire.)
    for what, x, cap, unit in (("velocity", dq, limits.v_max, "rad/s"), ("acceleration", ddq, limits.a_max, "rad/s^2")):
        over = np.abs(x) > cap * (1 + 1e-9)
        if over.any():
            i = int(np.flatnonzero(over)[0])
            raise OutOfLimits(f"out of limits: {limits.names[i]} {what} {x[i]:.4f} is beyond {cap[i]:.4f} {unit}")
    lo, hi = _stop_extent(limits, q, dq, ddq)
    out = (lo < limits.q_min - 1e-9) | (hi > limits.q_max + 1e-9)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        reach, bound = (lo[i], limits.q_min[i]) if lo[i] < limits.q_min[i] else (hi[i], limits.q_max[i])
        raise OutOfLimits(f"out of limits: {limits.names[i]} could not stop before {bound:.4f} "
                          f"(it would reach {reach:.4f})")
    return StreamState(state.t_s, q, dq, ddq, goal), names


def _stop_extent(limits: JointLimits, q, dq, ddq) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest position of each joint while it brakes to rest from (q, dq, ddq)."""
    if not (np.any(dq) or np.any(ddq)):
        return q, q
    from ruckig import ControlInterface, Synchronization

    n = len(q)
    inp, traj = InputParameter(n), Trajectory(n)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (limits.v_max.tolist(), limits.a_max.tolist(),
                                                           limits.j_max.tolist())
    inp.control_interface = ControlInterface.Velocity
    inp.synchronization = Synchronization.No
    # From position 0, then shifted: Ruckig 0.19's extrema of a velocity-interface trajectory take
    # in 0 itself, wherever the joint starts.
    inp.current_position, inp.current_velocity, inp.current_acceleration = (
        [0.0] * n, np.asarray(dq, float).tolist(), np.asarray(ddq, float).tolist())
    inp.target_velocity, inp.target_acceleration = [0.0] * n, [0.0] * n
    Ruckig(n).calculate(inp, traj)
    ext = traj.position_extrema
    return q + np.array([e.min for e in ext]), q + np.array([e.max for e in ext])


class Follower:
    """One joint group's playback of a state stream. Times in seconds: `now_s` the caller's (the
    control loop's), `t_s` the stream's."""

    def __init__(self, limits: JointLimits, delay_s: float = FOLLOW_DELAY_S) -> None:
        n = limits.dof
        self.delay_s = delay_s
        self._otg, self._inp = Ruckig(n), InputParameter(n)
        self._inp.max_velocity = limits.v_max.tolist()
        self._inp.max_acceleration = limits.a_max.tolist()
        self._inp.max_jerk = limits.j_max.tolist()
        self._queue: deque[StreamState] = deque(maxlen=MAX_QUEUE)
        self._seg: Trajectory | None = None
        self._seg_start = 0.0  # caller time the current segment began
        self._seg_end_state: StreamState | None = None
        self.behind_s = 0.0  # how much later than `delay_s` the playback runs now
        self.stretched = 0  # segments that took longer than their interval
        self.dry = 0  # times the stream ran dry mid-playback

    @property
    def last_goal(self) -> np.ndarray | None:
        """The goal of the last state played (None: none played, or it had none)."""
        return None if self._seg_end_state is None else self._seg_end_state.goal

    def reset(self) -> None:
        self._queue.clear()
        self._seg = self._seg_end_state = None
        self.behind_s = 0.0

    def push(self, now_s: float, state: StreamState, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> bool:
        """A new state, received at `now_s`; `q, dq, ddq` are the joints' setpoint now (where a
        playback that is not running starts from). False: dropped — not after the last state, or a
        playback that would start more than MAX_LATE_S late."""
        last = self._queue[-1] if self._queue else self._seg_end_state
        if self._seg is not None and last is not None:
            if state.t_s <= last.t_s:
                return False
            self._queue.append(state)
            return True
        # (Re)start: join from the setpoint in at least `delay_s`; the state is due then. A join
        # that would start the playback more than MAX_LATE_S late is not taken: from a moving setpoint
        # off the path (a stop after a dry spell) Ruckig's exact join can take seconds, however small
        # the difference, and the caller chases the positions instead until the path rests.
        seg = self._join(q, dq, ddq, state, self.delay_s)
        if seg is None or seg.duration - self.delay_s > MAX_LATE_S:
            return False
        self._seg, self._seg_start, self._seg_end_state = seg, now_s, state
        self.behind_s = seg.duration - self.delay_s
        self._queue.clear()
        return True

    def sample(self, now_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The setpoint at `now_s`, or None when the stream has run dry (the playback ends)."""
        if self._seg is None:
            return None
        while now_s > self._seg_start + self._seg.duration:
            nxt = self._queue.popleft() if self._queue else None
            if nxt is None:
                self._seg = None  # nothing more to play: the caller stops the joints
                self.dry += 1
                self.delay_s = min(2 * self.delay_s, MAX_DELAY_S)
                return None
            prev = self._seg_end_state
            start = self._seg_start + self._seg.duration
            interval = nxt.t_s - prev.t_s
            if prev.at_rest and nxt.at_rest and np.array_equal(prev.q, nxt.q) and self.behind_s > 0:
                # A pause: it can be shorter without changing the path, and the delay shrinks back.
                give = min(self.behind_s, interval)
                self.behind_s -= give
                interval -= give
            # From where the segment really ended (Ruckig lands within ~1e-9 of its target, and a
            # 1e-9 rad step at 1 kHz reads as half the jerk limit), to the next state.
            seg = self._join(*self._seg.at_time(self._seg.duration), nxt, interval)
            if seg is None:
                self._seg = None
                return None
            if seg.duration > interval + 1e-9:
                self.stretched += 1
                self.behind_s += seg.duration - interval
            self._seg, self._seg_start, self._seg_end_state = seg, start, nxt
        p, v, a = self._seg.at_time(max(0.0, now_s - self._seg_start))
        return np.array(p), np.array(v), np.array(a)

    def _join(self, q, dq, ddq, to: StreamState, duration_s: float) -> Trajectory | None:
        inp = self._inp
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            np.asarray(q, float).tolist(), np.asarray(dq, float).tolist(), np.asarray(ddq, float).tolist())
        inp.target_position, inp.target_velocity, inp.target_acceleration = (
            to.q.tolist(), to.dq.tolist(), to.ddq.tolist())
        inp.minimum_duration = duration_s if duration_s > 0 else None
        traj = Trajectory(len(to.q))
        # No unsynchronised retry (plan_within_limits): joints reaching the state at different times
        # would drift past it until the segment ends, and the next one would start with a jump.
        try:
            ok = self._otg.calculate(inp, traj) in (Result.Working, Result.Finished)
        except RuckigError:
            ok = False
        return traj if ok else None
