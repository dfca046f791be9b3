"""`levr teleop`: capture (Quest, cameras, robot state) + the Teleop tap + a robot client, recorded."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from levr_log.capture.quest.server import QuestServerConfig
from levr_log.capture.robot_state import split_address
from levr_log.capture.session import Capture, CaptureSummary, capture_config
from levr_log.embodiment import DEFAULT, Robot, builtin_names, load_embodiment
from levr_log.errors import UserError
from levr_log.live.clutch import ClutchKey
from levr_log.live.teleop import Teleop
from levr_log.log import graceful_signals
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import RetargetPipeline, load_params
from levr_log.robot.client import RobotClient, RobotError
from levr_log.robot.protocol import ServerInfo

TELEOP_METADATA = "levr.teleop"
LEROBOT_PREFIX = "lerobot:"


@dataclass
class TeleopConfig:
    out: Path
    robot: str = "127.0.0.1:5000"  # HOST:PORT of a robot server, or lerobot:TYPE (one of LeRobot's arms)
    robot_config: str | None = None  # lerobot:TYPE: YAML of the LeRobot robot config's fields
    params: str | None = None  # file or shipped name; default: the embodiment's own set
    embodiment: str | None = None  # built-in name or YAML; default franka_xhand
    secret: str | None = None
    task: str = ""
    cameras: list[str] = field(default_factory=list)
    sim_cameras: bool = False
    duration_s: float | None = None
    quest: QuestServerConfig = field(default_factory=QuestServerConfig)
    key_clutch: bool = True
    retarget_process: bool = True  # retarget in a process of its own (levr_log/live/worker.py)


@dataclass
class TeleopSummary:
    capture: CaptureSummary
    counters: dict[str, int]
    latency_ms: dict[str, float]
    params_hash: str
    robot: str


GIL_SWITCH_S = 0.0005  # see run_teleop
EPISODE_TAIL_NS = 500_000_000  # the episode's end after the last tracking frame (export allows 1 s)


def run_teleop(
    cfg: TeleopConfig,
    *,
    on_ready: Callable[[Capture], None] | None = None,
) -> TeleopSummary:
    # The frame path shares the GIL with the 1 kHz robot-state reader and the recorder; with
    # CPython's default 5 ms switch interval a tracking frame can wait several of those before it
    # runs. A shorter interval costs a little throughput and bounds that wait.
    sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_S))
    local = None
    if cfg.robot.startswith(LEROBOT_PREFIX):
        # One of LeRobot's arms: its class runs behind an in-process levr server on loopback, so
        # the path from here on (Ruckig limits, watchdog hold, 1 kHz-style state recording) is the
        # one every levr robot takes.
        local = lerobot_server(cfg.robot.removeprefix(LEROBOT_PREFIX), cfg.robot_config, cfg.embodiment)
        cfg = replace(cfg, robot=f"127.0.0.1:{local.port}")
    try:
        host, port = split_address(cfg.robot)
        try:
            # One reconnect attempt per request: the frame path must not sleep through a backoff.
            client = RobotClient.shared(host, port, secret=cfg.secret, reconnect_attempts=1)
        except RobotError as e:
            raise UserError(f"teleop needs a robot: {e} (start one with `levr serve-robot`)") from None
        try:
            robot = embodiment_for(cfg.embodiment, client.info)
            params = load_params(cfg.params or robot.spec.params)
        except BaseException:
            client.close()
            raise
        return _teleop(cfg, client, robot, params, on_ready)
    finally:
        if local is not None:
            local.close()  # a controlled stop and hold, then LeRobot's own disconnect


def lerobot_server(robot_type: str, robot_config: str | None, embodiment: str | None):
    """A levr robot server on a free loopback port in front of LeRobot's `robot_type` class."""
    from levr_log.robot import build_server

    if embodiment is None:
        fits = [n for n in builtin_names() if (r := load_embodiment(n)).spec.robot_type == robot_type
                and "lerobot" in r.spec.backends]
        if not fits:
            raise UserError(f"no built-in embodiment is LeRobot's {robot_type}: pass --embodiment FILE")
        embodiment = fits[0]
    return build_server("lerobot", port=0, embodiment=embodiment, robot_type=robot_type,
                        robot_config=robot_config or "").start()


