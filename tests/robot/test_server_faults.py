"""Server behaviour under faults: each documented promise of docs/robot-protocol.md, observed."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest

from levr_log.errors import UserError
from levr_log.log import SessionReader, topics
from levr_log.models import franka
from levr_log.robot import RobotClient, build_server
from levr_log.robot import protocol as P
from levr_log.robot.server import _Stream
from tests.fixtures.net import free_port
from tests.fixtures.wait import DEADLINE_S, wait_until
from tests.robot.lines import Raw

HOME = np.array(franka.Q_HOME_RAD)


def q_line(q) -> str:
    return " ".join(f"{v:.6f}" for v in q)


def still(server, seconds: float = 0.15) -> bool:
    """True when the arm does not move over `seconds` (no motion was caused)."""
    a = server.loop.latest.sample.q
    time.sleep(seconds)
    return np.abs(server.loop.latest.sample.q - a).max() < 1e-6 and server.loop.arm.target is None


@pytest.mark.parametrize(("line", "reply"), [
    ("SET_POSITION 0 -0.785 0 abc 0 1.571 -0.9", "ERROR not a number: 'abc'"),
    ("SET_POSITION 0 -0.785 0 -2.356 0 1.571", "ERROR wrong count: SET_POSITION takes 7 numbers, got 6"),
    ("SET_POSITION 0 -0.785 0 -2.356 0 1.571 -0.9 0", "ERROR wrong count: SET_POSITION takes 7 numbers, got 8"),
    ("SET_POSITION 0 -0.785 0 nan 0 1.571 -0.9", "ERROR not finite: nan at position 3"),
    ("SET_POSITION 0 -0.785 0 0.1 0 1.571 -0.9", "ERROR out of limits: fer_joint4 = 0.1000 > -0.0698"),
    ("SET_HAND " + " ".join(["0.1"] * 11), "ERROR wrong count: SET_HAND takes 12 numbers, got 11"),
    ("SET_HAND " + " ".join(["0.1"] * 11 + ["3"]), "ERROR out of limits: right_hand_pinky_joint2 = 3.0000 > 1.9200"),
    ("SET_ALL " + " ".join(["0"] * 19), "ERROR out of limits: fer_joint4 = 0.0000 > -0.0698"),
    ("MOVE_TO_START 9 -0.785 0 -2.356 0 1.571 -0.9", "ERROR out of limits: fer_joint1 = 9.0000 > 2.8973"),
    ("FOLLOW 0 " + " ".join(["0"] * 21), "ERROR wrong count: FOLLOW takes 41 numbers, got 22"),
    ("FOLLOW 0 " + q_line(HOME) + " 5 0 0 0 0 0 0 " + q_line(np.zeros(7)) + " " + q_line(HOME) + " " + q_line(np.zeros(12)),
     "ERROR out of limits: fer_joint1 velocity 5.0000 is beyond 1.5000 rad/s"),
    ("FOLLOW 0 " + q_line(HOME) + " " + q_line(np.zeros(14)) + " 0 -0.785 0 0.1 0 1.571 -0.9 " + q_line(np.zeros(12)),
     "ERROR out of limits: fer_joint4 = 0.1000 > -0.0698"),
    ("FOLLOW 0 2.8 -0.785 0 -2.356 0 1.571 -0.9 1.5 0 0 0 0 0 0 " + q_line(np.zeros(7)) + " " + q_line(HOME) + " "
     + q_line(np.zeros(12)),
     # 1.5 rad/s braked at 8 rad/s³ (peak 3.46 rad/s² < 4): 2·sqrt(1.5/8) s at 1.5/2 rad/s on average.
     "ERROR out of limits: fer_joint1 could not stop before 2.8973 (it would reach 3.4495)"),
    ("FOO 1 2", "ERROR Unknown command"),
    ("set_position 0 0 0 0 0 0 0", "ERROR Unknown command"),
])
def test_malformed_and_out_of_limit_lines_are_refused_without_motion(sim_server, line, reply):
    c = Raw(sim_server.port)
    assert c.ask(line) == reply
    assert still(sim_server)
    assert c.ask("GET_STATE").startswith("STATE ")  # the connection stays usable
    c.close()


def test_clamp_moves_to_the_bound_and_says_so():
    server = build_server("sim", port=0, clamp=True, realtime=False).start()
    try:
        c = Raw(server.port)
        q = HOME.copy()
        q[3] = 0.1
        assert c.ask("SET_POSITION " + q_line(q)) == "OK clamped fer_joint4"
        assert wait_until(lambda: server.loop.arm.target is not None, 10)  # taken up at the next tick
        np.testing.assert_allclose(server.loop.arm.target[3], franka.Q_MAX_RAD[3])
    finally:
        server.close()


def test_line_buffering_two_requests_in_one_packet_and_one_split(sim_server):
    c = Raw(sim_server.port)
    c.s.sendall(b"GET_STATE\nLIMITS\nGET_HAND_")
    assert c.read().startswith("STATE ")
    assert c.read().startswith("LIMITS ")
    time.sleep(0.05)
    c.s.sendall(b"STATE\r\n")
    assert c.read().startswith("HAND_STATE ")


def test_too_long_line_is_refused_and_closed(sim_server):
    c = Raw(sim_server.port)
    c.s.sendall(b"SET_POSITION " + b"1" * 10000)
    assert c.read().startswith("ERROR line too long")
    assert c.closed_by_server()


def _stream_after(server, send, events):
    """Samples from before `send(client)` until a hold is in `events` and a sample after it is at
    rest (the sim may run behind real time on a busy machine: wait for what happened, not for a
    number of seconds); stops at the deadline otherwise, and the test's asserts say what is missing."""
    with RobotClient(port=server.port) as c, c.subscribe(1000) as sub:
        it = iter(sub)
        next(it)
        t_cmd = send(c)
        end = time.monotonic() + DEADLINE_S
        samples = []
        for s in it:
            samples.append(s)
            holds = [e for e in events if e.kind == "hold"]
            if holds and s.t_ns > holds[0].t_ns and np.abs(s.dq).max() < 1e-3:
                break
            if time.monotonic() > end:
                break
    return t_cmd, samples


