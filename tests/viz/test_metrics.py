"""The report's numbers on sessions whose faults are known by construction."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from levr_log.embodiment import load_embodiment
from levr_log.models import franka
from levr_log.viz.data import load_session
from levr_log.viz.metrics import latencies, limit_proximity, missed_ticks, session_metrics
from tests.viz.conftest import DROPPED, GAP_S, HOLDS


@pytest.fixture(scope="module")
def rich(rich_session: Path):
    d = load_session([rich_session])
    return d, session_metrics(d)


def test_tracking_rate_and_the_dropout(rich) -> None:
    d, m = rich
    s = m.hands["right"]
    assert s.count == sum(1 for i in range(210) if not GAP_S[0] <= i / 70 < GAP_S[1])
    assert s.median_ms == pytest.approx(1000 / 70, abs=0.01)
    assert len(s.dropouts) == 1
    a, b = s.dropouts[0]
    assert (a - d.start_ns) / 1e9 == pytest.approx(GAP_S[0], abs=1 / 70)
    assert (b - a) / 1e9 == pytest.approx(GAP_S[1] - GAP_S[0], abs=2 / 70)


def test_camera_drops_by_interval_and_by_counter(rich) -> None:
    _, m = rich
    for c in m.cameras.values():
        assert c.missing == len(DROPPED)
        assert c.dropped_counter == len(DROPPED)
        assert c.expected == 90


def test_holds_latency_limits_and_verdict(rich) -> None:
    _, m = rich
    arm = next(r for r in m.retarget if r.label == "arm")
    assert arm.holds == {"HOLD_NO_IK_SOLUTION": len(HOLDS)}
    assert arm.branch_switches == 1
    assert arm.metrics["position_error_mm"][0] == pytest.approx(0.07, abs=0.02)
    stages = {lat.stage: lat for lat in m.latency}
    assert stages["arm recv→sent"].percentiles_ms[50] == pytest.approx(0.9)
    assert stages["arm parsed→retargeted"].percentiles_ms[99] == pytest.approx(0.75)
    assert m.state_missing["arm"] == 0
    assert np.all(m.limits["arm"].min_margin_frac > 0)
    statuses = {c.name: c.status for c in m.checks}
    assert statuses["right hand dropouts"] == "bad" and statuses["camera wrist drops"] == "warn"
    assert statuses["outcome"] == "ok" and m.verdict == "discard"


def test_clean_session_is_kept(clean_session: Path) -> None:
    m = session_metrics(load_session([clean_session]))
    assert m.verdict == "keep", [c for c in m.checks if c.status != "ok"]


def test_latency_skips_missing_stamps() -> None:
    s = np.array([[10, 0, 30, 40], [0, 0, 0, 0], [100, 150, 180, 200]], np.int64) * 1_000_000
    lat = {x.stage: x for x in latencies(s)}
    assert lat["recv→parsed"].count == 1 and lat["recv→parsed"].percentiles_ms[50] == 50
    assert lat["recv→sent"].count == 2 and lat["recv→sent"].max_ms == 100
    assert latencies(np.zeros((3, 4), np.int64)) == []


def test_limit_proximity_flags_a_joint_at_its_limit() -> None:
    q = np.tile(franka.Q_HOME_RAD, (100, 1))
    q[:10, 3] = franka.Q_MAX_RAD[3] - 0.01  # joint 4 pressed against its upper limit for 10 %
    lp = limit_proximity(franka.JOINT_NAMES, q, load_embodiment("franka_xhand"))
    span = franka.Q_MAX_RAD[3] - franka.Q_MIN_RAD[3]
    assert lp.min_margin_frac[3] == pytest.approx(0.01 / span)
    assert lp.near_frac[3] == pytest.approx(0.10)
    assert lp.near_frac[0] == 0.0


def test_missed_ticks_count_in_the_streams_own_step() -> None:
    hand = np.arange(0, 10_000, 10)  # 100 Hz samples of a 1 kHz control tick: nothing missing
    assert missed_ticks(hand) == 0
    assert missed_ticks(np.delete(hand, [5, 6, 300])) == 3
    assert missed_ticks(np.delete(np.arange(1000), [10, 11])) == 2
    assert missed_ticks(np.array([7])) == 0


def test_silence_before_the_first_and_after_the_last_frame_is_not_a_dropout(tmp_path: Path) -> None:
    from levr_log.log.pb import levr_pb2 as pb
    from tests.fixtures.sessions import build_session

    # Teleop's shape: the session opens 2 s before the operator's first frame and stops 1 s after
    # the last; a real 1 s dropout in the middle must still count.
    ev = [(2.0, pb.SessionEvent.EPISODE_START, ""), (5.0, pb.SessionEvent.EPISODE_END, "")]
    for events in (ev, []):
        p = build_session(tmp_path / f"s{len(events)}.mcap", seconds=6, arm_state_hz=0, hand_state_hz=0,
                          tracking_gaps=((0.0, 2.0), (3.0, 4.0), (5.0, 6.0)), extra_events=list(events))
        m = session_metrics(load_session([p]))
        (gap,) = m.hands["right"].dropouts
        assert (gap[1] - gap[0]) / 1e9 == pytest.approx(1.0, abs=0.03)
        assert m.tracked_s == pytest.approx(3.0, abs=0.03)


def test_command_vs_state_is_small_when_the_robot_is_where_the_command_said_a_frame_later() -> None:
    from levr_log.viz.metrics import command_vs_state

    t = np.arange(0, 5_000_000_000, 14_000_000)  # 70 Hz commands for 5 s
    q = np.stack([np.sin(t / 1e9), np.cos(t / 1e9)], axis=1)  # 1 rad/s at most
    ts = np.arange(0, 5_000_000_000, 1_000_000)  # 1 kHz state
    on_time = np.stack([np.sin((ts - 30_000_000) / 1e9), np.cos((ts - 30_000_000) / 1e9)], axis=1)
    p95, worst = command_vs_state(t, q, ts, on_time)  # 30 ms behind the path: within a frame
    assert p95 < 0.02 and worst < 0.03
    late = np.stack([np.sin((ts - 500_000_000) / 1e9), np.cos((ts - 500_000_000) / 1e9)], axis=1)
    p95, _ = command_vs_state(t, q, ts, late)  # half a second behind: what a stop at every target did
    assert p95 > 0.3
    assert command_vs_state(t, q, ts + 10_000_000_000, on_time) is None  # no overlap
