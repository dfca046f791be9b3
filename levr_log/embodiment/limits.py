"""Joint limits of a joint group: position (refuse or clamp) and the velocity, acceleration and
jerk the 1 kHz Ruckig loop keeps."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from ruckig import InputParameter, Result, RuckigError, Synchronization


class OutOfLimits(ValueError):
    """A target outside the position range; `str(e)` names the joint and the bound."""


@dataclass(frozen=True)
class JointLimits:
    names: tuple[str, ...]
    q_min: np.ndarray  # rad (m for prismatic joints)
    q_max: np.ndarray
    v_max: np.ndarray  # rad/s
    a_max: np.ndarray  # rad/s²
    j_max: np.ndarray  # rad/s³

    @property
    def dof(self) -> int:
        return len(self.names)

    def scaled(self, s: float) -> JointLimits:
        return replace(self, v_max=self.v_max * s, a_max=self.a_max * s, j_max=self.j_max * s)

    def check(self, q: np.ndarray, clamp: bool) -> tuple[np.ndarray, tuple[str, ...]]:
        """Targets inside the position range, or OutOfLimits naming the first offender.

        With `clamp`, out-of-range targets are moved to the bound and their joints named instead.
        """
        q = np.asarray(q, dtype=float)
        low, high = q < self.q_min, q > self.q_max
        if not (low.any() or high.any()):
            return q, ()
        if clamp:
            names = tuple(n for n, bad in zip(self.names, low | high, strict=True) if bad)
            return np.clip(q, self.q_min, self.q_max), names
        i = int(np.flatnonzero(low | high)[0])
        op, bound = ("<", self.q_min[i]) if low[i] else (">", self.q_max[i])
        raise OutOfLimits(f"out of limits: {self.names[i]} = {q[i]:.4f} {op} {bound:.4f}")

    def as_dict(self) -> dict:
        return {"names": list(self.names), **{k: getattr(self, k).tolist() for k in ("q_min", "q_max", "v_max", "a_max", "j_max")}}


def plan_within_limits(run: Callable[[], Result], inp: InputParameter) -> Result | None:
    """`run()` — a Ruckig `calculate` or `update` on `inp` — and where Ruckig's time
    synchronisation fails, once more with each joint on its own time-optimal profile: the same
    limits, only that move not synchronised. None if that fails too.

    Ruckig 0.19 raises on some tiny moves (measured: 4e-5 rad with the arm still decelerating,
    "error in step 2 ... for t sync"): the retargeting limiter then lost 23 frames of arm targets in
    a row, and the robot server's control loop died of it.
    """
    try:
        return run()
    except RuckigError:
        inp.synchronization = Synchronization.No
        try:
            return run()
        except RuckigError:
            return None
        finally:
            inp.synchronization = Synchronization.Time
