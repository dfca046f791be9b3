"""Hostile input at a real `levr serve-robot` (sim, 1 kHz in real time, logging): mutated requests
and random bytes, 1 MB lines, a byte-at-a-time client, 32 clients at once, connect/disconnect
churn. Every line gets exactly one reply (an ERROR for each the parser and the limits refuse,
counted by reason), the process never prints a traceback, and the arm never moves: no target the
campaign sends is valid, so the log's positions stay where they started. The ≥ 100 000-line runs
and the loop's rate under attack are benchmarks/b10_fuzz.py."""

from __future__ import annotations

import signal
import socket
import threading
import time
from collections import Counter

from tests.capture.helpers import Proc
from tests.fixtures.hostile import LineConn, RobotCampaign, fire_robot, log_figures, robot_lines, robot_oracle
from tests.fixtures.net import free_port

N_LINES = 3000


def test_serve_robot_refuses_hostile_lines_without_moving(tmp_path):
    log = tmp_path / "state.mcap"
    port = free_port()
    proc = Proc("serve-robot", "--port", str(port), "--log", str(log))
    try:
        proc.wait_for("levr serve-robot: backend")
        oracle, q_arm, q_hand = robot_oracle(port)
        lines = list(robot_lines(16, N_LINES, oracle, q_arm, q_hand))
        campaign = RobotCampaign()
        for k in range(3):  # three connections in turn
            fire_robot(port, lines[k * N_LINES // 3:(k + 1) * N_LINES // 3], campaign)

        # 32 clients at once, 40 lines each, beside a client dribbling one request a byte at a time.
        slow = LineConn(port)
        crowd_errors: list[str] = []

        def crowd_member(i: int) -> None:
            try:
                fire_robot(port, lines[i * 40:(i + 1) * 40], campaign, batch=10)
            except Exception as e:  # noqa: BLE001 — collected and asserted below
                crowd_errors.append(repr(e))

        crowd = [threading.Thread(target=crowd_member, args=(i,)) for i in range(32)]
        for t in crowd:
            t.start()
        for b in b"GET_STATE\n":
            slow.send(bytes([b]))
            time.sleep(0.05)
        for t in crowd:
            t.join()
        assert slow.replies(1)[0].startswith("STATE ")  # the slow one was served, after all the others
        slow.close()
        assert not crowd_errors, crowd_errors

        # A 1 MB line: refused once the buffer passes 4096 bytes, and the connection closed.
        big = LineConn(port)
        try:
            big.send(b"SET_POSITION " + b"1" * (1 << 20))
        except OSError:
            pass  # the server hung up mid-send, as it should
        assert big.replies(1)[0].startswith("ERROR line too long")
        big.close()
        for _ in range(200):  # churn
            socket.create_connection(("127.0.0.1", port)).close()
        fire_robot(port, lines[:10], RobotCampaign())  # still serving
        proc.p.send_signal(signal.SIGTERM)
        rc, out, err = proc.finish()
    finally:
        proc.kill()
    assert rc == 0 and err.strip() == "", err
    sent = N_LINES + 32 * 40
    assert campaign.sent == campaign.replies == sent
    assert not campaign.mismatches, campaign.mismatches[:3]
    reasons = Counter(campaign.by_reason)
    assert reasons["Unknown command"] > 0 and reasons["wrong count"] > 0 and len(reasons) >= 5, reasons
    fig = log_figures(log)
    assert fig["commands_accepted"] == 0  # no refused target was ever taken
    assert fig["arm_excursion_rad"] < 1e-6 and fig["hand_excursion"] < 1e-6, fig
    assert fig["disconnects"] >= 3 + 32 + 1 + 1 + 200 + 1
