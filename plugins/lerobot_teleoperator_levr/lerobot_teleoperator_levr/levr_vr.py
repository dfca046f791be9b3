"""The VR teleoperator: the same Quest receiver and RetargetPipeline as `levr teleop`, in LeRobot.

LeRobot asks for an action at its own rate (30 Hz); the headset sends at ~70 Hz. Every packet is
retargeted as it arrives (the pipeline is stateful and must see every frame, as offline
retargeting will), and `get_action` returns the latest targets.

Raw MCAP per episode: `lerobot-record` announces its phases through `log_say` ("Recording episode
N", "Reset the environment", "Re-record episode"); a logging handler turns those into file
boundaries — `session.mcap` (before the first episode), `episode_000000.mcap`, `reset_000000.mcap`,
..., `after_recording.mcap` — in one folder per connection, so nothing the headset sent is lost.
A re-recorded episode's file is renamed `*.discarded.mcap`, as LeRobot drops its frames. Every file
starts with a fresh pipeline and an ANCHOR event holding the measured arm pose, so re-anchoring
happens at every episode start (and on the legacy left-fist clutch) and `levr retarget FILE`
reproduces exactly the actions LeRobot recorded.
"""

from __future__ import annotations

import datetime as dt
import logging
import re
import sys
import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from google.protobuf.message import Message
from lerobot.teleoperators import Teleoperator
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_teleoperator_levr.config_levr_vr import LevrVRConfig
from levr_log.capture.quest import QuestServer, QuestServerConfig
from levr_log.capture.recorder import Recorder
from levr_log.capture.robot_state import RobotStateConfig, RobotStateSource, split_address
from levr_log.embodiment import load_embodiment
from levr_log.embodiment.session import record as embodiment_record
from levr_log.export.presets import LEFRANX
from levr_log.live.teleop import Teleop
from levr_log.log import SessionClock
from levr_log.log.metadata import EMBODIMENT_METADATA, SESSION_METADATA, session_metadata
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import RetargetPipeline, load_params
from levr_log.robot.client import RobotClient, RobotError

log = logging.getLogger(__name__)

ACTION_NAMES = LEFRANX.action_names
_EPISODE = re.compile(r"^Recording episode (\d+)$")


class _Segment:
    """One raw MCAP file and the pipeline that feeds it; remembers the latest targets."""

    def __init__(self, path: Path, clock: SessionClock, params, client: RobotClient, label: str, robot) -> None:
        self.path = path
        emb_meta, emb_files = embodiment_record(robot)
        meta = {SESSION_METADATA: session_metadata(start_wall_ns=clock.wall_origin_ns, kind="lerobot_teleop",
                                                   extra={"segment": label, "params_hash": params.hash}),
                EMBODIMENT_METADATA: emb_meta}
        urdf = robot.urdf_text()
        self.recorder = Recorder(path, clock=clock, metadata=meta,
                                 attachments={**emb_files, "params.yaml": params.to_yaml().encode()})
        self.recorder.start()
        self.recorder.write_robot_description(urdf)
        self.recorder.event(pb.SessionEvent.SESSION_START, text=f"lerobot teleop: {label}")
        self.teleop = Teleop(RetargetPipeline(params, robot), client, send=False)
        self.teleop.capture = SimpleNamespace(recorder=self.recorder)  # all Teleop needs of a Capture

    def targets(self) -> np.ndarray | None:
        """The latest 19 joint targets (arm then hand), None before the first frame."""
        t = self.teleop.targets
        return None if t is None or t[1] is None else np.concatenate(t)

    def close(self, why: str) -> None:
        self.recorder.event(pb.SessionEvent.SESSION_STOP, text=why)
        self.recorder.close()


class _PhaseWatcher(logging.Handler):
    def __init__(self, on_message) -> None:
        super().__init__(level=logging.INFO)
        self.on_message = on_message

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.on_message(record.getMessage())
        except Exception:  # noqa: BLE001 — a logging handler must never break the caller
            log.exception("levr teleop: switching the raw MCAP file failed")


