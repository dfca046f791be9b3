"""Following a limited stream (levr_log/robot/follow.py through the control loop's Bridge): the
setpoint is the stream's own path, a fixed delay late, within the limits; a dry stream ends in a
controlled stop; states a robot could not stop from in range are refused."""

from __future__ import annotations

import numpy as np
import pytest

from levr_log.embodiment import load_embodiment
from levr_log.embodiment.limits import OutOfLimits
from levr_log.retarget.limiter import TrajectoryLimiter
from levr_log.robot.bridge import Bridge
from levr_log.robot.follow import FOLLOW_DELAY_S, StreamState, check_state

LIM = load_embodiment().arm_limits
DT = 1e-3


def limited_stream(seed: int, n: int = 300, round_to: float | None = None, every: int = 40) -> list[StreamState]:
    """A retargeting limiter's states at 14/15 ms frames, chasing a wandering target with pauses."""
    rng = np.random.default_rng(seed)
    home = np.asarray(load_embodiment().home_arm, float)
    lim = TrajectoryLimiter(LIM.v_max, LIM.a_max, LIM.j_max)
    t, out, goal = 0.0, [], home.copy()
    for k in range(n):
        if k % every == 0:
            goal = np.clip(home + rng.uniform(-0.6, 0.6, home.size), LIM.q_min + 0.3, LIM.q_max - 0.3)
        lim(goal, t)
        p, v, a = lim.state()
        if round_to is not None:  # what a `%.6f` wire would make of it
            p, v, a = (np.round(x / round_to) * round_to for x in (p, v, a))
        out.append(StreamState(t, p, v, a, goal.copy()))
        t += (14 if rng.random() < 0.5 else 15) * 1e-3
    return out


def play(stream: list[StreamState], extra_s: float = 1.5):
    """Each state reaches the bridge in the first tick at or after its time (+1 ms transport)."""
    b = Bridge(LIM, DT)
    b.reset(stream[0].q)
    due = [int(np.ceil(s.t_s / DT - 1e-9)) + 1 for s in stream]
    q, dq, ddq, following = [], [], [], []
    k, i = 0, 0
    while k <= due[-1] + extra_s / DT:
        while i < len(stream) and due[i] <= k:
            b.follow(stream[i])
            i += 1
        b.step()
        q.append(b.q.copy())
        dq.append(b.dq.copy())
        ddq.append(b.ddq.copy())
        following.append(b.following)
        k += 1
    return b, np.array(q), np.array(dq), np.array(ddq), np.array(following)


def within_limits(dq: np.ndarray, ddq: np.ndarray) -> None:
    assert (np.abs(dq) <= LIM.v_max * (1 + 1e-6)).all()
    assert (np.abs(ddq) <= LIM.a_max * (1 + 1e-6)).all()
    jerk = np.abs(np.diff(ddq, axis=0)) / DT
    assert (jerk <= LIM.j_max * (1 + 1e-3)).all(), f"jerk {jerk.max():.2f} beyond {LIM.j_max.max()}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_setpoint_is_the_stream_delayed(seed):
    stream = limited_stream(seed)
    b, q, dq, ddq, _ = play(stream)
    # Where the stream said at t, the setpoint is FOLLOW_DELAY_S later (to the tick it arrived in).
    for s in stream[5::7]:
        start = int(np.ceil(stream[0].t_s / DT - 1e-9)) + 1  # the first state's arrival tick
        k = start + round((s.t_s - stream[0].t_s + FOLLOW_DELAY_S) / DT) - 1
        assert np.abs(q[k] - s.q).max() < np.abs(s.dq).max() * 1.5 * DT + 1e-9
    assert b._follower.stretched == 0 and b._follower.behind_s == 0.0
    within_limits(dq, ddq)
    # The positions alone say the same (a server log holds only them): no step between segments.
    jerk = np.abs(np.diff(q, 3, axis=0)) / DT**3
    assert (jerk <= LIM.j_max * (1 + 1e-4)).all(), f"{(jerk / LIM.j_max).max():.3f} of the jerk limit"


def test_rounded_states_cannot_be_joined_in_time():
    # The control for sending FOLLOW's numbers exact: at 1e-6 the joins stretch and the robot falls behind.
    b, *_ = play(limited_stream(0, round_to=1e-6), extra_s=0.0)
    assert b._follower.stretched > 0


