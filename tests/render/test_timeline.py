"""Sim time ↔ host time: frame instants on ticks, exact maps at the samples, monotone under lag."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from levr_log.render.timeline import NS, SimTimeline, frame_sim_ns, interp_ns

MS = 1_000_000


def _timeline(n: int, lag_per_tick_ns: int = 0, drop: tuple[int, ...] = ()) -> SimTimeline:
    tick = np.arange(n)
    keep = np.setdiff1d(tick, drop)
    sim = tick * MS
    host = 5 * NS + sim + np.cumsum(np.full(n, lag_per_tick_ns))
    return SimTimeline.from_samples(tick[keep], sim[keep], 10 * NS + sim[keep], host[keep], MS)


def test_frames_fall_on_the_first_tick_at_or_after_k_over_fps():
    sim = frame_sim_ns(np.arange(4), 30.0, MS)
    assert sim.tolist() == [0, 34 * MS, 67 * MS, 100 * MS]
    assert (frame_sim_ns(np.arange(50), 25.0, MS) == np.arange(50) * 40 * MS).all()


def test_host_times_follow_a_sim_that_runs_late():
    tl = _timeline(3000, lag_per_tick_ns=250_000)  # the sim runs at 0.8x real time
    sim, host = tl.frames(30.0)
    assert np.all(np.diff(sim) >= 33 * MS) and np.all(np.diff(sim) <= 34 * MS)
    gaps = np.diff(host)
    assert gaps.min() > 40 * MS  # 33.3 ms of sim time took ~41.7 ms of host time
    at = np.searchsorted(tl.sim_ns, sim)
    assert (tl.host_ns[at] == host).all()  # exact: every instant is a logged tick


def test_missing_samples_are_bridged_linearly_and_device_time_maps_the_same_way():
    full, holey = _timeline(200), _timeline(200, drop=tuple(range(30, 40)))
    assert (full.host_of_sim(np.arange(0, 199 * MS, 7 * MS)) == holey.host_of_sim(np.arange(0, 199 * MS, 7 * MS))).all()
    assert holey.max_gap_ns() == 11 * MS
    dev = 10 * NS + np.arange(0, 199 * MS, 3 * MS)
    assert (holey.host_of_device(dev) == 5 * NS + dev - 10 * NS).all()


def test_host_clock_never_runs_backwards():
    tl = SimTimeline.from_samples([0, 1, 2, 3], [0, MS, 2 * MS, 3 * MS], [0, MS, 2 * MS, 3 * MS],
                                  [100, 300, 200, 400], MS)
    assert tl.host_ns.tolist() == [100, 300, 300, 400]


def test_frames_window_in_host_time():
    tl = _timeline(1000)
    sim, host = tl.frames(30.0, host_lo=5 * NS + 200 * MS, host_hi=5 * NS + 500 * MS)
    assert host[0] >= 5 * NS + 200 * MS and host[-1] <= 5 * NS + 500 * MS
    assert sim.tolist() == [200 * MS, 234 * MS, 267 * MS, 300 * MS, 334 * MS, 367 * MS, 400 * MS, 434 * MS, 467 * MS, 500 * MS]


@given(st.lists(st.integers(1, 5 * MS), min_size=2, max_size=50), st.integers(0, 10**12))
def test_interp_is_exact_at_samples_and_monotone(steps, origin):
    xp = origin + np.cumsum(np.asarray(steps, np.int64))
    fp = 7 + 2 * (xp - origin) + np.cumsum(np.asarray(steps[::-1], np.int64))
    assert (interp_ns(xp, xp, fp) == fp).all()
    x = np.linspace(xp[0], xp[-1], 200).astype(np.int64)
    assert np.all(np.diff(interp_ns(x, xp, fp)) >= 0)