def test_silent_client_is_held_by_the_watchdog_within_half_a_second(sim_server):
    far = HOME + np.array([2.0, 1.0, 2.0, 1.2, 2.0, 1.5, 2.0])
    owner = RobotClient(port=sim_server.port)
    events = []
    sim_server.loop.event_sinks.append(events.append)

    def send(_):
        t = time.monotonic_ns()
        owner.set_arm(far)
        return t  # then silence

    t_cmd, samples = _stream_after(sim_server, send, events)
    holds = [e for e in events if e.kind == "hold"]
    assert [e.text for e in holds] == ["watchdog"]
    # The hold came 0.5 s after the last command, never earlier (+ the loop's period and generous
    # scheduling slack: the loop shares the machine, and the GIL, with this test).
    assert 0.5 <= (holds[0].mono_ns - t_cmd) / 1e9 <= 0.5 + 2.0
    speed = np.array([np.abs(s.dq).max() for s in samples])
    t = np.array([(s.t_ns - t_cmd) / 1e9 for s in samples])
    # It was moving when the watchdog fired (a sim behind real time has moved less in 0.5 s of
    # host time, hence a low bound: at rest it is < 1e-3) ...
    assert speed[t < 0.5].max() > 0.05
    assert speed[-1] < 1e-3  # ... and came to rest
    assert (np.abs(samples[-1].q - far) > 0.3).all()  # far short of the stale target
    owner.close()