@pytest.mark.parametrize("with_goal", [True, False])
def test_a_dry_stream_goes_on_to_its_goal_or_stops(with_goal):
    stream = limited_stream(1, n=120)
    if not with_goal:
        stream = [StreamState(s.t_s, s.q, s.dq, s.ddq) for s in stream]
    moving = [i for i, s in enumerate(stream) if np.abs(s.dq).max() > 0.3]
    cut = stream[: moving[len(moving) // 2]]  # the sender goes quiet at speed
    b, q, dq, ddq, following = play(cut, extra_s=3.0)
    assert following.any() and not following[-1]
    assert not b.moving and np.abs(b.dq).max() == 0.0  # at rest, holding
    if with_goal:  # where the sender's limiter would have taken it with no new frame
        assert np.abs(b.q - cut[-1].goal).max() < 1e-9
    else:  # braked: past the last state in the direction it moved, never back
        assert np.abs(b.q - cut[-1].q).max() > 0.0
    assert b._follower.dry == 1 and b._follower.delay_s == 2 * FOLLOW_DELAY_S  # more room next time
    within_limits(dq, ddq)  # no jump into the stop: velocity and acceleration continuous
    assert (q >= LIM.q_min).all() and (q <= LIM.q_max).all()


def test_a_late_or_repeated_state_is_dropped():
    stream = limited_stream(2, n=60)
    b = Bridge(LIM, DT)
    b.reset(stream[0].q)
    for s in stream[:30]:
        b.follow(s)
    queued = len(b._follower._queue)
    b.follow(stream[10])
    b.follow(stream[29])
    assert len(b._follower._queue) == queued


def test_a_pause_gives_back_the_delay():
    # A target the limits cannot join in its interval (a jump the sender should not send) stretches
    # the playback; the stream then rests, and the follower is on time again.
    stream = limited_stream(0, n=80)
    last = stream[-1]
    jump = StreamState(last.t_s + 0.015, last.q + 0.05, np.zeros(7), np.zeros(7))
    rest = [StreamState(jump.t_s + 0.015 * (k + 1), jump.q, np.zeros(7), np.zeros(7)) for k in range(200)]
    b, *_ = play(stream + [jump] + rest, extra_s=0.0)
    f = b._follower
    assert f.stretched >= 1
    assert f.behind_s == 0.0


def test_states_the_arm_cannot_stop_from_in_range_are_refused():
    q = np.clip(np.zeros(7), LIM.q_min, LIM.q_max)
    q[0] = LIM.q_max[0] - 0.05
    v = np.zeros(7)
    v[0] = 0.8 * LIM.v_max[0]  # towards the bound, 5 cm short of it: the brake overshoots
    with pytest.raises(OutOfLimits, match="could not stop before"):
        check_state(LIM, StreamState(0.0, q, v, np.zeros(7)), clamp=False)
    # Away from the bound, the same speed is fine.
    ok, names = check_state(LIM, StreamState(0.0, q, -v, np.zeros(7)), clamp=False)
    assert names == () and np.array_equal(ok.dq, -v)


def test_velocity_and_acceleration_beyond_the_limits_are_refused():
    q = (LIM.q_min + LIM.q_max) / 2
    fast = np.zeros(7)
    fast[2] = LIM.v_max[2] * 1.01
    with pytest.raises(OutOfLimits, match="velocity"):
        check_state(LIM, StreamState(0.0, q, fast, np.zeros(7)), clamp=False)
    hard = np.zeros(7)
    hard[4] = -LIM.a_max[4] * 1.01
    with pytest.raises(OutOfLimits, match="acceleration"):
        check_state(LIM, StreamState(0.0, q, np.zeros(7), hard), clamp=False)


def test_clamping_a_state_also_stops_that_joint():
    q = (LIM.q_min + LIM.q_max) / 2
    q[1] = LIM.q_max[1] + 0.1
    v = np.full(7, 0.1)
    out, names = check_state(LIM, StreamState(0.0, q, v, np.zeros(7)), clamp=True)
    assert names == (LIM.names[1],) and out.q[1] == LIM.q_max[1] and out.dq[1] == 0.0 and out.dq[0] == 0.1


def test_a_served_robot_follows_a_stream_over_loopback(sim_server):
    from levr_log.robot import RobotClient
    from tests.fixtures.wait import wait_until

    q0 = sim_server.loop.latest.sample.q.copy()
    goal = q0 + np.array([0.4, -0.3, 0.3, 0.3, -0.4, 0.3, 0.5])
    lim = TrajectoryLimiter(sim_server.loop.arm_limits.v_max, sim_server.loop.arm_limits.a_max,
                            sim_server.loop.arm_limits.j_max)
    with RobotClient(port=sim_server.port) as c:
        assert c.follows
        seen_following = False
        for k in range(140):  # 2 s at 70 Hz: the limiter arrives at rest on the goal
            t = k / 70
            lim(goal, t)
            p, v, a = lim.state()
            assert c.follow(t, p, v, a, goal, np.zeros(12)).line() == "OK"
            seen_following |= sim_server.loop.arm.following
            __import__("time").sleep(1 / 70)
        assert seen_following
        assert wait_until(lambda: np.abs(sim_server.loop.latest.sample.q - goal).max() < 2e-3)
        # A state the arm could not stop from in range is refused, and changes nothing.
        fast = np.zeros(7)
        fast[0] = 1.5
        edge = goal.copy()
        edge[0] = sim_server.loop.arm_limits.q_max[0] - 0.1
        with pytest.raises(Exception, match="could not stop"):
            c.follow(3.0, edge, fast, np.zeros(7), edge, np.zeros(12))


@pytest.mark.parametrize("seed", range(12))
def test_jittered_dropped_and_restarted_streams_stay_within_the_limits(seed):
    # What a network and a busy sender do to the stream: late and early states, lost ones, a
    # sender that pauses long enough for the stream to run dry mid-motion, and a limiter reset
    # (an anchor) that jumps the path. Whatever arrives, the setpoint keeps every limit.
    rng = np.random.default_rng(100 + seed)
    stream = limited_stream(seed, n=260)
    b = Bridge(LIM, DT)
    b.reset(stream[0].q)
    arrive = [int(np.ceil(s.t_s / DT)) + 1 + int(rng.integers(0, 25)) for s in stream]
    gap = int(rng.integers(60, 200))
    for i in range(gap, min(gap + 20, len(arrive))):
        arrive[i] += 80  # a stall: the stream runs dry at speed, then resumes
    jump = int(rng.integers(120, 240))
    reset = TrajectoryLimiter(LIM.v_max, LIM.a_max, LIM.j_max)
    reset(stream[jump].q + rng.uniform(-0.2, 0.2, 7), 0.0)
    stream[jump] = StreamState(stream[jump].t_s, *reset.state())
    keep = rng.random(len(stream)) > 0.1
    order = sorted((a, i) for i, a in enumerate(arrive) if keep[i])
    q, dq, ddq = [], [], []
    k, j = 0, 0
    while k < order[-1][0] + 10_000 and (j < len(order) or b.moving):
        while j < len(order) and order[j][0] <= k:
            b.follow(stream[order[j][1]])
            j += 1
        b.step()
        q.append(b.q.copy())
        dq.append(b.dq.copy())
        ddq.append(b.ddq.copy())
        k += 1
    q, dq, ddq = np.array(q), np.array(dq), np.array(ddq)
    within_limits(dq, ddq)
    # The setpoint's own derivatives agree with what it reports (no jump hidden between ticks).
    assert np.abs(np.diff(q, axis=0) - dq[1:] * DT).max() < LIM.v_max.max() * DT * 0.05
    assert not b.moving  # the stream ended: the arm came to rest


def test_after_a_dry_spell_it_chases_the_positions_then_follows_again_at_the_next_pause():
    stream = limited_stream(3, n=400, every=130)  # moves with pauses between them
    moving = [i for i, s in enumerate(stream) if np.abs(s.dq).max() > 0.3]
    stall = moving[len(moving) // 3]
    arrive = [int(np.ceil(s.t_s / DT)) + 1 + (50 if i >= stall else 0) for i, s in enumerate(stream)]
    b = Bridge(LIM, DT)
    b.reset(stream[0].q)
    modes, dq, ddq = [], [], []
    i, chased_to = 0, None
    for k in range(arrive[-1] + 3000):
        while i < len(stream) and arrive[i] <= k:
            b.follow(stream[i])
            i += 1
        b.step()
        modes.append(b.following)
        dq.append(b.dq.copy())
        ddq.append(b.ddq.copy())
        if not b.following and b.target is not None and i:
            chased_to = b.target
    modes = np.array(modes)
    assert b.chased > 0  # the stalled path was not joined seconds late ...
    # ... meanwhile the bridge headed where the path was going, as the sender's limiter does
    assert any(np.array_equal(chased_to, s.goal) for s in stream)
    resumed = np.flatnonzero(~modes[:-1] & modes[1:])
    assert len(resumed) >= 2  # ... and following started again after the stall
    assert b._follower.behind_s <= 0.1
    within_limits(np.array(dq), np.array(ddq))
