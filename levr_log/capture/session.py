"""A capture session: the Quest receiver, cameras and robot state feeding one recorder.

`Capture` is the composition `levr capture` runs and live mode reuses: every producer hands its
messages to `emit`, which queues them for the recorder and, when given, also calls `tap`
(live mode's retargeting) — the receivers never know who listens.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from google.protobuf.message import Message

from levr_log.capture.cameras import CODECS, RAW, CameraConfig, CameraRunner, parse_camera_spec
from levr_log.capture.quest import QuestServer, QuestServerConfig, adb_reverse
from levr_log.capture.quest.pairing import DIALECT_ENUM
from levr_log.capture.quest.server import parse_allow
from levr_log.capture.recorder import Recorder, RecorderSummary
from levr_log.capture.robot_state import RobotStateConfig, RobotStateSource
from levr_log.embodiment import Robot, load_embodiment
from levr_log.embodiment.session import record as embodiment_record
from levr_log.errors import UserError
from levr_log.log import SessionClock
from levr_log.log.metadata import (
    EMBODIMENT_METADATA,
    RENDER_METADATA,
    SCENE_ATTACHMENT,
    SESSION_METADATA,
    session_metadata,
)
from levr_log.log.pb import levr_pb2 as pb
from levr_log.render.views import SCENE_CAMERAS, View, scene_views

CAPTURE_METADATA = "levr.capture"
_CAMERA_START_S = 10.0
SIM_STATE_HZ = 1000.0  # every control tick: each rendered frame is then a logged state

Tap = Callable[[str, Message, int], None]


@dataclass
class CaptureConfig:
    out: Path
    task: str = ""
    cameras: list[tuple[str, CameraConfig]] = field(default_factory=list)
    # Views of a sim server's scene: the scene's state is logged (`/sim/state`) and `levr render`
    # draws these frames afterwards, on simulation time — nothing is rendered while recording.
    sim_views: list[View] = field(default_factory=list)
    robot: str | None = None  # "host:port" of the robot I/O server
    duration_s: float | None = None
    quest: QuestServerConfig = field(default_factory=QuestServerConfig)
    adb_reverse: bool = False
    image_codec: str = RAW
    embodiment: Robot | None = None  # the robot recorded with (default: franka_xhand)

    @property
    def robot_model(self) -> Robot:
        if self.embodiment is None:
            self.embodiment = load_embodiment()
        return self.embodiment

    def as_dict(self) -> dict:
        return {
            "out": str(self.out), "task": self.task, "robot": self.robot, "duration_s": self.duration_s,
            "embodiment": self.robot_model.name,
            "adb_reverse": self.adb_reverse, "image_codec": self.image_codec,
            "quest": dataclasses.asdict(self.quest),
            "cameras": {name: {"type": c.type, **dataclasses.asdict(c)} for name, c in self.cameras},
            "sim_views": [v.spec() for v in self.sim_views],
        }


@dataclass
class CaptureStatus:
    elapsed_s: float
    rates_hz: dict[str, float]
    written: dict[str, int]
    dropped: int
    rejected: int
    source_dropped: int
    connections: int
    size_bytes: int


@dataclass
class CaptureSummary:
    recorder: RecorderSummary
    stopped_because: str
    dialect: str
    pinky_shifted: bool | None
    counters: dict[str, int]

    def checked(self, out: Path) -> CaptureSummary:
        """This summary, or a UserError when the recording could not be written to the end."""
        if self.recorder.error:
            raise UserError(f"the recording stopped early: {self.stopped_because}; what was written is kept "
                            f"(run `levr recover {out} FIXED.mcap` if it does not open)")
        return self

    @property
    def rejected(self) -> dict[str, int]:
        p = "vr/rejected/"
        return {k[len(p) :]: v for k, v in self.counters.items() if k.startswith(p) and v}

    @property
    def source_dropped(self) -> dict[str, int]:
        return {k: v for k, v in self.counters.items() if k.endswith("/dropped") and v}


class Capture:
    def __init__(self, config: CaptureConfig, *, tap: Tap | None = None, clock: SessionClock | None = None) -> None:
        self.config = config
        self.clock = clock or SessionClock()
        self.tap = tap
        self.recorder: Recorder | None = None
        self.quest: QuestServer | None = None
        self.cameras: list[CameraRunner] = []
        self.robot: RobotStateSource | None = None
        self._sources = []
        self._early: list[tuple[str, Message, int, int | None]] = []
        self._opened_ns = 0
        self._started = 0.0
        self._last_status: tuple[float, dict[str, int]] | None = None

    # -- set-up: everything that can fail on bad input fails here, before a file exists ---------
    def open(self) -> Capture:
        cfg = self.config
        self._opened_ns = time.monotonic_ns()
        if cfg.out.exists():
            raise UserError(f"{cfg.out} already exists; choose another --out (levr never overwrites a recording)")
        if cfg.duration_s is not None and cfg.duration_s <= 0:
            raise UserError("--duration must be positive")
        if cfg.sim_views and not cfg.robot:
            raise UserError("sim cameras draw a sim robot server's scene: pass --robot HOST:PORT of "
                            "`levr serve-robot --backend sim`")
        try:
            for name, cam in cfg.cameras:
                self._sources.append(cam.make_source(name))
            for src in self._sources:
                src.open()
            if cfg.robot:
                sim_rate = SIM_STATE_HZ if cfg.sim_views else 0.0
                rob = cfg.robot_model
                self.robot = RobotStateSource(RobotStateConfig(cfg.robot, sim_rate_hz=sim_rate, arm_names=rob.arm_joints,
                                                               hand_names=rob.ee_joints), self.emit).connect()
            if cfg.sim_views:
                from levr_log.render.renderer import load_scene, view_cameras

                # Views the server's scene cannot draw fail now, not when rendering hours later.
                view_cameras(load_scene(self.robot.scene_xml, cfg.sim_views, where="the robot server's scene"),
                             cfg.sim_views)
            self.quest = QuestServer(cfg.quest, self.emit).bind()
            if cfg.adb_reverse:
                adb_reverse(self.quest.tcp_address[1] if self.quest.tcp_address else cfg.quest.tcp_port or 8000)
        except BaseException:
            self._teardown()
            raise
        return self

    def start(self) -> Capture:
        cfg = self.config
        emb_meta, emb_files = embodiment_record(cfg.robot_model)
        meta = {SESSION_METADATA: self._session_record(None), CAPTURE_METADATA: {"config": json.dumps(cfg.as_dict())},
                EMBODIMENT_METADATA: emb_meta}
        urdf = cfg.robot_model.urdf_text()
        attachments: dict[str, bytes | tuple[bytes, str]] = {
            **emb_files,
            "capture.json": json.dumps(cfg.as_dict(), indent=2).encode(),
        }
        if cfg.sim_views:
            assert self.robot is not None and self.robot.scene_xml is not None
            attachments[SCENE_ATTACHMENT] = self.robot.scene_xml.encode()  # the server's own scene
            meta[RENDER_METADATA] = {"views": json.dumps([v.spec() for v in cfg.sim_views])}
        try:
            self.recorder = Recorder(cfg.out, clock=self.clock, metadata=meta, attachments=attachments).start()
        except OSError as e:
            raise UserError(f"cannot create {cfg.out}: {e.strerror or e}") from None
        self.recorder.write_robot_description(urdf)
        # The session starts when its inputs were opened, before what they said meanwhile.
        self.recorder.event(pb.SessionEvent.SESSION_START, text=f"levr capture → {cfg.out.name}", mono_ns=self._opened_ns)
        if cfg.task:
            self.recorder.event(pb.SessionEvent.TASK, text=cfg.task, mono_ns=self._opened_ns)
        for item in self._early:
            self.recorder.put(*item)
        self._early.clear()
        assert self.quest is not None
        self.recorder.add_counters(self.quest.counters)
        self.recorder.add_counters(self._quest_counters)
        self.quest.start()
        for src in self._sources:
            runner = CameraRunner(src, self.emit, self.clock, cfg.image_codec)
            self.recorder.add_counters(runner.counters)
            self.cameras.append(runner.start())
        # A renderer's start-up holds the GIL for a few hundred ms: let that pass before the
        # 1 kHz robot stream starts, or its first second backs up at the server.
        for runner in self.cameras:
            runner.ready.wait(_CAMERA_START_S)
        if self.robot is not None:
            self.recorder.add_counters(self.robot.counters)
            self.robot.start()
        self._started = time.monotonic()
        return self

    def emit(self, topic: str, msg: Message, mono_ns: int, publish_mono_ns: int | None = None) -> None:
        if self.recorder is not None:
            self.recorder.put(topic, msg, mono_ns, publish_mono_ns)
        else:
            self._early.append((topic, msg, mono_ns, publish_mono_ns))  # e.g. "robot connected" in open()
        if self.tap is not None:
            self.tap(topic, msg, mono_ns)

    # -- running --------------------------------------------------------------------------------
    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self._started if self._started else 0.0

    def wait(self, on_status: Callable[[CaptureStatus], None] | None = None, status_interval_s: float = 1.0) -> str:
        """Block until the duration is reached, writing fails, or Ctrl-C/SIGTERM; returns why."""
        next_status = time.monotonic() + status_interval_s
        try:
            while True:
                limit = self.config.duration_s
                if limit is not None and self.elapsed_s >= limit:
                    return f"duration {limit:g} s reached"
                problem = self.problem()
                if problem:
                    return problem
                time.sleep(0.05)
                if on_status and time.monotonic() >= next_status:
                    on_status(self.status())
                    next_status += status_interval_s
        except KeyboardInterrupt as e:
            return "interrupted" if not str(e) else f"interrupted ({e})"

    def problem(self) -> str | None:
        """Why the capture cannot go on (the disk failed), or None."""
        if self.recorder is not None and self.recorder.error is not None:
            return f"writing {self.config.out} failed: {self.recorder.error}"
        return None

    def status(self) -> CaptureStatus:
        assert self.recorder is not None
        now = time.monotonic()
        written = self.recorder.written
        counters = self.recorder.counters()
        rates: dict[str, float] = {}
        if self._last_status is not None:
            t0, w0 = self._last_status
            dt = max(now - t0, 1e-6)
            rates = {t: (n - w0.get(t, 0)) / dt for t, n in written.items()}
        self._last_status = (now, written)
        return CaptureStatus(
            elapsed_s=self.elapsed_s, rates_hz=rates, written=written,
            dropped=counters.get("recorder/queue_dropped", 0),
            rejected=sum(v for k, v in counters.items() if k.startswith("vr/rejected/")),
            source_dropped=sum(v for k, v in counters.items() if k.endswith("/dropped") and k.startswith("camera/"))
            + counters.get("robot/missed_samples", 0),
            connections=counters.get("vr/connections", 0), size_bytes=_size(self.config.out),
        )

    # -- shutting down --------------------------------------------------------------------------
    def stop(self, why: str) -> CaptureSummary:
        """Stop the producers, then let the recorder write what they gave it and close the file."""
        with _signals_deferred():
            return self._stop(why)

    def _stop(self, why: str) -> CaptureSummary:
        self._teardown()
        assert self.recorder is not None
        pairer = self.quest.pairer if self.quest else None
        dialect = pairer.dialect if pairer else None
        pinky = pairer.pinky_shifted_for(dialect) if pairer and dialect else self.config.quest.pinky_shifted
        self.recorder.event(pb.SessionEvent.SESSION_STOP, text=why)
        # Written last, so readers (which keep the last record of a name) see the detected dialect.
        self.recorder.add_metadata(SESSION_METADATA, self._session_record(dialect, pinky))
        counters = self.recorder.counters()
        self.recorder.add_metadata(CAPTURE_METADATA, {
            "config": json.dumps(self.config.as_dict()),
            "stopped_because": why,
            "counters": json.dumps(counters, sort_keys=True),
        })
        rec = self.recorder.close()
        return CaptureSummary(recorder=rec, stopped_because=why, dialect=_dialect_name(dialect),
                              pinky_shifted=pinky, counters=rec.counters)

    def abort(self) -> None:
        """Stop everything after a failed start; whatever was written stays a valid file."""
        self._teardown()
        if self.recorder is not None:
            self.recorder.close()

    def _teardown(self) -> None:
        if self.quest is not None:
            self.quest.stop()
        for runner in self.cameras:
            runner.stop()
        if not self.cameras:
            for src in self._sources:
                src.close()
        if self.robot is not None:
            self.robot.stop()

    def _quest_counters(self) -> dict[str, int]:
        p = self.quest.pairer if self.quest else None
        return {"vr/dialect_conflicts": p.dialect_conflicts} if p else {}

    def _session_record(self, dialect: str | None, pinky: bool | None = None) -> dict[str, str]:
        q = self.config.quest
        return session_metadata(
            start_wall_ns=self.clock.wall_origin_ns, dialect=_dialect_name(dialect),
            pinky_shifted=q.pinky_shifted if pinky is None else pinky, task=self.config.task, kind="capture",
            extra={"cameras": ",".join([n for n, _ in self.config.cameras] + [v.name for v in self.config.sim_views]),
                   "robot": self.config.robot or "",
                   "image_codec": self.config.image_codec},
        )


def run_capture(
    config: CaptureConfig,
    *,
    on_ready: Callable[[Capture], None] | None = None,
    on_status: Callable[[CaptureStatus], None] | None = None,
    status_interval_s: float = 1.0,
    tap: Tap | None = None,
) -> CaptureSummary:
    """Record until `duration_s`, Ctrl-C or SIGTERM (under `graceful_signals`), then finish the file."""
    cap = Capture(config, tap=tap).open()
    why = "stopped"
    try:
        cap.start()
    except BaseException:
        cap.abort()
        raise
    try:
        if on_ready:
            on_ready(cap)
        why = cap.wait(on_status, status_interval_s)
    except KeyboardInterrupt as e:  # before the wait started
        why = "interrupted" if not str(e) else f"interrupted ({e})"
    finally:
        summary = cap.stop(why)
    return summary.checked(config.out)


def capture_config(
    *,
    out: Path,
    task: str = "",
    cameras: list[str] | None = None,
    sim_cameras: bool = False,
    robot: str | None = None,
    duration_s: float | None = None,
    tcp_port: int | None = 8000,
    udp_port: int | None = 9000,
    bind: str = "127.0.0.1",
    adb: bool = False,
    pinky_shifted: bool | None = None,
    image_codec: str = RAW,
    embodiment: Robot | None = None,
    allow: list[str] | None = None,
) -> CaptureConfig:
    """The config `levr capture`'s options describe (camera specs parsed, names unique)."""
    views: list[View] = scene_views() if sim_cameras else []
    specs: list[tuple[str, CameraConfig]] = []
    for name, cam in (parse_camera_spec(c) for c in cameras or []):
        if isinstance(cam, View):
            views.append(cam)
        else:
            specs.append((name, cam))
    names = [n for n, _ in specs] + [v.name for v in views]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(f"camera name {dup[0]!r} is used twice (--sim-cameras adds {', '.join(SCENE_CAMERAS)})")
    if image_codec not in CODECS:
        raise UserError(f"--image-codec must be one of {', '.join(CODECS)}, not {image_codec!r}")
    for flag, port in (("--tcp-port", tcp_port), ("--udp-port", udp_port)):
        if port is not None and not 0 <= port < 65536:
            raise UserError(f"{flag} must be between 0 and 65535, not {port}")
    quest = QuestServerConfig(bind=bind, tcp_port=tcp_port, udp_port=udp_port, pinky_shifted=pinky_shifted,
                              allow=parse_allow(allow))
    return CaptureConfig(out=Path(out), task=task, cameras=specs, sim_views=views, robot=robot, duration_s=duration_s,
                         quest=quest,
                         adb_reverse=adb, image_codec=image_codec, embodiment=embodiment)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """While the file is being finished, a second Ctrl-C or SIGTERM waits: interrupting here is
    the one way a clean stop could still leave a file that needs `levr recover`."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _dialect_name(dialect: str | None) -> str:
    return pb.Dialect.Name(DIALECT_ENUM[dialect]) if dialect else ""


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0
