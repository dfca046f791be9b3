"""Ruckig bridge: ~30-90 Hz position targets → a 1 kHz setpoint stream within the joint limits.

Two ways to reach a target:
- **Ruckig to rest** (the reference server's): a jerk-limited trajectory that stops at the newest
  target. Safe for any target, but on a stream of targets it keeps planning to stop, so the arm
  trails a teleoperated path by 0.2-0.5 s (measured on the reference's limits).
- **Following a stream**: targets that arrive at a steady rate (each within `STREAM_GAP_S` of the
  last) and that the joints can follow — every segment within the velocity limit and its change of
  velocity within the acceleration limit — are played back as the path they describe: the setpoint
  moves along the segment from the previous target to the new one over the time between their
  arrivals, one segment behind the stream. A levr dataset's actions are such a stream (retargeting
  keeps them within the limits), so the arm does what the action says one frame later. A gap in the
  stream coasts for a moment, then hands over to Ruckig from the current state (velocity included),
  which brakes within the limits; an infeasible target does the same at once.

The trajectory's current state is the previous *setpoint*, not the measured joints (the
reference fed back measured q): the commanded signal must stay continuous with bounded
derivatives — a real FER refuses discontinuous commands — and tracking error fed back would
appear as a jump. The bridge re-syncs to the measured state only when told (`reset`).
"""

from __future__ import annotations

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig

from levr_log.robot.limits import JointLimits

STREAM_GAP_S = 0.1  # targets further apart than this are not a stream (a 10 Hz floor)
_JUMP = 2.0  # a target further than this many times v_max·period from the path is a jump, not a stream
_MIN_PERIOD_S = 0.01  # the shortest period a stream is taken to have, and the setpoint's shortest averaging window
_ENTER = 1.05  # slack on v_max for the segment that starts a stream (arrival times are whole ticks)
_CORNER = 2.0  # a segment's change of velocity may be this many times a_max·period (arrival jitter)