def _teleop(cfg: TeleopConfig, client: RobotClient, robot: Robot, params, on_ready) -> TeleopSummary:
    q = cfg.quest
    cap_cfg = capture_config(out=cfg.out, task=cfg.task, cameras=cfg.cameras, sim_cameras=cfg.sim_cameras,
                             robot=cfg.robot, duration_s=cfg.duration_s, tcp_port=q.tcp_port, udp_port=q.udp_port,
                             bind=q.bind, pinky_shifted=q.pinky_shifted, embodiment=robot)
    try:
        teleop = Teleop(RetargetPipeline(params, robot), client, process=cfg.retarget_process)
    except BaseException:
        client.close()
        raise
    cap = Capture(cap_cfg, tap=teleop.tap)
    teleop.capture = cap
    key = ClutchKey(teleop.toggle_key_clutch) if cfg.key_clutch else None
    why = "stopped"
    try:
        cap.open()
        cap.start()
    except BaseException:
        cap.abort()
        teleop.close()
        client.close()
        raise
    rec = cap.recorder
    if cap.robot is not None and cap.robot.scene_xml:
        from levr_log.live.outcome import OutcomeTap, scene_of

        scene = scene_of(cap.robot.scene_xml)
        if scene is not None:  # the sim's orange-cube task: its SUCCESS/FAILURE go into the recording
            cap.tap = OutcomeTap(scene, rec.put, cap.tap)
    rec.add_metadata(TELEOP_METADATA, {
        "params_name": params.name, "params_hash": params.hash, "params_yaml": params.to_yaml(),
        "robot": cfg.robot, "robot_mode": client.mode, "robot_backend": client.info.backend,
        "key_clutch": str(bool(key and key.active)).lower(),
    })
    # dict() copies in one C call: the teleop threads may add a key while the recorder reads.
    rec.add_counters(lambda: {f"teleop/{k}": v for k, v in dict(teleop.counters).items()})
    with graceful_signals():
        try:
            if key:
                key.start()
            if on_ready:
                on_ready(cap)
            why = cap.wait()
        except KeyboardInterrupt as e:  # before the wait started
            why = "interrupted" if not str(e) else f"interrupted ({e})"
        finally:
            if key:
                key.stop()
            summary = _finish(cap, teleop, client, why)
    return TeleopSummary(summary.checked(cfg.out), dict(teleop.counters), teleop.latency.percentiles_ms(), params.hash,
                         f"{client.address} ({client.mode} mode, backend {client.info.backend})")


def embodiment_for(name: str | None, info: ServerInfo) -> Robot:
    """The robot to retarget for: `name` (a built-in or a YAML file), else the one the server says it
    runs, else franka_xhand. One whose joints do not fit the server is refused: its targets would be
    another robot's."""
    if name is None and info.embodiment:
        if info.embodiment not in builtin_names():
            raise UserError(f"the robot server runs embodiment {info.embodiment!r}, which is not a built-in: "
                            f"pass its YAML file with --embodiment")
        name = info.embodiment
    robot = load_embodiment(name or DEFAULT)
    where = f"the robot server ({info.backend or 'reference'} backend)"
    if info.embodiment and info.embodiment != robot.name:
        raise UserError(f"{where} runs {info.embodiment}, not {robot.name}: pass --embodiment {info.embodiment} "
                        f"or start the server with --embodiment {robot.name}")
    joints = robot.arm_joints + robot.ee_joints
    if info.joints and tuple(info.joints) != joints:
        raise UserError(f"{where} names its joints {','.join(info.joints)}; embodiment {robot.name} names them "
                        f"{','.join(joints)}")
    if info.arm_dof != robot.arm_dof or (info.extended and info.hand_dof != robot.ee_dof):
        raise UserError(f"{where} has {info.arm_dof} arm and {info.hand_dof} hand joints; embodiment {robot.name} "
                        f"has {robot.arm_dof} and {robot.ee_dof}")
    return robot


def _finish(cap: Capture, teleop: Teleop, client: RobotClient, why: str) -> CaptureSummary:
    """Stop feeding the robot, hold it (controlled stop), then finish the recording."""
    with teleop._lock:  # no frame in progress
        teleop.close()
    try:
        teleop.request(lambda c: c.stop())
    except RobotError:
        pass  # the server holds on its own when the connection goes (disconnect → controlled stop)
    time.sleep(0.2)  # the robot state of the stop reaches the recording
    if teleop._started:
        # The episode is the teleoperated part: it ends just after the operator's last frame, not when
        # the recording was stopped (a tail with no operator in it reads as a truncated action stream).
        end = min(time.monotonic_ns(), teleop.last_frame_mono_ns + EPISODE_TAIL_NS)
        cap.recorder.event(pb.SessionEvent.EPISODE_END, text=why, source="teleop", mono_ns=end)
    summary = cap.stop(why)
    client.close()
    return summary


def ready_line(cap: Capture, cfg: TeleopConfig) -> str:
    where = []
    if cap.quest.tcp_address:
        where.append("tcp {}:{}".format(*cap.quest.tcp_address))
    if cap.quest.udp_address:
        where.append("udp {}:{}".format(*cap.quest.udp_address))
    return f"levr teleop: recording to {cfg.out}; Quest on {', '.join(where)}; robot {cfg.robot}; Ctrl-C stops"


def summary_lines(s: TeleopSummary) -> list[str]:
    c = s.capture
    lat = s.latency_ms
    lines = [
        f"teleop → {c.recorder.path}: {c.recorder.duration_s:.1f} s, stopped: {c.stopped_because}",
        f"robot {s.robot}: {s.counters.get('sent', 0)} commands sent, {s.counters.get('refused', 0)} refused, "
        f"{sum(v for k, v in s.counters.items() if k.startswith('failed/'))} frames not sent, "
        f"{s.counters.get('superseded', 0)} superseded by a newer frame while the robot was busy, "
        f"{s.counters.get('skipped/late', 0)} skipped as late by the retargeting, "
        f"{s.counters.get('anchors', 0)} anchors",
    ]
    if lat:
        lines.append(f"latency line received → command on the robot socket: p50 {lat['p50']:.2f} ms, "
                     f"p99 {lat['p99']:.2f} ms, max {lat['max']:.2f} ms")
    written = c.recorder.written
    lines.append("recorded: " + ", ".join(f"{t} {n}" for t, n in sorted(written.items())))
    dropped = sum(c.recorder.dropped.values())
    if dropped:
        lines.append(f"the recorder dropped {dropped} messages (queue full)")
    lines.append(f"re-retarget offline with: levr retarget {c.recorder.path} (params hash {s.params_hash[:12]})")
    return lines