class LevrVR(Teleoperator):
    config_class = LevrVRConfig
    name = "levr_vr"

    def __init__(self, config: LevrVRConfig) -> None:
        super().__init__(config)
        self.config = config
        self.robot = load_embodiment("franka_xhand")
        self.params = load_params(config.params)
        self.client: RobotClient | None = None
        self.quest: QuestServer | None = None
        self.state: RobotStateSource | None = None
        self.clock: SessionClock | None = None
        self.folder: Path | None = None
        self.files: list[Path] = []
        self._seg: _Segment | None = None
        self._lock = threading.Lock()
        self._watcher = _PhaseWatcher(self._on_phase)
        self._episode: int | None = None
        self._last_episode_file: Path | None = None
        self._hold: np.ndarray | None = None

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.quest is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def send_feedback(self, feedback: dict) -> None:
        pass

    # -- connection -----------------------------------------------------------------------------
    def connect(self, calibrate: bool = True) -> None:
        if self.quest is not None:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        cfg = self.config
        host, port = split_address(cfg.robot)
        try:
            self.client = RobotClient.shared(host, port, secret=cfg.secret)
        except RobotError as e:
            raise ConnectionError(f"levr_vr anchors on the robot's measured pose: {e}") from None
        self.clock = SessionClock()
        stamp = dt.datetime.fromtimestamp(self.clock.wall_origin_ns / 1e9, dt.UTC).strftime("%Y%m%dT%H%M%S")
        self.folder = _log_dir(cfg.log_dir) / f"session-{stamp}"
        self.folder.mkdir(parents=True, exist_ok=True)
        self._open_segment("session")
        quest_cfg = QuestServerConfig(bind=cfg.bind, tcp_port=cfg.tcp_port, udp_port=cfg.udp_port,
                                      pinky_shifted=cfg.pinky_shifted)
        try:
            if cfg.record_robot_state:
                self.state = RobotStateSource(RobotStateConfig(cfg.robot, arm_names=self.robot.arm_joints,
                                                               hand_names=self.robot.ee_joints), self._emit).connect()
            self.quest = QuestServer(quest_cfg, self._emit).bind()
        except BaseException:
            self._close_all("connect failed")
            raise
        self.quest.start()
        if self.state is not None:
            self.state.start()
        logging.getLogger().addHandler(self._watcher)
        where = ", ".join(f"{k} {a[0]}:{a[1]}" for k, a in (("tcp", self.quest.tcp_address),
                                                           ("udp", self.quest.udp_address)) if a)
        log.info("levr_vr listening for the Quest on %s; raw MCAP in %s", where, self.folder)

    def disconnect(self) -> None:
        if self.quest is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        self._close_all("disconnected")

    def _close_all(self, why: str) -> None:
        logging.getLogger().removeHandler(self._watcher)
        if self.quest is not None:
            self.quest.stop()
            self.quest = None
        if self.state is not None:
            self.state.stop()
            self.state = None
        with self._lock:
            if self._seg is not None:
                self._seg.close(why)
                self._seg = None
        if self.client is not None:
            self.client.close()
            self.client = None

    # -- segments -------------------------------------------------------------------------------
    def _open_segment(self, label: str) -> None:
        """Finish the current file and start the next one (under the lock: no packet is lost)."""
        path = _free(self.folder / f"{label}.mcap")
        seg = _Segment(path, self.clock, self.params, self.client, label, self.robot)
        with self._lock:
            old, self._seg = self._seg, seg
            if old is not None and old.targets() is not None:
                self._hold = old.targets()
        if old is not None:
            old.close(f"next: {label}")
        self.files.append(path)

    def _on_phase(self, message: str) -> None:
        m = _EPISODE.match(message)
        if m:
            self._episode = int(m.group(1))
            self._open_segment(f"episode_{self._episode:06d}")
            self._last_episode_file = self.files[-1]
        elif message == "Reset the environment" and self._episode is not None:
            self._open_segment(f"reset_{self._episode:06d}")
        elif message == "Stop recording" and self._episode is not None:
            self._open_segment("after_recording")
        elif message == "Re-record episode" and self._last_episode_file is not None:
            done = self._last_episode_file
            discarded = _free(done.with_suffix(".discarded.mcap"))
            if self._seg is not None and self._seg.path == done:
                self._open_segment(f"reset_{self._episode:06d}")
            done.rename(discarded)
            self.files[self.files.index(done)] = discarded
            self._last_episode_file = None

    def _emit(self, topic: str, msg: Message, mono_ns: int, publish_mono_ns: int | None = None) -> None:
        # One lock over recording and retargeting: a segment switch never falls between a frame
        # and its outputs, so every file re-retargets to exactly what it recorded.
        with self._lock:
            seg = self._seg
            if seg is None:
                return
            seg.recorder.put(topic, msg, mono_ns, publish_mono_ns)
            seg.teleop.tap(topic, msg, mono_ns)

    # -- the action -----------------------------------------------------------------------------
    def get_action(self) -> dict[str, float]:
        if self.quest is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        with self._lock:
            q = self._seg.targets() if self._seg is not None else None
        if q is None:
            q = self._hold if self._hold is not None else self._measured()
        return {n: float(v) for n, v in zip(ACTION_NAMES, q, strict=True)}

    def _measured(self) -> np.ndarray:
        """Before the first tracking frame: hold where the robot is (never zeros)."""
        try:
            arm, hand = self.client.get_state(), self.client.get_hand_state()
        except RobotError as e:
            raise ConnectionError(f"levr_vr has no tracking yet and cannot read the robot to hold: {e}") from None
        self._hold = np.concatenate([arm.q, hand.q])
        return self._hold


def _free(path: Path) -> Path:
    k, candidate = 1, path
    while candidate.exists():
        candidate = path.with_name(f"{path.stem}-{k}{path.suffix}")
        k += 1
    return candidate


def _log_dir(configured: str | None) -> Path:
    if configured:
        return Path(configured)
    for arg in sys.argv[1:]:
        if arg.startswith("--dataset.root="):
            root = Path(arg.split("=", 1)[1]).expanduser()
            return root.parent / f"{root.name}_levr_raw"
    return Path("levr_raw")