def test_disconnect_mid_motion_is_a_controlled_stop(sim_server):
    # Only the disconnect may hold (a sender stalled for 0.5 s on a busy machine would trip the watchdog).
    sim_server.loop.watchdog_s = math.inf
    far = HOME + 1.0 * np.sign(np.array([1, 1, 1, 1, 1, -1, 1.0]))
    far[3] = -1.5
    events = []
    sim_server.loop.event_sinks.append(events.append)

    def send(_):
        owner = RobotClient(port=sim_server.port)
        tick0 = sim_server.loop.tick
        sent = 0
        # At 30 Hz for 0.4 s of simulated time at least (a sim behind real time needs longer), so
        # that it is well under way when the client vanishes.
        while sent < 12 or sim_server.loop.tick - tick0 < 400:
            owner.set_arm(far)
            sent += 1
            time.sleep(1 / 30)
        owner._conn.sock.close()  # vanish mid-motion, no DISCONNECT
        return time.monotonic_ns()

    t_cut, samples = _stream_after(sim_server, send, events)
    holds = [e for e in events if e.kind == "hold"]
    assert [e.text for e in holds] == ["disconnect"]
    assert (holds[0].mono_ns - t_cut) / 1e9 < 0.5  # noticed at once, not by the 0.5 s watchdog
    v = np.array([s.dq for s in samples])
    after = np.array([s.t_ns for s in samples]) >= holds[0].t_ns
    assert np.abs(v[~after]).max() > 0.2  # it was moving
    speed = np.abs(v[after]).max(axis=1)
    ticks = np.array([s.tick for s in samples])[after]  # ticks, not sample indices: a slow reader loses some
    assert speed[-1] < 1e-3  # and came to rest
    # A jerk-limited ramp, not a jump: speed may still rise while the acceleration ramps to zero
    # (at most a_max/j_max = 0.5 s), then falls without rising again, over more than 0.1 s.
    peak = int(np.argmax(speed))
    assert ticks[peak] - ticks[0] < 500
    assert (np.diff(speed[peak:]) < 1e-3).all()
    assert ticks[np.argmax(speed < 1e-3)] - ticks[peak] > 100


def is_target(server, q) -> bool:
    t = server.loop.arm.target
    return t is not None and np.allclose(t, q)


def test_second_client_wins_and_stop_from_anyone_holds(sim_server):
    sim_server.loop.watchdog_s = math.inf  # not about the watchdog: a slow test thread must not trip it
    a = RobotClient(port=sim_server.port)
    b = RobotClient(port=sim_server.port)
    qa, qb = HOME + 0.2, HOME - 0.2
    assert a.set_arm(qa).clamped == ()
    assert b.set_arm(qb).clamped == ()
    # The loop picks targets up at its next tick(s); the most recent target wins.
    assert wait_until(lambda: is_target(sim_server, qb), 10)
    a.set_arm(qa)
    assert wait_until(lambda: is_target(sim_server, qa), 10)
    arm = sim_server.loop.arm
    holds = []  # what the loop did when it held, seen from its own thread (no race with the ramp)
    sim_server.loop.event_sinks.append(lambda e: holds.append((e.text, arm.target, arm.stopping)))
    assert b.stop().clamped == ()  # b did not own the target, and still stops a's motion
    assert wait_until(lambda: holds, 10)
    assert holds == [("stop", None, True)]  # a controlled stop of the moving arm
    assert arm.target is None
    a.close()
    b.close()


def test_non_loopback_bind_without_secret_is_refused():
    with pytest.raises(UserError, match="refusing to listen on 0.0.0.0 without a shared secret"):
        build_server("sim", host="0.0.0.0", port=0)
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "serve-robot", "--host", "0.0.0.0", "--port", "0"],
                       capture_output=True, text=True, timeout=60, env={"PATH": "/usr/bin:/bin"})
    assert r.returncode == 2
    assert r.stderr.strip().startswith("levr: refusing to listen on 0.0.0.0 without a shared secret")
    assert "Traceback" not in r.stderr


