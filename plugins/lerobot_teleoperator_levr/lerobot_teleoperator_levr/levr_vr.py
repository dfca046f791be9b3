"""The VR teleoperator: the same Quest receiver and RetargetPipeline as `levr teleop`, in LeRobot.

For any embodiment (`--teleop.embodiment=NAME|FILE`); its actions are the embodiment's joint
targets in radians — named as LeFranX names them for franka_xhand, `<joint>.pos` otherwise — or,
driving one of LeRobot's own arms directly (`--robot.type=so101_follower`, no levr robot server),
that arm's `<motor>.pos` in its LeRobot units, converted from the radians with the arm's own
calibration file (levr_log/embodiment/lerobot_units.py states the conventions).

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
reproduces exactly the radians the actions were made from (in LeRobot units, the file carries the
calibration it was converted with: `lerobot_calibration.json`).

Without a levr robot server (`--teleop.robot=none`, the default for LeRobot's own arms) nothing can
be measured: every file anchors where the arm was last sent (the embodiment's home pose at first),
and before the first tracking frame the action holds that pose — never zeros.

A bad setting (unknown embodiment, missing calibration, ...) raises `LevrVRError`: one sentence,
which a LeRobot CLI shows without a traceback (it is a SystemExit).
"""

from __future__ import annotations

import datetime as dt
import logging
import os
import re
import sys
import threading
from dataclasses import dataclass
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
from levr_log.embodiment import Robot, load_embodiment
from levr_log.embodiment.lerobot_units import (
    LEROBOT_ARMS,
    LeRobotUnits,
    calibration_json,
    calibration_path,
    lerobot_arm,
    load_calibration,
)
from levr_log.embodiment.session import record as embodiment_record
from levr_log.errors import UserError
from levr_log.export.presets import LEFRANX, lerobot_action_names
from levr_log.live.teleop import Teleop
from levr_log.log import SessionClock
from levr_log.log.metadata import EMBODIMENT_METADATA, SESSION_METADATA, session_metadata
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import RetargetPipeline, load_params
from levr_log.robot.client import RobotClient, RobotError

log = logging.getLogger(__name__)

ACTION_NAMES = LEFRANX.action_names  # franka_xhand's
DEFAULT_ROBOT = "127.0.0.1:5000"
_EPISODE = re.compile(r"^Recording episode (\d+)$")
_NO_ROBOT = ("", "none", "null")


class LevrVRError(SystemExit):
    """A levr_vr setting that cannot work, in one sentence. A SystemExit, not an Exception: LeRobot's
    CLIs wrap any Exception from a teleoperator's constructor into a ValueError with a traceback, but
    let this through, so the command ends with just the sentence (exit status 1)."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


@dataclass
class Output:
    """How the embodiment's joint targets (radians, arm then end effector) become the action."""

    names: tuple[str, ...]
    units: LeRobotUnits | None = None  # LeRobot units for one of LeRobot's arms; None: radians
    index: np.ndarray | None = None  # the joint of each action, when the order differs
    calibration_file: Path | None = None

    def __call__(self, q: np.ndarray) -> dict[str, float]:
        if self.index is not None:
            q = q[self.index]
        if self.units is not None:
            q = self.units.rad_to_units(q)
        return {n: float(v) for n, v in zip(self.names, q, strict=True)}

    @property
    def label(self) -> str:
        if self.units is None:
            return "rad"
        return f"lerobot:{self.units.arm.robot_type}:{'degrees' if self.units.use_degrees else 'range_m100_100'}"


