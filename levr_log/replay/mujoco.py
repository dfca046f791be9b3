"""Replay into MuJoCo in-process: the sim backend behind the same 1 kHz Ruckig control loop the
robot server runs (so the sim shows the smoothing a robot would), stepped as fast as possible on
the action timeline (scaled by `speed`), optionally rendering cameras to MP4 and logging."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from levr_log.errors import UserError
from levr_log.render.views import SCENE_CAMERAS, View
from levr_log.replay.actions import Actions
from levr_log.replay.recording import ReplayLog
from levr_log.replay.result import ReplayResult
from levr_log.replay.tracking import TrackingAccumulator
from levr_log.robot.backends.sim import SimBackend, SimConfig
from levr_log.robot.control import ControlLoop
from levr_log.robot.follow import StreamState

CAMERAS = SCENE_CAMERAS
FPS = 30
SETTLE_S = 0.5  # played after the last action so the arm can arrive
HAND_STATE_EVERY = 10  # ticks: the hand state is logged at 100 Hz like a capture's
MAX_MOVE_S = 120.0
LEAD_TICKS = 500  # a followed path's states reach the loop this many ticks before they are due


def action_ticks(actions: Actions, speed: float, period_s: float) -> np.ndarray:
    """Control tick at which each action is applied (original timing divided by `speed`)."""
    return np.round((actions.t_ns - actions.t_ns[0]) / 1e9 / speed / period_s).astype(np.int64)


def frame_ticks(n_ticks: int, fps: int, period_s: float) -> np.ndarray:
    """Ticks at which video frames fall: frame j at ceil(j / fps / period), within [0, n_ticks]."""
    per_frame = 1.0 / fps / period_s
    n = int(math.floor(n_ticks / per_frame + 1e-9)) + 1
    return np.ceil(np.arange(n) * per_frame - 1e-9).astype(np.int64)


def replay_mujoco(
    actions: Actions,
    *,
    speed: float = 1.0,
    render: Path | None = None,
    cameras: tuple[str, ...] = CAMERAS,
    log: Path | None = None,
    scene: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> ReplayResult:
    if speed <= 0 or not math.isfinite(speed):
        raise UserError(f"--speed must be above 0, got {speed:g}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    robot = actions.robot
    joints = robot.joint_names
    backend = SimBackend(SimConfig(scene=scene), robot)
    arm_lim, hand_lim = backend.limits()
    loop = ControlLoop(backend, arm_lim, hand_lim, realtime=False, watchdog_s=math.inf)
    loop.begin()
    for i, name in ((0, "arm"), (1, "hand")):
        q = (actions.q_arm, actions.q_hand)[i]
        lim = (arm_lim, hand_lim)[i]
        lo, hi = q.min(axis=0), q.max(axis=0)
        bad = np.flatnonzero((lo < lim.q_min - 1e-9) | (hi > lim.q_max + 1e-9))
        if bad.size:
            raise UserError(f"{actions.source}: the {name} actions leave the limits of {lim.names[bad[0]]} "
                            f"([{lo[bad[0]]:.4f}, {hi[bad[0]]:.4f}] vs [{lim.q_min[bad[0]]:.4f}, "
                            f"{lim.q_max[bad[0]]:.4f}]); nothing was played")

    # Safety first, like on a robot: a slow move to the first pose.
    move = loop.move_to_start(0, actions.q_arm[0])
    loop.submit(0, hand=actions.q_hand[0])
    move_ticks = 0
    while not move.done.is_set() or loop.hand.moving:  # the hand reaches its first pose too
        loop.step_once()
        move_ticks += 1
        if move_ticks * loop.period_s > MAX_MOVE_S:
            raise UserError(f"the move to the first pose did not finish in {MAX_MOVE_S:g} s of simulated time")

    due = action_ticks(actions, speed, loop.period_s)
    # The path's velocities hold at its own pace only: at another speed each action is reached at rest.
    follow = actions.dq_arm is not None and speed == 1.0
    settle = round(SETTLE_S / loop.period_s)
    n_ticks = int(due[-1]) + settle
    frames = frame_ticks(n_ticks, FPS, loop.period_s) if render and cameras else np.zeros(0, np.int64)

    renderer = video = None
    views = [View(c, camera=c) for c in cameras]
    rec = ReplayLog(log, actions, target="mujoco", speed=speed, scene_xml=backend.scene_xml(), views=views) \
        if log else None
    if render:
        from levr_log.render import SceneRenderer, load_scene
        from levr_log.replay.video import VideoWriter

        renderer = SceneRenderer(load_scene(backend.scene_xml(), views), views)
        video = VideoWriter(render, sum(v.width for v in views), views[0].height, FPS)

    track = TrackingAccumulator(joints, n_ticks + 1)
    servo = TrackingAccumulator(joints, n_ticks + 1)
    measured, setpoint = np.empty(len(joints)), np.empty(len(joints))
    na = robot.arm_dof
    cmd = np.concatenate([actions.q_arm[0], actions.q_hand[0]])
    i, f, ahead = 0, 0, 0
    n = len(actions)
    complete = False
    try:
        for k in range(n_ticks + 1):
            t_s = k * loop.period_s
            if k:
                tick = loop.step_once()
            else:
                tick = loop.latest
            s = tick.sample
            if rec:
                rec.arm_state(t_s, s.q, s.dq, s.tau, s.T_base_ee, k)
                if k % HAND_STATE_EVERY == 0:
                    rec.hand_state(t_s, s.hand_q, s.hand_dq, s.hand_effort, k)
                # The replay's simulated time starts with its timeline (the slow move before it is not
                # part of the replay), so frames and the export's grid start with the first action.
                rec.sim_state(t_s, k, round(k * loop.period_s * 1e9), backend.data.qpos)
            if video and f < len(frames) and frames[f] == k:
                images = renderer.render(backend.data.qpos)
                video.write(np.concatenate([images[c] for c in cameras], axis=1))
                f += 1
            if 0 < k <= due[-1]:
                measured[:na], measured[na:] = s.q, s.hand_q
                setpoint[:na], setpoint[na:] = tick.q_sp, tick.hand_q_sp
                track.add(cmd, measured)
                servo.add(setpoint, measured)
            # The path is known in advance: its states go to the loop ahead of their time (they are
            # played on their own clock), so a gap in the recording is not a dry spell here.
            while follow and ahead < n and due[ahead] <= k + LEAD_TICKS:
                loop.follow(0, StreamState(float(actions.t_ns[ahead] - actions.t_ns[0]) / 1e9, actions.q_arm[ahead],
                                           actions.dq_arm[ahead], actions.ddq_arm[ahead], actions.goal_arm[ahead]))
                ahead += 1
            while i < n and due[i] <= k:
                if follow:
                    loop.submit(0, hand=actions.q_hand[i])
                else:
                    loop.submit(0, actions.q_arm[i], actions.q_hand[i])
                cmd = np.concatenate([actions.q_arm[i], actions.q_hand[i]])
                if rec:
                    rec.command(t_s, actions.q_arm[i], actions.q_hand[i], "replay")
                    rec.action(t_s, actions.q_arm[i], actions.q_hand[i], int(actions.t_ns[i]))
                i += 1
            if progress and k % 1000 == 0:
                progress(k, n_ticks)
        complete = True
    finally:  # an interrupted replay leaves its video and log as .partial files, never final-named
        if video:
            video.close(complete)
        if renderer:
            renderer.close()
        if rec:
            rec.close(n_ticks * loop.period_s, complete)
    return ReplayResult(
        target="mujoco", actions=n, playback_s=n_ticks * loop.period_s, move_to_start_s=move_ticks * loop.period_s,
        wall_s=time.perf_counter() - wall0, cpu_s=time.process_time() - cpu0, tracking=track.result(),
        servo=servo.result(), video=render, video_frames=video.frames if video else 0, video_codec=video.codec if video else "",
        log=log, notes=[] if actions.has_hand else ["the actions have no hand: the hand held its home pose"],
        arm_joints=robot.arm_joints,
    )

