"""The bridge follows a stream of targets it can follow as the path they describe, one segment behind,
and falls back to Ruckig (to rest, within the limits) for anything else: a jump, a gap, a stop."""

from __future__ import annotations

import numpy as np
import pytest

from levr_log.retarget.limiter import RateLimiter
from levr_log.robot.bridge import Bridge
from levr_log.robot.limits import reference_arm_limits

LIM = reference_arm_limits()
DT = 0.001


def _stream(amplitude: float, omega: float, seconds: float = 4.0, rate_hz: float = 70.0):
    """(due tick, target) of a sinusoid kept within the limits, as retargeting sends it: whole-tick
    arrival times, so the intervals alternate 14 and 15 ms at 70 Hz."""
    rl = RateLimiter(LIM.v_max, LIM.a_max)
    out = []
    for i in range(int(seconds * rate_hz)):
        t = i / rate_hz
        phase = np.linspace(0.0, 1.0, 7)
        out.append((int(np.ceil(t / DT)), rl(amplitude * np.sin(omega * t + phase), t)))
    return out


def _run(b: Bridge, targets, extra_ticks: int = 0):
    q, streaming, i = [], [], 0
    last_due = targets[-1][0]
    for k in range(last_due + 1 + extra_ticks):
        while i < len(targets) and targets[i][0] == k:
            b.set_target(targets[i][1])
            i += 1
        b.step()
        q.append(b.q.copy())
        streaming.append(b.streaming)
    return np.array(q), np.array(streaming)


@pytest.mark.parametrize("amplitude,omega", [(0.3, 2.0), (0.2, 4.0), (0.8, 3.0)])
def test_a_feasible_stream_is_followed_one_segment_behind(amplitude, omega):
    targets = _stream(amplitude, omega)
    b = Bridge(LIM, DT)
    b.reset(targets[0][1])
    q, streaming = _run(b, targets)
    assert streaming[targets[1][0]:].all(), "the bridge left stream mode on a stream it can follow"
    v = np.diff(q, axis=0) / DT
    assert np.all(np.abs(v) <= LIM.v_max * 1.05 + 1e-9)
    # Acceleration: the path's velocity changes at each target by up to a_max·period; the setpoint
    # averages the path over one period, so it ramps instead (bounded by 2·a_max with arrival jitter).
    a = np.diff(v, axis=0) / DT
    assert np.all(np.abs(a[targets[1][0]:]) <= 2 * LIM.a_max)
    # Against the latest target, which is what a replay's tracking error measures: a few mrad.
    latest = np.empty_like(q)
    j = 0
    for k in range(len(q)):
        while j + 1 < len(targets) and targets[j + 1][0] <= k:
            j += 1
        latest[k] = targets[j][1]
    err = np.abs(q - latest)[1000:]
    assert np.sqrt((err ** 2).mean()) < 0.03 and err.max() < 0.06


def test_a_jump_in_the_stream_hands_over_to_ruckig_within_the_limits():
    targets = _stream(0.3, 2.0, seconds=2.0)
    due, q_jump = targets[70]
    targets[70] = (due, q_jump + 0.5)  # an elbow swap, say: no arm follows that in 14 ms
    b = Bridge(LIM, DT)
    b.reset(targets[0][1])
    q, streaming = _run(b, targets, extra_ticks=3000)
    assert streaming[due - 1] and not streaming[due]  # the jump goes to Ruckig...
    assert streaming[due + 300:targets[-1][0]].any()  # ... and the stream is taken up again once reached
    v = np.diff(q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    assert np.all(np.abs(v) <= LIM.v_max * 1.05 + 1e-9)
    assert np.all(np.abs(a[due + 1:]) <= 2 * LIM.a_max)
    assert np.abs(q[-1] - targets[-1][1]).max() < 1e-9  # and it arrives, at rest


def test_a_stream_that_stops_brakes_to_its_last_target():
    targets = _stream(0.8, 3.0, seconds=1.2)
    b = Bridge(LIM, DT)
    b.reset(targets[0][1])
    q, streaming = _run(b, targets, extra_ticks=4000)
    last_due = targets[-1][0]
    assert streaming[last_due] and not streaming[-1]
    v = np.diff(q, axis=0) / DT
    assert np.all(np.abs(v) <= LIM.v_max * 1.05 + 1e-9)
    a = np.diff(v, axis=0) / DT
    handover = last_due + int(np.flatnonzero(~streaming[last_due:])[0])
    assert np.all(np.abs(a[handover + 1:]) <= LIM.a_max * 1.001 + 1e-6)  # the brake itself
    assert np.abs(q[-1] - targets[-1][1]).max() < 1e-9 and not b.moving


def test_stop_during_a_stream_ramps_down_and_holds():
    targets = _stream(0.8, 3.0, seconds=1.0)
    b = Bridge(LIM, DT)
    b.reset(targets[0][1])
    _run(b, targets)
    assert b.streaming and np.abs(b.dq).max() > 0.1
    b.stop()
    q = []
    for _ in range(3000):
        b.step()
        q.append(b.q.copy())
    q = np.array(q)
    v = np.diff(q, axis=0) / DT
    assert np.all(np.abs(v) <= LIM.v_max * 1.05 + 1e-9)
    assert not b.moving and np.abs(q[-1] - q[-2]).max() == 0.0  # at rest, holding where it stopped