class _Segment:
    """One raw MCAP file and the pipeline that feeds it; remembers the latest targets."""

    def __init__(self, path: Path, clock: SessionClock, params, client: RobotClient | None, label: str, robot,
                 output: Output, robot_address: str | None) -> None:
        self.path = path
        emb_meta, emb_files = embodiment_record(robot)
        extra = {"segment": label, "params_hash": params.hash, "action_units": output.label,
                 "robot_server": robot_address or "none"}
        meta = {SESSION_METADATA: session_metadata(start_wall_ns=clock.wall_origin_ns, kind="lerobot_teleop",
                                                   extra=extra),
                EMBODIMENT_METADATA: emb_meta}
        attachments = {**emb_files, "params.yaml": params.to_yaml().encode()}
        if output.units is not None:  # what the actions were converted with, so they can be again
            attachments["lerobot_calibration.json"] = calibration_json(output.units.calibration).encode()
        urdf = robot.urdf_text()
        self.recorder = Recorder(path, clock=clock, metadata=meta, attachments=attachments)
        self.recorder.start()
        self.recorder.write_robot_description(urdf)
        self.recorder.event(pb.SessionEvent.SESSION_START, text=f"lerobot teleop: {label}")
        self.teleop = Teleop(RetargetPipeline(params, robot), client, send=False)
        self.teleop.capture = SimpleNamespace(recorder=self.recorder)  # all Teleop needs of a Capture

    def targets(self) -> np.ndarray | None:
        """The latest joint targets (arm then end effector, radians), None before the first frame."""
        t = self.teleop.targets
        return None if t is None or t[1] is None else np.concatenate(t)

    def close(self, why: str) -> None:
        self.teleop.close()  # sends nothing (send=False); takes any frame still being retargeted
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
        try:
            self.robot = load_embodiment(config.embodiment)
            self.params = load_params(config.params or self.robot.spec.params)
            self.output = plan_output(config, self.robot)
        except LevrVRError:
            raise
        except UserError as e:
            raise LevrVRError(f"levr_vr: {e}") from None
        address = config.robot
        if address is None:
            address = "" if self.output.units is not None else DEFAULT_ROBOT  # LeRobot's arms have no levr server
        self.robot_address: str | None = None if address.strip().lower() in _NO_ROBOT else address
        if self.robot_address is not None:
            try:
                split_address(self.robot_address)
            except UserError as e:
                raise LevrVRError(f"levr_vr: --teleop.robot: {e}") from None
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
        return dict.fromkeys(self.output.names, float)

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
        if self.robot_address is not None:
            host, port = split_address(self.robot_address)
            try:
                self.client = RobotClient.shared(host, port, secret=cfg.secret)
            except RobotError as e:
                raise ConnectionError(f"levr_vr anchors on the robot's measured pose: {e} "
                                      "(--teleop.robot=none runs without a levr robot server)") from None
        self.clock = SessionClock()
        stamp = dt.datetime.fromtimestamp(self.clock.wall_origin_ns / 1e9, dt.UTC).strftime("%Y%m%dT%H%M%S")
        self.folder = _log_dir(cfg.log_dir) / f"session-{stamp}"
        self.folder.mkdir(parents=True, exist_ok=True)
        self._open_segment("session")
        quest_cfg = QuestServerConfig(bind=cfg.bind, tcp_port=cfg.tcp_port, udp_port=cfg.udp_port,
                                      pinky_shifted=cfg.pinky_shifted)
        try:
            if cfg.record_robot_state and self.robot_address is not None:
                self.state = RobotStateSource(RobotStateConfig(self.robot_address, arm_names=self.robot.arm_joints,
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
        log.info("levr_vr (%s, actions in %s, robot server %s) listening for the Quest on %s; raw MCAP in %s",
                 self.robot.name, self.output.label, self.robot_address or "none", where, self.folder)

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
        seg = _Segment(path, self.clock, self.params, self.client, label, self.robot, self.output,
                       self.robot_address)
        with self._lock:
            old, self._seg = self._seg, seg
            if old is not None and old.targets() is not None:
                self._hold = old.targets()
            if self._hold is not None:  # with no robot to measure, the next file anchors where this one left it
                seg.teleop.anchor_q = self._hold[:self.robot.arm_dof].copy()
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
        return self.output(q)

    def _measured(self) -> np.ndarray:
        """Before the first tracking frame: hold where the robot is (never zeros); with no robot
        server, at the embodiment's home pose."""
        if self.client is None:
            self._hold = np.concatenate([self.robot.home_arm, self.robot.home_ee])
            return self._hold
        try:
            arm, hand = self.client.get_state(), self.client.get_hand_state()
        except RobotError as e:
            raise ConnectionError(f"levr_vr has no tracking yet and cannot read the robot to hold: {e}") from None
        self._hold = np.concatenate([arm.q, hand.q])
        return self._hold


# -- what the actions are ------------------------------------------------------------------------------
def plan_output(cfg: LevrVRConfig, robot: Robot) -> Output:
    """The action names and units for `cfg` on `robot`; a bad combination is one sentence."""
    if cfg.units not in ("auto", "lerobot", "rad"):
        raise LevrVRError(f"levr_vr: --teleop.units={cfg.units} is not auto, lerobot or rad")
    robot_type = cli_value("robot.type")
    lerobot = cfg.units == "lerobot" or (cfg.units == "auto" and (cfg.calibration is not None
                                                                 or robot_type in LEROBOT_ARMS))
    if not lerobot:
        # The names levr's LeRobot robot uses: the reference's for the Franka + XHand (existing
        # commands and datasets keep working), `<joint>.pos` otherwise.
        return Output(lerobot_action_names(robot))
    arm = lerobot_arm(robot_type if robot_type in LEROBOT_ARMS else robot.spec.robot_type)
    joints = robot.joint_names
    if set(arm.motor_names) != set(joints):
        raise LevrVRError(f"levr_vr: embodiment {robot.name}'s joints ({', '.join(joints)}) are not "
                          f"{arm.robot_type}'s motors ({', '.join(arm.motor_names)}); use --teleop.embodiment=so101")
    use_degrees = _use_degrees(cfg.use_degrees)
    path = _calibration_file(cfg.calibration, arm)
    calibration = load_calibration(path, arm)
    g = None
    if arm.gripper in robot.ee_joints:
        i = robot.ee_joints.index(arm.gripper)
        g = (float(robot.ee_limits.q_min[i]), float(robot.ee_limits.q_max[i]))
    units = LeRobotUnits(arm, calibration, use_degrees=use_degrees, gripper_range_rad=g)
    index = np.array([joints.index(m) for m in arm.motor_names])
    return Output(arm.action_names, units, None if (index == np.arange(len(joints))).all() else index, path)


def _use_degrees(configured: bool | None) -> bool:
    given = cli_value("robot.use_degrees")
    from_cli = None
    if given is not None:
        from_cli = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}.get(given.lower())
        if from_cli is None:
            raise LevrVRError(f"levr_vr: --robot.use_degrees={given} is not true or false")
    if configured is None:
        return True if from_cli is None else from_cli
    if from_cli is not None and from_cli != configured:
        raise LevrVRError(f"levr_vr: --teleop.use_degrees={str(configured).lower()} but "
                          f"--robot.use_degrees={given}: they must agree, or the arm moves to wrong angles")
    return configured


def _calibration_file(configured: str | None, arm) -> Path:
    cal_dir = cli_value("robot.calibration_dir")
    if configured:
        p = Path(configured).expanduser()
        if p.is_file() or p.suffix == ".json" or os.sep in configured:
            return p
        return calibration_path(arm, configured, cal_dir)  # a robot id, found as LeRobot finds it
    robot_id = cli_value("robot.id")
    if robot_id is None:
        raise LevrVRError(f"levr_vr: emitting {arm.robot_type}'s units needs that arm's LeRobot calibration: "
                          "give --robot.id=ID (the id it was calibrated with) or --teleop.calibration=FILE")
    return calibration_path(arm, robot_id, cal_dir)


def cli_value(name: str, argv: list[str] | None = None) -> str | None:
    """`--name=value` (or `--name value`) from this process's command line, e.g. the robot's
    settings of the same `lerobot-teleoperate`/`lerobot-record`, which the teleoperator is not given."""
    args = sys.argv[1:] if argv is None else argv
    flag = f"--{name}"
    for k, arg in enumerate(args):
        if arg.startswith(flag + "="):
            return arg.split("=", 1)[1]
        if arg == flag and k + 1 < len(args):
            return args[k + 1]
    return None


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


