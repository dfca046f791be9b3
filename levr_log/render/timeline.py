"""One timeline for a simulated session: simulated time ↔ host time, from the logged sim state.

The sim server steps its scene one control period per tick and paces that against the wall clock;
on a busy machine it falls behind, so instants evenly spaced in simulated time are not evenly
spaced in host time. Every `/sim/state` sample pairs the two clocks (`sim_time_ns`, and the host
time the server stepped it, as the message's publish time), so:

- a camera frame of simulated time t is rendered from the state at t and placed at host(t);
- the export's grid, for a sim session, is those same instants, so images, robot state (placed at
  host(its sim time)) and actions (host time, as they were sent) stay consistent whatever the load.

Frame k of a view at `fps` is the first control tick at or after k/fps of simulated time (so it is
drawn from a logged state, not an interpolated one, when every tick is logged). Pure functions of
integer arrays: the renderer and the export compute the same instants to the nanosecond.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NS = 1_000_000_000


def frame_sim_ns(k: np.ndarray, fps: float, period_ns: int) -> np.ndarray:
    """Simulated time of frame k: the first control tick at or after k/fps."""
    k = np.asarray(k, np.int64)
    nominal = np.round(k * (NS / fps)).astype(np.int64)
    return -((-nominal) // period_ns) * period_ns  # ceil to the tick grid, in integers


def interp_ns(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Piecewise-linear map of int64 times `x` through the sorted pairs (xp, fp), in integers
    (exact at the pairs, floor between them, clamped to the end segments' extension)."""
    x = np.asarray(x, np.int64)
    if xp.size == 1:
        return fp[0] + (x - xp[0])
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    x0, x1, f0, f1 = xp[i], xp[i + 1], fp[i], fp[i + 1]
    span = np.maximum(x1 - x0, 1)
    return f0 + ((f1 - f0) * (x - x0)) // span


@dataclass(frozen=True)
class SimTimeline:
    """The logged sim-state samples' clocks (int64 arrays, sorted, strictly increasing sim time)."""

    tick: np.ndarray
    sim_ns: np.ndarray  # simulated time since the scene's reset
    device_ns: np.ndarray  # the server loop's clock (what `JointState.device_time_ns` carries)
    host_ns: np.ndarray  # the session's log-time clock: when the server stepped this tick
    period_ns: int

    @classmethod
    def from_samples(cls, tick, sim_ns, device_ns, host_ns, period_ns: int) -> SimTimeline:
        tick, sim_ns, device_ns, host_ns = (np.asarray(a, np.int64) for a in (tick, sim_ns, device_ns, host_ns))
        order = np.argsort(sim_ns, kind="stable")
        tick, sim_ns, device_ns, host_ns = tick[order], sim_ns[order], device_ns[order], host_ns[order]
        keep = np.ones(sim_ns.size, bool)
        keep[1:] = np.diff(sim_ns) > 0  # a repeated sample (e.g. a re-sent tick) adds nothing
        tick, sim_ns, device_ns, host_ns = tick[keep], sim_ns[keep], device_ns[keep], host_ns[keep]
        # The host clock of a sample never runs backwards against the sim's: a late-stamped sample
        # is held at its predecessor's host time rather than folding the map.
        host_ns = np.maximum.accumulate(host_ns)
        return cls(tick, sim_ns, device_ns, host_ns, int(period_ns))

    def __len__(self) -> int:
        return int(self.sim_ns.size)

    def host_of_sim(self, sim_ns: np.ndarray) -> np.ndarray:
        return interp_ns(sim_ns, self.sim_ns, self.host_ns)

    def sim_of_host(self, host_ns: np.ndarray) -> np.ndarray:
        """Simulated time of host instants (for judging a sim session's streams on its own clock)."""
        return interp_ns(np.asarray(host_ns, np.int64), self.host_ns, self.sim_ns)

    def host_of_device(self, device_ns: np.ndarray) -> np.ndarray:
        return interp_ns(device_ns, self.device_ns, self.host_ns)

    def frames(self, fps: float, host_lo: int | None = None, host_hi: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(sim_ns, host_ns) of every frame at `fps` inside the logged span (and inside
        [host_lo, host_hi] when given)."""
        if not len(self):
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        step = NS / fps
        k0 = int(np.floor(self.sim_ns[0] / step)) - 1
        k1 = int(np.ceil(self.sim_ns[-1] / step)) + 1
        sim = frame_sim_ns(np.arange(max(k0, 0), k1 + 1), fps, self.period_ns)
        sim = sim[(sim >= self.sim_ns[0]) & (sim <= self.sim_ns[-1])]
        host = self.host_of_sim(sim)
        keep = np.ones(sim.size, bool)
        if host_lo is not None:
            keep &= host >= host_lo
        if host_hi is not None:
            keep &= host <= host_hi
        keep[1:] &= np.diff(sim) > 0  # two nominal instants on one tick (fps above the tick rate)
        return sim[keep], host[keep]

    def max_gap_ns(self) -> int:
        """The longest stretch of simulated time without a logged sample."""
        return int(np.diff(self.sim_ns).max(initial=0))