def test_secret_is_required_before_any_command():
    server = build_server("sim", host="0.0.0.0", port=0, secret="s3cret").start()
    try:
        c = Raw(server.port)
        info = P.parse_hello(c.ask("HELLO levr/test"))
        assert info.auth_required
        assert c.ask("GET_STATE") == "ERROR auth required"
        assert c.ask("SET_POSITION " + q_line(HOME + 0.1)) == "ERROR auth required"
        assert still(server)
        assert c.ask("AUTH wrong") == "ERROR bad secret"
        assert c.ask("AUTH s3cret") == "OK"
        assert c.ask("GET_STATE").startswith("STATE ")
        c.close()
        bad = Raw(server.port)
        assert [bad.ask("AUTH x") for _ in range(3)] == ["ERROR bad secret"] * 3
        assert bad.closed_by_server()  # three bad secrets end the connection
        with pytest.raises(Exception, match="requires a secret"):
            RobotClient(port=server.port, secret="")
        with RobotClient(port=server.port, secret="s3cret") as ok:
            assert ok.get_state().q.shape == (7,)
    finally:
        server.close()


def test_slow_stream_reader_never_blocks_the_loop(sim_server):
    c = Raw(sim_server.port)
    assert c.ask("SUBSCRIBE 1000") == "OK"
    loop = sim_server.loop

    def streams():  # the server replies OK, then sets the stream up
        return [sink.__self__ for sink in loop.sinks if isinstance(getattr(sink, "__self__", None), _Stream)]

    assert wait_until(streams, 10)
    (stream,) = streams()
    assert wait_until(stream.q.full)  # read nothing: the socket buffers and the 1 s queue fill up ...
    t1 = loop.tick
    # ... and stay full. A loop that blocked on the socket would never tick again; this one goes on
    # (at whatever rate the busy machine allows).
    assert wait_until(lambda: loop.tick - t1 > 1000)
    ticks_seen = [P.parse_stream(c.read(), 12).tick for _ in range(3000)]
    assert max(np.diff(ticks_seen)) > 1  # gaps tell the reader it lost samples
    c.close()


def test_sigterm_stops_under_control_and_finishes_the_log(tmp_path):
    log = tmp_path / "state.mcap"
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "levr_log.cli", "serve-robot", "--port", str(port),
                             "--log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        proc.stdout.readline()
        c = RobotClient(port=port)
        # Streamed at 30 Hz, as teleop does (the watchdog holds a silent client), until it is under way.
        assert wait_until(lambda: np.abs(c.get_state().q - HOME).max() > 0.05, every_s=1 / 30,
                          each=lambda: c.set_arm(HOME + 0.5))
        proc.terminate()  # mid-motion
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    with SessionReader([log]) as r:
        notes = [m.msg.text for m in r.messages([topics.SESSION_EVENTS]) if m.msg.text.startswith("hold")]
        states = [m.msg for m in r.messages([topics.ROBOT_ARM_STATE])]
    # Closing drops the connections (the owner's disconnect holds) and holds for the shutdown, in
    # either order; the loop takes one pending hold per tick, so the later may be the only one.
    assert notes[-1] in ("hold: shutdown", "hold: disconnect")
    assert max(abs(v) for v in states[-1].velocity) < 1e-3  # it came to rest before exiting
    assert np.abs(np.array(states[-1].position) - (HOME + 0.5)).max() > 0.05  # stopped, not finished


def test_second_client_taking_over_is_logged(tmp_path):
    log = tmp_path / "state.mcap"
    server = build_server("sim", port=0, log_path=str(log), realtime=False).start()
    try:
        a, b = RobotClient(port=server.port), RobotClient(port=server.port)
        a.set_arm(HOME + 0.1)
        b.set_arm(HOME - 0.1)
        a.close()
        b.close()
    finally:
        server.close()
    with SessionReader([log]) as r:
        notes = [m.msg.text for m in r.messages([topics.SESSION_EVENTS])]
        cmds = [m.msg for m in r.messages([topics.ROBOT_ARM_COMMAND])]
    assert any(n.startswith("second client: 127.0.0.1:") for n in notes)
    assert [c.reply for c in cmds] == ["OK", "OK"]  # both were accepted, and both are on record


