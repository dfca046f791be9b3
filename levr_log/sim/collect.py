"""Demonstrations collected in lockstep on simulation time.

One episode is the live teleop chain with the clocks joined: the stand-in operator's datagrams for
sim time t go through the Quest receiver's own parsing and pairing (`QuestServer.datagram`), the
`Teleop` tap (clutch, anchors, RetargetPipeline, the recorded retargeting and commands), the robot
server's protocol line and limit check, and the 1 kHz Ruckig control loop stepping MuJoCo — and the
sim advances to the next tracking frame only when that frame's target is with the loop. Nothing
waits on the wall clock, so a seed's outcome (and, with a fixed start time, its file's bytes) is the
same on an idle machine and a busy one. The file is a teleop session like any other (raw lines, 1 kHz
robot and sim state, events with the SUCCESS/FAILURE verdict): `levr render`, `export`, `report`
read it unchanged.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from google.protobuf.message import Message

from levr_log.capture.quest.server import QuestServer, QuestServerConfig
from levr_log.capture.session import CAPTURE_METADATA
from levr_log.capture.sim_quest.motion import pick_cube
from levr_log.capture.sim_quest.stream import SimQuestConfig, hand_payloads
from levr_log.embodiment import DEFAULT, Robot, load_embodiment
from levr_log.embodiment.limits import OutOfLimits
from levr_log.embodiment.session import record as embodiment_record
from levr_log.errors import UserError
from levr_log.live.run import TELEOP_METADATA
from levr_log.live.teleop import Teleop
from levr_log.log import SessionClock, SessionWriter, topics
from levr_log.log.metadata import (
    EMBODIMENT_METADATA,
    RENDER_METADATA,
    SCENE_ATTACHMENT,
    SESSION_METADATA,
    session_metadata,
)
from levr_log.log.pb import levr_pb2 as pb
from levr_log.render.views import scene_views
from levr_log.retarget import RetargetPipeline, load_params
from levr_log.robot import protocol as P
from levr_log.robot.backends.sim import SimBackend, SimConfig
from levr_log.robot.backends.sim.task import FAILURE, SUCCESS, Outcome, OutcomeWatch, cube_yaw_rad
from levr_log.robot.client import RobotRefused, checked
from levr_log.robot.control import ControlLoop, Tick
from levr_log.robot.follow import StreamState, check_state

COLLECT_METADATA = "levr.collect"
TASK = "pick the orange cube and put it in the blue bin"
LEAD_IN_S = 0.1  # the cube settles on the table before the operator's first frame
TAIL_S = 0.3  # robot state after the last frame (the hold) is part of the recording
EXTRA_TIME_S = 3.0  # default time limit: the motion's length, its waits and this
MAX_WAIT_S = 2.0  # the longest the operator waits for the robot at one of the motion's waits
CAUGHT_UP_RAD = 0.01  # the arm is there: every joint within this of its target ...
SETTLED_RAD_S = 0.05  # ... and slower than this, as is every hand joint
# ... for this long before the operator goes on, as someone watching the robot reacts. A robot that
# follows the path arrives without the braking lag, and closing the grasp the instant it arrived
# pushed the cube aside on seeds 8 and 11; 0.3 s after it, they lift it.
SETTLE_S = 0.3
HAND_STATE_HZ = 100.0  # as a robot-state stream records the hand (the XHand's own rate)
_EV = pb.SessionEvent
_PEER = ("127.0.0.1", 47000)  # the stand-in's address in the raw lines


@dataclass(frozen=True)
class CollectConfig:
    embodiment: str = DEFAULT
    params: str | None = None  # file or shipped name; default: the embodiment's own set
    rate_hz: float = 70.0  # the headset's tracking rate
    time_limit_s: float | None = None  # None: the motion's length + EXTRA_TIME_S
    task: str = TASK
    vary_operator: bool = True  # the stand-in varies pace, aim and drop point with the seed
    start_wall_ns: int | None = None  # the session's wall-clock origin; None: now (fixed: same bytes)


@dataclass(frozen=True)
class EpisodeResult:
    seed: int
    path: Path
    outcome: Outcome
    sim_s: float
    frames: int
    counters: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def success(self) -> bool:
        return self.outcome.kind == SUCCESS


class _Recorder:
    """The recorder interface the Quest receiver and Teleop write to, written straight through: in
    lockstep no queue may drop or reorder a message, and a file is finished only when complete."""

    def __init__(self, writer: SessionWriter, clock: SessionClock) -> None:
        self.writer = writer
        self.clock = clock

    def put(self, topic: str, msg: Message, mono_ns: int, publish_mono_ns: int | None = None) -> bool:
        if topic in (topics.RETARGET_ARM, topics.RETARGET_HAND):
            msg.compute_ns = 0  # as `levr retarget` writes it: the file stays the same bytes every run
        pub = None if publish_mono_ns is None else self.clock.to_log_ns(publish_mono_ns)
        self.writer.write(topic, msg, self.clock.to_log_ns(mono_ns), pub)
        return True


class _Capture:  # what Teleop reads off its capture
    def __init__(self, recorder: _Recorder) -> None:
        self.recorder = recorder


class _LoopClient:
    """The robot client Teleop talks to, answered by the control loop in this process: the same
    request line, parsing and limit check as `levr serve-robot`, without the socket."""

    mode = "lockstep"

    def __init__(self, loop: ControlLoop, robot: Robot, now_ns: Callable[[], int]) -> None:
        self.loop = loop
        self.arm_dof, self.hand_dof = robot.arm_dof, robot.ee_dof
        self._now_ns = now_ns
        self.last_sent_mono_ns = 0

    def set_all(self, q_arm: object, q_hand: object | None = None) -> P.Ok:
        values = checked(q_arm, self.arm_dof, "arm")
        if self.hand_dof:
            values = np.concatenate([values, checked(q_hand, self.hand_dof, "hand")])
        req = P.parse_request(P.request_line("SET_ALL" if self.hand_dof else "SET_POSITION", values),
                              self.hand_dof, self.arm_dof)
        try:
            arm, _ = self.loop.arm_limits.check(req.arm(), False)
            hand = self.loop.hand_limits.check(req.hand(), False)[0] if self.hand_dof else None
        except OutOfLimits as e:
            raise RobotRefused(str(e)) from None
        self.loop.submit(1, arm, hand)
        self.last_sent_mono_ns = self._now_ns()
        return P.Ok()

    follows = True

    def follow(self, t_s: float, q_arm: object, dq_arm: object, ddq_arm: object, goal_arm: object,
               q_hand: object | None = None) -> P.Ok:
        values = [np.array([t_s]), checked(q_arm, self.arm_dof, "arm"), checked(dq_arm, self.arm_dof, "arm velocity"),
                  checked(ddq_arm, self.arm_dof, "arm acceleration"), checked(goal_arm, self.arm_dof, "arm goal")]
        if self.hand_dof:
            values.append(checked(q_hand, self.hand_dof, "hand"))
        req = P.parse_request(P.request_line("FOLLOW", np.concatenate(values)), self.hand_dof, self.arm_dof)
        t, q, dq, ddq, goal = req.arm_state()
        try:
            state, _ = check_state(self.loop.arm_limits, StreamState(t, q, dq, ddq, goal), False)
            hand = self.loop.hand_limits.check(req.hand(), False)[0] if self.hand_dof else None
        except OutOfLimits as e:
            raise RobotRefused(str(e)) from None
        self.loop.follow(1, state, hand)
        self.last_sent_mono_ns = self._now_ns()
        return P.Ok()

    def get_state(self) -> P.ArmState:
        s = self.loop.latest.sample
        return P.ArmState(s.q, s.dq, s.T_base_ee)


def _state_messages(t: Tick, robot: Robot, with_hand: bool) -> list[tuple[str, Message]]:
    s = t.sample
    out: list[tuple[str, Message]] = [(topics.ROBOT_ARM_STATE, pb.JointState(
        group="arm", names=robot.arm_joints, position=s.q.tolist(), velocity=s.dq.tolist(), effort=s.tau.tolist(),
        effort_unit="Nm", ee_pose=s.T_base_ee.ravel(order="F").tolist(), device_time_ns=s.t_ns, tick=s.tick))]
    if with_hand:
        out.append((topics.ROBOT_HAND_STATE, pb.JointState(
            group="hand", names=robot.ee_joints, position=s.hand_q.tolist(), velocity=s.hand_dq.tolist(),
            effort=s.hand_effort.tolist(), effort_unit="Nm", device_time_ns=s.t_ns, tick=s.tick)))
    assert t.sim is not None
    out.append((topics.SIM_STATE, pb.SimState(tick=t.sim.tick, sim_time_ns=t.sim.sim_ns, device_time_ns=t.sim.t_ns,
                                              qpos=t.sim.qpos.tolist())))
    return out


def collect_episode(cfg: CollectConfig, seed: int, out: Path) -> EpisodeResult:
    """One lockstep demonstration with the cube's start and the operator's variation from `seed`,
    written to `out` (via a hidden .partial file, renamed when complete)."""
    t_wall0 = time.monotonic()
    out = Path(out)
    if out.exists():
        raise UserError(f"{out} already exists; levr never overwrites a recording")
    robot = load_embodiment(cfg.embodiment)
    params = load_params(cfg.params or robot.spec.params)
    backend = SimBackend(SimConfig(embodiment=cfg.embodiment, cube_seed=seed), robot)
    backend.sim_clock = True
    arm_lim, hand_lim = backend.limits()
    # No watchdog: it runs on the host clock, and in lockstep a frame is never late.
    loop = ControlLoop(backend, arm_lim, hand_lim, realtime=False, watchdog_s=math.inf)
    scene = backend.cube_scene()
    first = loop.begin()
    cube0 = backend.data.qpos[scene.cube_qadr : scene.cube_qadr + 7].copy()
    R_world_base = _base_rotation(backend)
    offset_base = (R_world_base.T @ np.r_[cube0[:2] - scene.cube_home[:2], 0.0])[:2]
    motion = pick_cube(cube_offset_m=(float(offset_base[0]), float(offset_base[1])),
                         variation=seed if cfg.vary_operator else None, seed=seed)
    limit_s = cfg.time_limit_s if cfg.time_limit_s is not None else \
        motion.duration_s + len(motion.waits_s) * MAX_WAIT_S + EXTRA_TIME_S
    watch = OutcomeWatch(scene, time_limit_s=limit_s)

    sim_ns = [first.sim.sim_ns if first.sim else 0]
    now = lambda: sim_ns[0]  # noqa: E731 — the clock every component reads: simulation time
    clock = SessionClock(mono_origin_ns=0, wall_origin_ns=cfg.start_wall_ns if cfg.start_wall_ns is not None
                         else time.time_ns())
    tmp = out.with_name(f".{out.name}.partial")
    out.parent.mkdir(parents=True, exist_ok=True)
    views = scene_views()
    emb_meta, emb_files = embodiment_record(robot)
    config = {"seed": seed, "embodiment": robot.name, "params": params.name, "rate_hz": cfg.rate_hz,
              "time_limit_s": limit_s, "vary_operator": cfg.vary_operator, "motion": "pick_cube",
              "cube_start": [round(float(v), 9) for v in cube0], "cube_yaw_deg": round(math.degrees(cube_yaw_rad(cube0)), 6)}
    meta = {
        SESSION_METADATA: session_metadata(start_wall_ns=clock.wall_origin_ns, dialect="hts", pinky_shifted=False,
                                           task=cfg.task, kind="capture",
                                           extra={"cameras": ",".join(v.name for v in views), "robot": "lockstep sim",
                                                  "image_codec": "raw"}),
        CAPTURE_METADATA: {"config": json.dumps({"lockstep": config}, sort_keys=True)},
        EMBODIMENT_METADATA: emb_meta,
        RENDER_METADATA: {"views": json.dumps([v.spec() for v in views])},
        TELEOP_METADATA: {"params_name": params.name, "params_hash": params.hash, "params_yaml": params.to_yaml(),
                          "robot": "lockstep sim", "robot_mode": "lockstep", "robot_backend": "sim",
                          "key_clutch": "false"},
        COLLECT_METADATA: {"config": json.dumps(config, sort_keys=True)},
    }
    attachments = {**emb_files, SCENE_ATTACHMENT: backend.scene_xml().encode()}
    writer = SessionWriter(tmp, metadata=meta, attachments=attachments, live=False, zstd_level=1)
    try:
        rec = _Recorder(writer, clock)
        writer.write_robot_description(robot.urdf_text(), clock.to_log_ns(0))
        rec.put(topics.SESSION_EVENTS, _EV(kind=_EV.SESSION_START, text=f"levr collect → {out.name} (seed {seed})"), 0)
        rec.put(topics.SESSION_EVENTS, _EV(kind=_EV.TASK, text=cfg.task), 0)
        teleop = Teleop(RetargetPipeline(params, robot), _LoopClient(loop, robot, now), clock=now)
        teleop.capture = _Capture(rec)

        def emit(topic: str, msg: Message, mono: int, publish: int | None = None) -> None:
            rec.put(topic, msg, mono, publish)
            teleop.tap(topic, msg, mono)

        quest = QuestServer(QuestServerConfig(tcp_port=None, udp_port=None), emit)
        quest.pairer.clock = now
        wire = SimQuestConfig(transport="udp", rate_hz=cfg.rate_hz)
        with_hand = robot.ee_dof > 0
        hand_every = max(1, round(backend.rate_hz / HAND_STATE_HZ))
        operator = WaitingOperator(motion.waits_s, motion.duration_s, cfg.rate_hz, MAX_WAIT_S, SETTLE_S)
        t0_ns = round(LEAD_IN_S * 1e9)
        frame_ns = lambda k: t0_ns + round(k * 1e9 / cfg.rate_hz)  # noqa: E731 — frame k's sim time
        end_ns: int | None = None
        k = 0
        outcome_logged = False
        while True:
            if not operator.done and sim_ns[0] >= frame_ns(k):
                for _side, payload, _lines in hand_payloads(motion, operator.t_s, k, wire):
                    quest.datagram(payload, _PEER, sim_ns[0], clock.to_log_ns(sim_ns[0]))
                    teleop.flush()  # the command is written before the next datagram's messages
                operator.advance(_caught_up(teleop, loop))
                k += 1
                if operator.done:
                    end_ns = frame_ns(k - 1) + round(TAIL_S * 1e9)
                continue
            tick = loop.step_once()
            sim_ns[0] = tick.sim.sim_ns
            for i, (topic, msg) in enumerate(_state_messages(tick, robot, with_hand and tick.sample.tick % hand_every == 0)):
                rec.put(topic, msg, sim_ns[0])
                if i == 0:
                    teleop.tap(topic, msg, sim_ns[0])  # the measured arm, for anchors
            decided = watch.update(sim_ns[0], tick.sim.qpos)
            if decided is not None and not outcome_logged:
                kind = _EV.SUCCESS if decided.kind == SUCCESS else _EV.FAILURE
                rec.put(topics.SESSION_EVENTS, _EV(kind=kind, text=decided.reason, source="sim"), decided.t_ns)
                outcome_logged = True
            if watch.outcome is not None and end_ns is not None and sim_ns[0] >= end_ns:
                break
        teleop.close()
        # The episode is the teleoperated part, as live: it ends just after the last frame, however long
        # the scene took to decide (a FAILURE at the time limit is the outcome of the episode just ended).
        rec.put(topics.SESSION_EVENTS, _EV(kind=_EV.EPISODE_END, text="motion ended", source="teleop"),
                min(sim_ns[0], end_ns))
        rec.put(topics.SESSION_EVENTS, _EV(kind=_EV.SESSION_STOP, text="motion ended"), sim_ns[0])
        assert watch.outcome is not None
        assert end_ns is not None
        result = {"outcome": watch.outcome.kind, "reason": watch.outcome.reason,
                  "outcome_s": round(watch.outcome.t_ns / 1e9, 6), "frames": k,
                  "operator_waited_s": [round(w, 6) for w in operator.waited_s],
                  "counters": dict(sorted(teleop.counters.items()))}
        writer.add_metadata(COLLECT_METADATA, {"config": json.dumps(config, sort_keys=True),
                                               "result": json.dumps(result, sort_keys=True)})
        writer.finish()
    except BaseException:
        writer.finish()  # what was written stays readable, under the .partial name
        raise
    tmp.rename(out)
    return EpisodeResult(seed, out, watch.outcome, sim_ns[0] / 1e9, k, dict(teleop.counters),
                         time.monotonic() - t_wall0)


class WaitingOperator:
    """The stand-in operator's place in its script, one tracking frame at a time.

    The script runs with the frames, except at its waits: there the operator holds still until the
    robot has caught up (or `max_wait_s` has passed), as someone watching the robot does before
    closing the hand around the cube or opening it over the bin. Without waiting, frame k shows the
    script at k / rate, as the free-running stand-in streams it.
    """

    def __init__(self, waits_s: tuple[float, ...], duration_s: float, rate_hz: float, max_wait_s: float,
                 settle_s: float = 0.0) -> None:
        self.rate_hz = rate_hz
        self._settle = int(round(settle_s * rate_hz))  # frames the robot must have been there
        self._there = 0
        self.frames = int(round(duration_s * rate_hz))  # the script's frames, waits aside
        self._gates = [math.ceil(w * rate_hz - 1e-9) for w in sorted(waits_s)]  # first frame at or past each
        self._max_held = int(round(max_wait_s * rate_hz))
        self.j = 0  # the script frame shown next
        self._held = 0
        self.waited_s: list[float] = []  # how long the operator waited at each wait passed

    @property
    def t_s(self) -> float:
        return round(self.j * 1e9 / self.rate_hz) / 1e9

    @property
    def done(self) -> bool:
        return self.j >= self.frames

    def advance(self, caught_up: bool) -> None:
        """After a frame was shown: the next one goes on with the script, or holds at a wait."""
        if self._gates and self.j >= self._gates[0]:
            self._there = self._there + 1 if caught_up else 0
            if self._there <= self._settle and self._held < self._max_held:
                self._held += 1
                return
            self.waited_s.append(self._held / self.rate_hz)
            self._held = self._there = 0
            self._gates.pop(0)
        self.j += 1


def _caught_up(teleop: Teleop, loop: ControlLoop) -> bool:
    """The arm has reached the newest target and rests there, and the hand has stopped moving (not
    reached its targets: around the cube its fingers stop on it, short of them)."""
    if teleop.targets is None:
        return False
    s = loop.latest.sample
    hand_still = s.hand_dq is None or not len(s.hand_dq) or np.abs(s.hand_dq).max() < SETTLED_RAD_S
    return bool(np.abs(teleop.targets[0] - s.q).max() < CAUGHT_UP_RAD and np.abs(s.dq).max() < SETTLED_RAD_S
                and hand_still)


def _base_rotation(backend: SimBackend) -> np.ndarray:
    """World → robot base rotation in the scene (identity where the base is the world)."""
    import mujoco

    name = backend.robot.spec.arm.base_link
    bid = mujoco.mj_name2id(backend.model, mujoco.mjtObj.mjOBJ_BODY, name)
    return backend.data.xmat[bid].reshape(3, 3).copy() if bid > 0 else np.eye(3)


def episode_name(seed: int) -> str:
    return f"episode_{seed:05d}.mcap"


def outcome_line(r: EpisodeResult) -> str:
    return (f"{r.path.name}: {r.outcome.kind.upper()} at {r.outcome.t_ns / 1e9:.1f} s of sim time "
            f"({r.outcome.reason}); {r.frames} frames, {r.wall_s:.1f} s wall")


def collect(cfg: CollectConfig, seeds: list[int], out_dir: Path,
            on_episode: Callable[[EpisodeResult], None] | None = None, *, workers: int = 1) -> list[EpisodeResult]:
    """One episode per seed into `out_dir`; a seed whose file exists is refused before any runs.
    `workers` > 1 runs episodes in that many processes: each seed is still its own lockstep run, so
    its outcome and file are the ones one process gives; `on_episode` sees them in seed order."""
    out_dir = Path(out_dir)
    taken = [s for s in seeds if (out_dir / episode_name(s)).exists()]
    if taken:
        raise UserError(f"{out_dir / episode_name(taken[0])} already exists; choose another --out or --seed")
    if workers < 1:
        raise UserError(f"--workers must be at least 1, not {workers}")
    if workers == 1 or len(seeds) == 1:
        runs: Iterable[EpisodeResult] = (collect_episode(cfg, s, out_dir / episode_name(s)) for s in seeds)
        return _report(runs, on_episode)
    # spawn, never fork: the parent may already run threads (a console, an importer's pool).
    with ProcessPoolExecutor(max_workers=min(workers, len(seeds)), mp_context=mp.get_context("spawn")) as pool:
        runs = pool.map(collect_episode, [cfg] * len(seeds), seeds, [out_dir / episode_name(s) for s in seeds])
        try:
            return _report(runs, on_episode)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)  # an interrupt stops the queue, not just this wait
            raise


def _report(runs: Iterable[EpisodeResult], on_episode: Callable[[EpisodeResult], None] | None) -> list[EpisodeResult]:
    results = []
    for r in runs:
        results.append(r)
        if on_episode:
            on_episode(r)
    return results


__all__ = ["FAILURE", "SUCCESS", "CollectConfig", "EpisodeResult", "collect", "collect_episode", "episode_name", "outcome_line"]
