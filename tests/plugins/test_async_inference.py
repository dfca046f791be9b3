"""LeRobot 0.6's async inference (gRPC policy server + robot client) driving levr's sim robot on loopback.

Everything is real: `levr serve-robot --backend sim`, `python -m lerobot.async_inference.policy_server`
and `python -m lerobot.async_inference.robot_client --robot.type=levr` (run as a module so that
LeRobot registers the third-party plugins), with a tiny ACT trained on a levr-exported dataset.

LeRobot's client has no time limit: it runs until Ctrl-C, then its `finally` disconnects the robot
and closes the channel, and the KeyboardInterrupt ends the process (exit by SIGINT, one traceback
that is only the interrupt). That is what "ends cleanly" means for it, and what is checked here,
with the robot server's side: a STOP, then an orderly disconnect. (When the Ctrl-C lands inside a
gRPC call, LeRobot 0.6.1's client can hang after that cleanup; see the comment below.)
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from levr_log.log import SessionReader, topics
from levr_log.log.pb import levr_pb2 as pb

from .conftest import BIN, ENV, Server, free_port, wait_port

pytestmark = pytest.mark.slow

ACTIONS_PER_CHUNK = 10
FPS = 30
_CHUNK = re.compile(r"Action chunk #(\d+) generated")


def _own_group_with_sigint() -> None:
    # A process group of its own (so a stop reaches its children too), and SIGINT restored: a shell
    # that starts pytest in the background leaves SIGINT ignored, and ignored signals are inherited.
    os.setpgrp()
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(args: list[str], log: Path, **env: str) -> subprocess.Popen:
    with open(log, "w") as out:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, env={**ENV, **env}, cwd=log.parent,
                                preexec_fn=_own_group_with_sigint)


def kill_group(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)


def wait_for(predicate, what: str, proc: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"{what}: the process exited with {proc.returncode} first")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s} s")
        time.sleep(0.2)


def exited(proc: subprocess.Popen, timeout_s: float) -> bool:
    try:
        proc.wait(timeout_s)
        return True
    except subprocess.TimeoutExpired:
        return False


def client_file_log(tmp: Path) -> str:
    """The robot client's own DEBUG log (LeRobot writes it to logs/ in the working directory)."""
    return "".join(p.read_text(errors="replace") for p in sorted((tmp / "logs").glob("robot_client_*.log")))


def chunks_generated(log: Path) -> list[int]:
    """The observation timesteps the policy server produced an action chunk for, from its log."""
    return [int(m) for m in _CHUNK.findall(log.read_text(errors="replace"))]