def test_move_to_start_is_slow_and_replies_on_arrival(tmp_path):
    log = tmp_path / "state.mcap"
    server = build_server("sim", port=0, log_path=str(log), realtime=False).start()
    try:
        with RobotClient(port=server.port) as c:
            start = HOME + np.array([0.3, -0.2, 0.2, 0.3, -0.3, 0.2, 0.4])
            assert c.move_to_start(start).clamped == ()
            np.testing.assert_allclose(server.loop.arm.q, start, atol=1e-12)  # the setpoint arrived
            assert np.abs(c.get_state().q - start).max() < 2e-3
    finally:
        server.close()
    assert server.log.dropped == 0  # every tick's setpoint is in the log ...
    with SessionReader([log]) as r:
        msgs = [m.msg for m in r.messages([topics.ROBOT_ARM_SETPOINT])]
    sp = np.array([m.position for m in msgs])
    dt = np.diff([m.tick for m in msgs])[:, None] * 1e-3  # ... and the speed is per tick of simulated time
    v = np.abs(np.diff(sp, axis=0)) / dt
    lim = server.loop.arm_limits
    assert (v.max(axis=0) <= 0.1 * lim.v_max * (1 + 1e-6)).all()  # 10 % of the limits


@pytest.mark.parametrize(("args", "hint"), [
    (["--backend", "franka", "--robot-ip", "127.0.0.1"], "cannot connect to the Franka at 127.0.0.1"),
    (["--backend", "xhand"], "install RobotEra's xhand_controller wheel"),
    (["--backend", "ur5"], "unknown robot backend 'ur5'; choose one of franka, lerobot, sim, xhand"),
])
def test_unusable_backend_is_one_sentence(args, hint):
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "serve-robot", *args, "--port", "0"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert hint in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_franka_backend_without_franky_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "franky", None)  # as if `levr[franka]` was not installed
    with pytest.raises(UserError, match=r"needs franky, which is not installed: pip install 'levr\[franka\]'"):
        build_server("franka", port=0)


def test_a_sim_subscription_carries_the_whole_scene_each_tick(fast_server):
    """SUBSCRIBE <rate> <sim rate>: a SIM line after the STREAM line of the same tick, with the
    scene's qpos, simulated time and the host time; a sim rate from a non-sim backend is refused."""
    import socket

    from levr_log.robot import RobotClient
    from levr_log.robot import protocol as P

    with RobotClient(port=fast_server.port) as c:
        assert P.SIM_CAP in c.info.caps
        nq = c.sim_qpos().size
        scene = c.sim_scene()
    assert "<mujoco" in scene and fast_server.loop.backend.model.nq == nq
    with socket.create_connection(("127.0.0.1", fast_server.port), timeout=5) as s:
        f = s.makefile("rwb")
        f.write(b"SUBSCRIBE 1000 500\n")
        f.flush()
        assert f.readline().strip() == b"OK"
        lines = [f.readline().decode().strip() for _ in range(60)]
    streams = {P.parse_stream(x, 12).tick: P.parse_stream(x, 12) for x in lines if x.startswith("STREAM")}
    sims = [P.parse_sim(x) for x in lines if x.startswith("SIM ")]
    assert len(sims) >= 15 and all(s.tick % 2 == 0 and s.qpos.size == nq for s in sims)
    for s in sims:
        if s.tick in streams:
            assert s.t_ns == streams[s.tick].t_ns and s.sim_ns == s.tick * 1_000_000
            assert np.allclose(s.qpos[:7], streams[s.tick].q, atol=1e-6)
    assert all(b.host_ns >= a.host_ns for a, b in zip(sims, sims[1:], strict=False))
