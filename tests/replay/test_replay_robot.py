"""Replay to a robot server: levr's sim server, and the reference stand-in (a 'real' robot)."""

from __future__ import annotations

import numpy as np
import pytest

from levr_log.errors import UserError
from levr_log.log import SessionReader, topics
from levr_log.replay import load_actions
from levr_log.replay.robot import replay_robot
from levr_log.robot import RobotClient, build_server
from tests.robot.reference_server import ReferenceServer


@pytest.mark.slow
def test_replay_to_the_sim_server_tracks(quest_session, tmp_path):
    session, derived = quest_session
    server = build_server("sim", port=0).start()
    actions = load_actions(session, derived)
    try:
        with RobotClient(port=server.port) as c:
            r = replay_robot(actions, c, log=tmp_path / "robot_replay.mcap")
    finally:
        server.close()
    assert r.refused == 0 and r.actions == 140
    assert r.tracking.samples > 100  # the state stream was read during playback
    arm_rms, arm_max = r.tracking.group("fer_")
    # Targets leave on the wall clock and the in-process sim shares this busy process: how far it
    # trails them is the machine's speed, so the bounds are generous (it is typically a few hundredths of a radian) ...
    assert arm_rms < 0.3 and arm_max < 0.8
    # ... and what says it tracked is where it went: the whole commanded excursion, ending at the
    # last action (re-sent while it settles).
    with SessionReader([tmp_path / "robot_replay.mcap"]) as log:
        q = np.array([m.msg.position for m in log.messages([topics.ROBOT_ARM_STATE])])
    assert np.abs(q - q[0]).max() >= 0.5 * np.abs(actions.q_arm - q[0]).max()  # (~0.23 rad)
    assert np.abs(q[-1] - actions.q_arm[-1]).max() < 0.05


def test_a_real_robot_needs_a_confirmation(quest_session):
    session, derived = quest_session
    ref = ReferenceServer()
    try:
        with RobotClient(port=ref.port) as c:
            with pytest.raises(UserError, match="refusing to move the reference robot at .* without a confirmation"):
                replay_robot(load_actions(session, derived), c, ask=lambda _: True)
            with pytest.raises(UserError, match="replay cancelled; the robot did not move"):
                _tty(lambda: replay_robot(load_actions(session, derived), c, ask=lambda _: False))
        moved = [line for line in ref.received if line.startswith(("SET_POSITION", "MOVE_TO_START"))]
        assert moved == []
    finally:
        ref.close()


def _tty(fn):
    import sys

    class Tty:
        def isatty(self):
            return True

    saved, sys.stdin = sys.stdin, Tty()
    try:
        return fn()
    finally:
        sys.stdin = saved


@pytest.mark.slow
def test_reference_server_replay_with_yes_moves_the_arm_only(quest_session):
    session, derived = quest_session
    ref = ReferenceServer()
    try:
        with RobotClient(port=ref.port) as c:
            r = replay_robot(load_actions(session, derived), c, yes=True)
        sent = [line.split()[0] for line in ref.received]
        assert sent.count("MOVE_TO_START") == 1 and sent.count("SET_POSITION") >= 140
        assert "SET_ALL" not in sent and "SET_HAND" not in sent
        assert r.notes == ["the server has no hand: only the arm was replayed"]
        assert r.tracking.names[-1] == "fer_joint7"
    finally:
        ref.close()


def test_cli_refuses_a_real_robot_without_a_terminal(quest_session):
    import subprocess
    import sys

    session, derived = quest_session
    ref = ReferenceServer()
    try:
        r = subprocess.run([sys.executable, "-m", "levr_log.cli", "replay", str(session), "--retargeted", str(derived),
                            "--to", "robot", "--port", str(ref.port)], capture_output=True, text=True, timeout=120,
                           stdin=subprocess.DEVNULL)
        assert r.returncode == 2
        assert "refusing to move the reference robot at 127.0.0.1:" in r.stderr
        assert "pass --yes" in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert not [line for line in ref.received if line.startswith(("SET_POSITION", "MOVE_TO_START"))]
    finally:
        ref.close()