class Bridge:
    """One joint group's trajectory generator. Not thread-safe: the control loop owns it."""

    def __init__(self, limits: JointLimits, dt_s: float) -> None:
        self.limits = limits
        self.dt_s = dt_s
        n = limits.dof
        # A robot without a hand has a 0-joint hand group: no generator, never active.
        self._otg = Ruckig(n, dt_s) if n else None
        self._inp = InputParameter(n) if n else None
        self._out = OutputParameter(n) if n else None
        self._zero = [0.0] * n
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        self._ddq = np.zeros(n)
        self._ddq_stale = False
        self.target: np.ndarray | None = None
        self.stopping = False
        self._active = False
        self._tick = 0  # steps taken: the clock the stream's arrival times are measured on
        self._last: tuple[int, np.ndarray] | None = None  # (tick, target) of the previous target
        self._segments: list[list] = []  # stream mode: [start q, end q, ticks, ticks done] to play back
        self._slope = np.zeros(n)  # stream mode: the current segment's velocity (rad/s)
        self._coast = 0  # ticks the stream may still coast at `_slope` waiting for a late target
        self._period = 0.0  # stream mode: the running mean of the targets' arrival intervals (s)
        self._path = np.zeros(n)  # stream mode: where the targets' path is now (the setpoint trails it)
        self._box = np.zeros((1, n))
        self._box_i = 0
        self.streaming = False
        self._apply(limits)

    def _apply(self, limits: JointLimits) -> None:
        if self._inp is None:
            return
        self._inp.max_velocity = limits.v_max.tolist()
        self._inp.max_acceleration = limits.a_max.tolist()
        self._inp.max_jerk = limits.j_max.tolist()

    def reset(self, q: np.ndarray) -> None:
        """At rest at `q` (the measured position), holding it."""
        self.q = np.array(q, dtype=float)
        self.dq = np.zeros_like(self.q)
        self.ddq = np.zeros_like(self.q)
        self.target, self.stopping, self._active = None, False, False
        self._last, self._segments, self.streaming = None, [], False
        self._apply(self.limits)

    def set_target(self, q_target: np.ndarray, scale: float = 1.0) -> None:
        """Reach `q_target`: as the next piece of a stream it can follow, else at rest within the limits
        scaled by `scale` (a slow move never streams)."""
        if not self.limits.dof:
            return
        q_target = np.asarray(q_target, dtype=float)
        last, self._last = self._last, (self._tick, q_target.copy())
        if scale == 1.0 and last is not None and self._stream(last, q_target):
            return
        self._leave_stream()
        self._to_rest(q_target, scale)

    def _stream(self, last: tuple[int, np.ndarray], q: np.ndarray) -> bool:
        """Queue the segment to `q` if the joints can follow it; False: not (or no longer) a stream.

        A segment lasts the stream's period (a running mean of the arrival intervals), not its own
        interval: arrival times are whole ticks (14 or 15 ms at 70 Hz), and the path's velocity must
        not jitter by 7 % with them."""
        ticks = self._tick - last[0]
        if ticks <= 0 or ticks * self.dt_s > STREAM_GAP_S:
            return False
        interval = ticks * self.dt_s
        if not self.streaming and interval < _MIN_PERIOD_S:
            return False  # two targets in a burst (a live network's jitter) do not start a stream
        if self.streaming:
            self._period = max(_MIN_PERIOD_S, 0.8 * self._period + 0.2 * interval)
            if self._segments:
                start, v0 = self._segments[-1][1], self._segments[-1][4]
            else:  # a late target while coasting: from where the coast got to
                start, v0 = self.q, self._slope
        else:  # a stream may start wherever the targets become followable, at rest or moving
            self._period = interval
            w = max(round(_MIN_PERIOD_S / self.dt_s), round(interval / self.dt_s))
            # The last `w` ticks of the path, averaged into the setpoint; seeded as the line the setpoint
            # moves along now, so that starting a stream keeps its position and velocity.
            self._box = self.q + np.outer(np.arange(w) - (w - 1) / 2, self.dq * self.dt_s)
            self._box_i, self._path = 0, self._box[-1].copy()
            start, v0 = self._path, self.dq
        T = self._period
        v = (q - start) / T
        lim = self.limits
        if np.any(np.abs(v) > lim.v_max * _JUMP):
            return False  # a jump (another IK branch, a re-anchor): Ruckig, to rest, within every limit
        if not self.streaming and (np.any(np.abs(v) > lim.v_max * _ENTER)
                                   or np.any(np.abs(v - v0) > lim.a_max * T * _CORNER)):
            return False  # a stream starts only where the targets are one the joints can follow as they are
        # Otherwise the path heads for the target as fast as the limits let it — within v_max, its
        # velocity change within _CORNER·a_max·T, and no faster than it can still brake to the target
        # (so a path that fell behind catches up without overshooting). A stream within the limits is
        # followed exactly; one a little beyond them (arrival jitter, a corner) is followed as closely
        # as the limits allow.
        a_T = lim.a_max * T
        err = np.abs(q - start)
        v_stop = a_T * (np.sqrt(1.0 + 2.0 * err / (a_T * T)) - 1.0)
        cap = np.minimum(lim.v_max, np.maximum(v_stop, err / T))  # err/T: a final step that lands
        v = np.clip(np.clip(v, -cap, cap), v0 - _CORNER * a_T, v0 + _CORNER * a_T)
        v = np.clip(v, -lim.v_max, lim.v_max)
        self._segments.append([np.array(start, dtype=float), start + v * T, T, 0.0, v])
        self.target = q.copy()
        self.streaming, self._active, self.stopping = True, False, False
        return True

    def _leave_stream(self) -> None:
        """Out of stream mode with the setpoint's velocity kept: Ruckig takes over from that state."""
        if not self.streaming:
            return
        self.streaming, self._segments = False, []
        lim = self.limits
        self._inp.current_position = self.q.tolist()
        self._inp.current_velocity = np.clip(self.dq, -lim.v_max, lim.v_max).tolist()
        # From the stream's velocity but zero acceleration: Ruckig, jerk-limited, cannot end an
        # acceleration of a_max in time to keep a fast joint within v_max (8 rad/s³ takes 0.5 s).
        self._inp.current_acceleration = self._zero
        self.ddq = np.zeros_like(self.q)
        self._active = True  # the input now holds the setpoint's state, as after a Ruckig step

    def _to_rest(self, q_target: np.ndarray, scale: float) -> None:
        self._sync_input()
        self._inp.control_interface = ControlInterface.Position
        self._inp.target_position = np.asarray(q_target, dtype=float).tolist()
        self._inp.target_velocity = self._zero
        self._inp.target_acceleration = self._zero
        self._apply(self.limits if scale == 1.0 else self.limits.scaled(scale))
        self.target = np.array(q_target, dtype=float)
        self.stopping, self._active = False, True

    def stop(self) -> None:
        """Controlled stop: ramp velocity to zero within the limits, then hold where it came to rest."""
        self._last = None
        self._leave_stream()
        if self._otg is None or (not self._active and not self.dq.any()):
            self.target, self.stopping = None, False
            return
        self._sync_input()
        self._inp.control_interface = ControlInterface.Velocity
        self._inp.target_velocity = self._zero
        self._inp.target_acceleration = self._zero
        self._apply(self.limits)
        self.target, self.stopping, self._active = None, True, True

    def _sync_input(self) -> None:
        if self._active:
            return  # pass_to_input already put the last setpoint's full state there
        self._inp.current_position = self.q.tolist()
        self._inp.current_velocity = self.dq.tolist()
        self._inp.current_acceleration = self.ddq.tolist()

    @property
    def moving(self) -> bool:
        return self._active or self.streaming

    @property
    def ddq(self) -> np.ndarray:
        """Acceleration of the setpoint (converted on demand: the loop itself never needs it)."""
        if self._ddq_stale:
            self._ddq = np.array(self._out.new_acceleration)
            self._ddq_stale = False
        return self._ddq

    @ddq.setter
    def ddq(self, value: np.ndarray) -> None:
        self._ddq, self._ddq_stale = value, False

    def step(self) -> None:
        """Advance one period; `q`, `dq`, `ddq` are the new setpoint."""
        self._tick += 1
        if self.streaming:
            self._step_stream()
        else:
            self._step_ruckig()

    def _step_ruckig(self) -> None:
        if not self._active:
            return
        result = self._otg.update(self._inp, self._out)
        if result not in (Result.Working, Result.Finished):
            # Invalid input cannot come from validated targets; hold rather than guess.
            self.dq = np.zeros_like(self.q)
            self.ddq = np.zeros_like(self.q)
            self.target, self.stopping, self._active = None, False, False
            return
        out = self._out
        self.q = np.array(out.new_position)
        self.dq = np.array(out.new_velocity)
        out.pass_to_input(self._inp)  # the input now holds the full state (acceleration included)
        self._ddq_stale = True
        if result == Result.Finished:
            self.dq = np.zeros_like(self.q)
            self.ddq = np.zeros_like(self.q)
            self.stopping, self._active = False, False
            if self.target is not None:
                self.q = self.target.copy()

    def _step_stream(self) -> None:
        """One tick along the path, then the setpoint: the path's mean over the last period. The path's
        velocity changes at the segment joins (by at most ~a_max·period); averaged over one period
        that becomes a ramp within a_max, and the jerk stays below a_max/period — not the reference
        Ruckig's 8 rad/s³, which no stream can follow (the FER's own limit is 7500)."""
        if not self._segments:
            if self._coast <= 0:  # the stream stopped: brake from here, within the limits, to its last target
                target = self.target
                self._leave_stream()
                self._to_rest(target, 1.0)
                self._step_ruckig()
                return
            self._coast -= 1
            self._path = self._path + self._slope * self.dt_s
        else:
            t = self.dt_s  # segments last the period the targets arrive at, so the queue stays short
            while self._segments:
                seg = self._segments[0]
                start, end, T = seg[0], seg[1], seg[2]
                seg[3] += t
                if seg[3] < T:
                    self._slope = seg[4]
                    self._path = start + (end - start) * (seg[3] / T)
                    break
                t = seg[3] - T  # the rest of this tick is spent on the next segment
                self._segments.pop(0)
                self._path, self._slope = end.copy(), seg[4]
                # a target a tick late is normal (arrival times are whole ticks): coast up to half a period
                self._coast = max(5, int(0.5 * T / self.dt_s))
                if t <= 0:
                    break
                if not self._segments:  # the rest of the tick coasts on
                    self._path = self._path + self._slope * t
        self._box[self._box_i] = self._path
        self._box_i = (self._box_i + 1) % len(self._box)
        q = self._box.mean(axis=0)
        dq = (q - self.q) / self.dt_s
        self.ddq = (dq - self.dq) / self.dt_s
        self.q, self.dq = q, dq