def test_async_inference_drives_the_sim_robot_and_ends_cleanly(tiny_act, tmp_path):
    robot = Server(tmp_path)  # levr serve-robot (sim backend) with --log
    policy_port = free_port()
    server_log, client_log = tmp_path / "policy_server.out", tmp_path / "robot_client.out"
    procs: list[subprocess.Popen] = []
    try:
        policy = start([str(BIN / "python"), "-m", "lerobot.async_inference.policy_server", "--host=127.0.0.1",
                        f"--port={policy_port}", f"--fps={FPS}"], server_log,
                       # one torch thread: two stall for seconds per chunk on a busy 2-core machine
                       OMP_NUM_THREADS="1")
        procs.append(policy)
        wait_port(policy_port, policy, 60)
        client = start([str(BIN / "python"), "-m", "lerobot.async_inference.robot_client", "--robot.type=levr",
                        f"--robot.port={robot.port}", "--robot.state=joints",
                        f"--server_address=127.0.0.1:{policy_port}", "--policy_type=act",
                        f"--pretrained_name_or_path={tiny_act}", "--task=pick the orange cube",
                        f"--actions_per_chunk={ACTIONS_PER_CHUNK}", f"--fps={FPS}"], client_log)
        procs.append(client)
        # A chunk for timestep N means N actions were performed on the robot before that observation
        # (the client stamps observations with its last performed action): wait for three chunks' worth.
        wait_for(lambda: max(chunks_generated(server_log), default=0) >= 3 * ACTIONS_PER_CHUNK,
                 "actions performed", client, 120)
        client.send_signal(signal.SIGINT)
        hung = not exited(client, 60)
        if hung:
            # LeRobot 0.6.1: a Ctrl-C that lands inside one of the client's gRPC calls can leave a gRPC
            # lock held; its receiver thread then never returns and the client's join() (no timeout)
            # waits for ever, after the robot was stopped and disconnected. An operator presses Ctrl-C
            # again; so does this test, once the client's own log says it got that far.
            assert "Client stopped, channel closed" in client_file_log(tmp_path), "hung before disconnecting"
            warnings.warn("LeRobot's robot client hung after Ctrl-C (gRPC lock); a second Ctrl-C ended it",
                          stacklevel=1)
            client.send_signal(signal.SIGINT)
            client.wait(60)
        policy.send_signal(signal.SIGTERM)
        policy.wait(30)
    finally:
        for p in procs:
            kill_group(p)
        robot.stop()

    client_out, server_out = client_log.read_text(), server_log.read_text()
    assert client.returncode == -signal.SIGINT, client_out[-3000:]
    assert "Client stopped, channel closed" in client_file_log(tmp_path), "the client's stop() ran"
    assert hung or re.search(r"^INFO .*Client stopped$", client_out, re.M), "then it ended on its own"
    # Every traceback is the interrupt's; nothing else was raised.
    raised = set(re.findall(r"^([A-Za-z_][\w.]*(?:Error|Exception|Interrupt))\b", client_out, re.M))
    assert client_out.count("Traceback") == 1 + hung and raised == {"KeyboardInterrupt"}, client_out[-3000:]
    assert "Traceback" not in server_out and "ERROR" not in server_out, server_out[-3000:]
    assert "Running inference for observation #0 (must_go: True)" in server_out

    with SessionReader([robot.log]) as r:
        events = [m.msg for m in r.messages([topics.SESSION_EVENTS])]
        commands = list(r.messages([topics.ROBOT_ARM_COMMAND]))
        states = list(r.messages([topics.ROBOT_ARM_STATE]))
    # The first connection is wait_port's probe; then the robot client's (a Ctrl-C that lands mid-request
    # makes it reconnect for its STOP). Its last one ends with STOP and DISCONNECT, not a dropped socket.
    connected = [e.text for e in events if e.kind == pb.SessionEvent.CLIENT_CONNECTED]
    gone = [e.text for e in events if e.kind == pb.SessionEvent.CLIENT_DISCONNECTED]
    assert len(connected) == len(gone) >= 2, [(e.kind, e.text) for e in events]
    assert gone[-1] == f"{connected[-1]}: disconnected", f"the client dropped the connection: {gone[-1]}"
    assert f"STOP from {connected[-1]}" in [e.text for e in events], "the robot was stopped on disconnect"

    assert len(commands) >= 3 * ACTIONS_PER_CHUNK, "the policy's actions reached the robot"
    assert {c.msg.reply for c in commands} == {"OK"} and {c.msg.source for c in commands} == {"received"}
    t_cmd_ns = np.array([c.log_time_ns for c in commands])
    q_cmd_rad = np.array([list(c.msg.position) for c in commands])
    assert np.isfinite(q_cmd_rad).all()
    t_ns = np.array([s.log_time_ns for s in states])
    q_rad = np.array([list(s.msg.position) for s in states])
    assert np.ptp(q_rad, axis=0).max() > 0.02, "the arm moved away from where it started"
    # While commands came, the arm stayed nearer the target in force than its start pose is to it.
    during = (t_ns >= t_cmd_ns[0]) & (t_ns <= t_cmd_ns[-1])
    in_force = q_cmd_rad[np.searchsorted(t_cmd_ns, t_ns[during], side="right") - 1]
    tracking_rad = np.linalg.norm(q_rad[during] - in_force, axis=1).mean()
    from_start_rad = np.linalg.norm(q_rad[0] - in_force, axis=1).mean()
    assert tracking_rad < 0.75 * from_start_rad, (tracking_rad, from_start_rad)
