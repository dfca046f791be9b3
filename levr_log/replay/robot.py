"""Replay to a robot server through RobotClient, in real time (scaled by `speed`).

Safety: the actions are checked against the server's limits before anything moves, a real robot
(any backend but `sim`, and every reference server) needs a confirmation, the first pose is
reached with the server's slow MOVE_TO_START, and a refused target is counted, never skipped
silently. Measured state comes from the server's stream (polled on a reference server).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from levr_log.errors import UserError
from levr_log.replay.actions import Actions
from levr_log.replay.mujoco import SETTLE_S
from levr_log.replay.recording import ReplayLog
from levr_log.replay.result import ReplayResult
from levr_log.replay.tracking import TrackingAccumulator
from levr_log.robot.client import RobotClient, RobotRefused

RESEND_HZ = 30.0  # while settling, the last target is repeated so the watchdog does not cut in
HAND_START_TIMEOUT_S = 3.0
HAND_START_TOL_RAD = 0.05


def is_real(client: RobotClient) -> bool:
    return client.info.backend != "sim"


def confirm_real_robot(client: RobotClient, actions: Actions, yes: bool, ask: Callable[[str], bool] | None) -> None:
    if not is_real(client) or yes:
        return
    what = f"the {client.info.backend} robot at {client.address}"
    if ask is None or not sys.stdin.isatty():
        raise UserError(f"refusing to move {what} without a confirmation: run in a terminal, or pass --yes")
    if not ask(f"Move {what} to the first pose and replay {len(actions)} actions ({actions.duration_s:.1f} s)?"):
        raise UserError("replay cancelled; the robot did not move")


def _check_limits(client: RobotClient, actions: Actions) -> None:
    lim = client.limits()
    for name, q, lo, hi in (("arm", actions.q_arm, lim.arm_min, lim.arm_max),
                            ("hand", actions.q_hand, lim.hand_min, lim.hand_max)):
        if not lo.size or (name == "hand" and not client.hand_dof):
            continue
        bad = np.flatnonzero((q.min(axis=0) < lo - 1e-9) | (q.max(axis=0) > hi + 1e-9))
        if bad.size:
            raise UserError(f"{actions.source}: the {name} actions leave the server's limits at joint "
                            f"{bad[0]}; nothing was sent")


def replay_robot(
    actions: Actions,
    client: RobotClient,
    *,
    speed: float = 1.0,
    yes: bool = False,
    ask: Callable[[str], bool] | None = None,
    log: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ReplayResult:
    if speed <= 0 or not math.isfinite(speed):
        raise UserError(f"--speed must be above 0, got {speed:g}")
    confirm_real_robot(client, actions, yes, ask)
    _check_limits(client, actions)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with_hand = client.hand_dof > 0
    samples: list[tuple] = []  # (local receive ns, measured arm+hand, the sample)
    sub = client.subscribe(1000.0 if "stream" in client.info.caps else 100.0)
    stop = threading.Event()

    def collect() -> None:
        try:
            for s in sub:
                samples.append((time.monotonic_ns(), np.concatenate([s.q, s.hand_q]), s))
                if stop.is_set():
                    return
        except Exception:  # noqa: BLE001 — the stream ends when we close it
            return

    reader = threading.Thread(target=collect, name="levr-replay-state", daemon=True)
    reader.start()
    t_move = time.monotonic()
    client.move_to_start(actions.q_arm[0])
    if with_hand:  # the hand reaches its first pose too (re-sent: the watchdog holds silent targets)
        end = time.monotonic() + HAND_START_TIMEOUT_S
        while time.monotonic() < end:
            client.set_hand(actions.q_hand[0])
            if np.abs(client.get_hand_state().q - actions.q_hand[0]).max() < HAND_START_TOL_RAD:
                break
            time.sleep(1 / RESEND_HZ)
    move_s = time.monotonic() - t_move

    sent: list[tuple[int, np.ndarray]] = []
    refused = 0
    rec = ReplayLog(log, actions, target=f"robot {client.address}", speed=speed) if log else None
    start_ns = time.monotonic_ns()
    offsets_ns = ((actions.t_ns - actions.t_ns[0]) / speed).astype(np.int64)
    n = len(actions)
    complete = False
    try:
        for i in range(n):
            delay = (start_ns + offsets_ns[i] - time.monotonic_ns()) / 1e9
            if delay > 0:
                time.sleep(delay)
            try:
                reply = client.set_all(actions.q_arm[i], actions.q_hand[i] if with_hand else None).line()
            except RobotRefused as e:
                refused += 1
                reply = f"ERROR {e}"
            now = time.monotonic_ns()
            sent.append((now, np.concatenate([actions.q_arm[i], actions.q_hand[i]])))
            if rec:
                rec.command((now - start_ns) / 1e9, actions.q_arm[i], actions.q_hand[i], "replay", reply)
                rec.action((now - start_ns) / 1e9, actions.q_arm[i], actions.q_hand[i], int(actions.t_ns[i]))
            if progress:
                progress(i + 1, n)
        end_ns = time.monotonic_ns()
        while time.monotonic_ns() - end_ns < SETTLE_S * 1e9:
            client.set_all(actions.q_arm[-1], actions.q_hand[-1] if with_hand else None)
            time.sleep(1 / RESEND_HZ)
        complete = True
    finally:
        stop.set()
        sub.close()
        reader.join(timeout=2)
        playback_s = (time.monotonic_ns() - start_ns) / 1e9
        if rec:
            for recv_ns, _, s in samples:
                if recv_ns >= start_ns:
                    t = (recv_ns - start_ns) / 1e9
                    rec.arm_state(t, s.q, s.dq, s.tau, s.T_base_ee, s.tick)
                    if s.hand_q.size and s.tick % 10 == 0:
                        rec.hand_state(t, s.hand_q, s.hand_dq, s.hand_effort, s.tick)
            rec.close(playback_s, complete)  # an interrupted replay's log stays a .partial

    names = actions.robot.joint_names if with_hand else actions.robot.arm_joints
    track = TrackingAccumulator(names)
    sent_t = np.array([t for t, _ in sent], dtype=np.int64)
    for recv_ns, measured, _ in samples:
        if sent_t.size and sent_t[0] < recv_ns <= end_ns:
            cmd = sent[int(np.searchsorted(sent_t, recv_ns, side="right")) - 1][1]
            track.add(cmd[:len(names)], measured[:len(names)])
    return ReplayResult(
        target=f"robot {client.address} ({client.mode} mode, backend {client.info.backend})", actions=n,
        playback_s=playback_s, move_to_start_s=move_s, wall_s=time.perf_counter() - wall0,
        cpu_s=time.process_time() - cpu0, tracking=track.result(), log=log, refused=refused,
        notes=[] if with_hand else ["the server has no hand: only the arm was replayed"],
        arm_joints=actions.robot.arm_joints,
    )
