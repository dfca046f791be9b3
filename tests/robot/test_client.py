"""RobotClient against the reference stand-in (reference mode) and levr's sim server (extended)."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import geofikpy
import numpy as np
import pytest

from levr_log.models import franka, xhand
from levr_log.robot import InvalidTarget, RobotClient, RobotError, RobotRefused
from tests.fixtures.net import free_port
from tests.fixtures.wait import wait_until

# -- reference mode ------------------------------------------------------------------------------

def test_reference_server_gives_reference_mode(reference):
    with RobotClient(port=reference.port) as c:
        assert c.mode == "reference" and c.hand_dof == 0
        assert reference.received[0].startswith("HELLO levr/")  # it answered ERROR Unknown command
        s = c.get_state()
        np.testing.assert_allclose(s.q, franka.Q_HOME_RAD, atol=1e-6)
        # O_T_EE arrives column-major and is read back as the real pose.
        np.testing.assert_allclose(s.T_base_ee, geofikpy.franka_fk(s.q.tolist(), "F"), atol=2e-6)


def test_reference_mode_uses_only_reference_commands(reference):
    with RobotClient(port=reference.port) as c:
        target = np.array(franka.Q_HOME_RAD) + 0.05
        assert c.set_all(target, np.zeros(12)).clamped == ()  # hand dropped: the server has none
        # Re-sent at 30 Hz, as teleop does: the stand-in's 0.5 s watchdog holds a silent client.
        assert wait_until(lambda: np.allclose(c.get_state().q, target, atol=1e-4), every_s=1 / 30,
                          each=lambda: c.set_all(target, np.zeros(12)))
        # FOLLOW is levr's: the reference gets the position (it would answer "Unknown command").
        assert not c.follows
        assert c.follow(0.0, target, np.zeros(7), np.zeros(7), target, np.zeros(12)).clamped == ()
        with pytest.raises(RobotError, match="reference mode"):
            c.set_hand(np.zeros(12))
        np.testing.assert_allclose(c.limits().arm_max, franka.Q_MAX_RAD)
        assert c.stop().clamped == ()
    sent = {line.split()[0] for line in reference.received if line}
    assert sent <= {"HELLO", "GET_STATE", "SET_POSITION", "STOP", "DISCONNECT"}


def test_reference_move_to_start_only_before_streaming(reference):
    with RobotClient(port=reference.port) as c:
        start = np.array(franka.Q_HOME_RAD) + 0.1
        c.move_to_start(start)
        np.testing.assert_allclose(c.get_state().q, start, atol=1e-6)
        c.set_arm(start)
        with pytest.raises(RobotRefused, match="only allowed before streaming"):
            c.move_to_start(start)


def test_reference_subscription_polls(reference):
    with RobotClient(port=reference.port) as c, c.subscribe(50) as sub:
        assert sub.polled
        it = iter(sub)
        samples = [next(it) for _ in range(5)]
    assert [s.tick for s in samples] == list(range(5))
    assert all(s.hand_q.size == 0 for s in samples)


@pytest.mark.parametrize("bad", [None, [0.0] * 6, [0.0, 0, 0, float("nan"), 0, 0, 0], [float("inf")] * 7, "abc"])
def test_bad_targets_are_never_sent(reference, bad):
    with RobotClient(port=reference.port) as c:
        before = len(reference.received)
        with pytest.raises(InvalidTarget, match="^not sent: "):
            c.set_arm(bad)
        with pytest.raises(InvalidTarget):
            c.set_all(bad, None)
        assert len(reference.received) == before  # nothing, and certainly no zeros, went out


def test_client_reconnects_after_the_server_dropped_it(reference):
    with RobotClient(port=reference.port) as c:
        c.get_state()
        reference.drop_clients()
        time.sleep(0.05)
        assert c.get_state().q.shape == (7,)
        assert c.reconnects == 1


def test_a_request_interrupted_before_its_reply_does_not_answer_the_next(reference, monkeypatch):
    from levr_log.robot import client as client_mod

    real_read = client_mod._Lines.read

    def interrupted(self, timeout_s):
        monkeypatch.setattr(client_mod._Lines, "read", real_read)
        raise KeyboardInterrupt  # Ctrl-C after GET_STATE went out, before its reply was read

    with RobotClient(port=reference.port) as c:
        monkeypatch.setattr(client_mod._Lines, "read", interrupted)
        with pytest.raises(KeyboardInterrupt):
            c.get_state()
        assert c.stop().clamped == ()  # its own OK, not the stale state line
        assert c.get_state().q.shape == (7,)


def test_unreachable_server_is_one_sentence():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(RobotError, match=f"cannot reach the robot server at 127.0.0.1:{port}"):
        RobotClient(port=port, timeout_s=0.5)


def test_not_a_robot_server_is_refused():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)

    import threading

    def answer():
        c, _ = srv.accept()
        c.recv(100)
        c.sendall(b"HTTP/1.1 400 Bad Request\n")
        c.close()

    threading.Thread(target=answer, daemon=True).start()
    with pytest.raises(RobotError, match="is not a robot server"):
        RobotClient(port=srv.getsockname()[1])
    srv.close()


# -- extended mode ------------------------------------------------------------------------------

def test_sim_server_gives_extended_mode(sim_server):
    with RobotClient(port=sim_server.port) as c:
        assert c.mode == "extended" and c.hand_dof == 12
        assert c.info.backend == "sim" and c.info.rate_hz == 1000.0
        h = c.get_hand_state()
        np.testing.assert_allclose(h.q, xhand.Q_HOME_RAD, atol=2e-3)
        lim = c.limits()
        np.testing.assert_allclose(lim.hand_max, xhand.Q_MAX_RAD)
        qpos = c.sim_qpos()
        assert qpos.size == 26  # 19 robot joints + the cube's free joint


def test_set_all_moves_arm_and_hand(sim_server):
    with RobotClient(port=sim_server.port) as c:
        arm = np.array(franka.Q_HOME_RAD) + 0.05
        hand = np.array(xhand.Q_HOME_RAD)
        hand[6] = 1.0  # close the middle finger
        # Streamed at 30 Hz, as teleop does, until both arrived (a sim behind real time takes longer).
        assert wait_until(lambda: (np.allclose(c.get_state().q, arm, atol=2e-3)
                                   and abs(c.get_hand_state().q[6] - 1.0) < 0.05),
                          every_s=1 / 30, each=lambda: c.set_all(arm, hand))
        np.testing.assert_allclose(c.get_state().q, arm, atol=2e-3)
        assert abs(c.get_hand_state().q[6] - 1.0) < 0.05


def test_subscription_streams_every_tick_at_the_rate(sim_server):
    with RobotClient(port=sim_server.port) as c, c.subscribe(200) as sub:
        assert not sub.polled
        it = iter(sub)
        samples = [next(it) for _ in range(40)]
    ticks = np.diff([s.tick for s in samples])
    assert (ticks % 5 == 0).all() and np.median(ticks) == 5  # 1 kHz decimated to 200 Hz
    assert samples[0].hand_q.size == 12 and samples[0].T_base_ee.shape == (4, 4)
    assert np.median(np.diff([s.t_ns for s in samples])) == 5_000_000


def test_client_against_the_cli_server(tmp_path):
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "levr_log.cli", "serve-robot", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "levr serve-robot: backend sim" in proc.stdout.readline()
        with RobotClient(port=port) as c:
            assert c.mode == "extended"
            q = c.get_state().q
            # Re-sent at 30 Hz, as teleop does: a sim behind real time must not meet the 0.5 s watchdog.
            assert wait_until(lambda: np.allclose(c.get_state().q, q + 0.02, atol=1e-3), every_s=1 / 30,
                              each=lambda: c.set_arm(q + 0.02))
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "controlled stop" in out
