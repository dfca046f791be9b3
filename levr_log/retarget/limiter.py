"""Joint targets a robot can follow, frame to frame, in the frames' own (log) time — so offline
retargeting gives the same bytes as live: `RateLimiter` (velocity and acceleration, per joint; the
hand's `hand.within_limits`) and `TrajectoryLimiter` (velocity, acceleration and jerk, the joints
synchronised; the arm's `arm.within_limits`).
"""

from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from levr_log.embodiment.limits import plan_within_limits


class RateLimiter:
    """Joint targets whose velocity and acceleration stay within v_max and a_max (per joint), frame
    to frame: the velocity is what it would need to reach the input, clipped to v_max and to a_max·dt
    from the previous frame's velocity, and to what still lets the joint stop at the input without
    exceeding a_max (so it does not overshoot)."""

    def __init__(self, v_max: np.ndarray, a_max: np.ndarray) -> None:
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        self.reset()

    def reset(self) -> None:
        self._q: np.ndarray | None = None
        self._v = None
        self._t = 0.0

    def __call__(self, q_in: np.ndarray, t_s: float) -> np.ndarray:
        if self._q is None or t_s <= self._t:
            if self._q is None:
                self._q, self._v = q_in.copy(), np.zeros_like(q_in)
            self._t = max(t_s, self._t)
            return self._q.copy()
        dt = t_s - self._t
        err = q_in - self._q
        # The fastest approach that can still brake to rest at the input: after this step's v·dt the
        # remaining distance must cover the braking distance v²/2a (solved for v; exact landing
        # when |err| is small, where it tends to |err|/dt).
        a_dt = self.a_max * dt
        v_stop = a_dt * (np.sqrt(1.0 + 2.0 * np.abs(err) / (a_dt * dt)) - 1.0)
        cap = np.minimum(self.v_max, v_stop)
        v = np.clip(np.clip(err / dt, -cap, cap), self._v - a_dt, self._v + a_dt)
        self._q = self._q + v * dt
        self._v = v
        self._t = t_s
        return self._q.copy()


# The stream is planned a little inside the limits so that a follower running at the full limits can
# join two consecutive states in exactly their interval: the time-optimal stream rides its jerk limit,
# and Ruckig, asked to reach a state that only a profile *at* the limit reaches in time, misses that
# boundary profile and returns one a hundred times longer (measured on collected sessions: 1 104 of
# 1 110 joins; none with a 5 % margin).
STREAM_LIMIT_FRACTION = 0.95


class TrajectoryLimiter:
    """Joint targets within the velocity, acceleration and jerk limits (at STREAM_LIMIT_FRACTION of
    them), the joints synchronised: at each frame, Ruckig's time-optimal trajectory from the current
    state to rest at the input, sampled the frame's time later. `state` is where that trajectory is
    then (position, velocity, acceleration): what a server needs to follow the targets instead of
    stopping at each (levr_log/robot/follow.py). Joint by joint rate limits (RateLimiter) let a
    saturated shoulder lag while the wrist goes on, so the tool leaves the operator's path; and a path
    without a jerk limit shakes a grasped cube loose (both measured on `levr collect` seed 1003)."""

    def __init__(self, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray,
                 fraction: float = STREAM_LIMIT_FRACTION) -> None:
        n = len(v_max)
        self._otg, self._inp, self._traj = Ruckig(n), InputParameter(n), Trajectory(n)
        self._inp.max_velocity = (fraction * np.asarray(v_max, float)).tolist()
        self._inp.max_acceleration = (fraction * np.asarray(a_max, float)).tolist()
        self._inp.max_jerk = (fraction * np.asarray(j_max, float)).tolist()
        self._inp.target_velocity = [0.0] * n
        self._inp.target_acceleration = [0.0] * n
        self.reset()

    def reset(self) -> None:
        self._q: np.ndarray | None = None
        self._t = 0.0

    def __call__(self, q_in: np.ndarray, t_s: float) -> np.ndarray:
        if self._q is None or t_s <= self._t:
            if self._q is None:
                self._q = np.array(q_in, float)
                self._inp.current_position = self._q.tolist()
                self._inp.current_velocity = [0.0] * len(self._q)
                self._inp.current_acceleration = [0.0] * len(self._q)
            self._t = max(t_s, self._t)
            return self._q.copy()
        dt = t_s - self._t
        self._t = t_s
        self._inp.target_position = np.asarray(q_in, float).tolist()
        if not self._plan():
            return self._q.copy()  # not seen: both plans failed from a state the last trajectory reached
        p, v, a = self._traj.at_time(min(dt, self._traj.duration))
        self._inp.current_position, self._inp.current_velocity, self._inp.current_acceleration = p, v, a
        self._q = np.array(p)
        return self._q.copy()

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position rad, velocity rad/s, acceleration rad/s²) of the last target."""
        i = self._inp
        return np.array(i.current_position), np.array(i.current_velocity), np.array(i.current_acceleration)

    def _plan(self) -> bool:
        return plan_within_limits(lambda: self._otg.calculate(self._inp, self._traj), self._inp) in (
            Result.Working, Result.Finished)
