"""Ruckig bridge: ~30-90 Hz position targets → a jerk-limited 1 kHz setpoint stream.

The trajectory's current state is the previous *setpoint*, not the measured joints (the
reference fed back measured q): the commanded signal must stay continuous with bounded
derivatives — a real FER refuses discontinuous commands — and tracking error fed back would
appear as a jump. The bridge re-syncs to the measured state only when told (`reset`).
"""

from __future__ import annotations

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig

from levr_log.robot.follow import Follower, StreamState
from levr_log.robot.limits import JointLimits, plan_within_limits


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
        self._follower = Follower(limits) if n else None
        self.following = False
        self.chased = 0  # FOLLOW states reached at rest because the path could not be joined on time
        self._now_s = 0.0  # this bridge's own clock: periods stepped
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
        self._end_follow()
        self._apply(self.limits)

    def put(self, q: np.ndarray, dq: np.ndarray) -> None:
        """The setpoint itself, for a caller that makes its own path (levr_cube's `path` control):
        nothing is planned until the next target."""
        self.q, self.dq = np.array(q, dtype=float), np.array(dq, dtype=float)
        self.ddq = np.zeros_like(self.q)
        self.target, self.stopping, self._active = None, False, False
        self._end_follow()

    def follow(self, state: StreamState) -> None:
        """Pass through `state` (a stream's timed target, validated) `FOLLOW_DELAY_S` after its
        time, joined to the states before it (levr_log/robot/follow.py)."""
        if self._follower is None:
            return
        if not self.following:
            self._follower.reset()
        if self._follower.push(self._now_s, state, self.q, self.dq, self.ddq):
            self.target, self.stopping, self._active, self.following = None, False, True, True
        elif not self.following:
            # The path cannot be joined on time from here (after a dry spell, mid-motion): head for
            # where it is going at rest — its goal, so this bridge limits as the sender's limiter does
            # (else the state's position, as SET_* does) — until it pauses and can be joined again.
            self.chased += 1
            self.set_target(state.q if state.goal is None else state.goal)

    def _end_follow(self) -> None:
        if self.following:
            self.following, self._active = False, False  # so the next plan starts from the setpoint
            self._follower.reset()

    def set_target(self, q_target: np.ndarray, scale: float = 1.0) -> None:
        """Reach `q_target` at rest, within the limits scaled by `scale`."""
        if not self.limits.dof:
            return
        self._end_follow()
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
        self._end_follow()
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
        return self._active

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
        self._now_s += self.dt_s
        if self.following:
            sp = self._follower.sample(self._now_s)
            if sp is not None:
                self.q, self.dq, self.ddq = sp
                return
            # The stream ran dry: on to where the path was heading, at rest — what the sender's
            # limiter does when no new frame comes — else a controlled stop from where it got to.
            goal = self._follower.last_goal
            if goal is None:
                self.stop()
            else:
                self.set_target(goal)
        if not self._active:
            return
        result = plan_within_limits(lambda: self._otg.update(self._inp, self._out), self._inp)
        if result not in (Result.Working, Result.Finished):
            # Not seen: validated targets, and the unsynchronised plan where the synchronised one
            # fails. Hold rather than guess.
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
