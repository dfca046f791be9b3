"""Everything an export needs from one session, as arrays: one pass over its files.

Joint vectors are put in a fixed order *by name* — the embodiment's arm joints, then its end
effector's (levr_log/embodiment) — never by index. Camera frames are not decoded here —
only their times are kept (a frame's log time identifies it in the file), so the writer can fetch
exactly the frames the plan chose in a second, streaming pass. The scan reads in file order (no
log-time merge heap, a third of the scan's cost) and sorts every series itself.

Times: sensors (cameras, joint state, hand tracking) are placed at their acquisition time
(`publish_time`); actions (retargeting outputs, robot commands) at their `log_time`, i.e. when they
were produced — the command "in force" at a tick is the last one produced before it.

A sim session (`/sim/state`) has one more clock: simulated time, paired with host time in every
sim-state sample (levr_log/render/timeline.py). Its robot state is then placed at the host time of
its simulated instant (`device_time_ns` through that map) rather than at a receive-based estimate,
and its camera frames come from a derived `<stem>.cameras.mcap` (`levr render`) whose frames sit at
the host times of their instants — so the plan can put the grid on those instants.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from levr_log.embodiment import Robot
from levr_log.embodiment.session import session_embodiment
from levr_log.errors import UserError
from levr_log.log import LogFile, topics
from levr_log.log.metadata import (
    DERIVED_METADATA,
    EMBODIMENT_METADATA,
    SCENE_ATTACHMENT,
    SESSION_METADATA,
    file_sha256,
)
from levr_log.log.pb import levr_pb2 as pb
from levr_log.render.timeline import SimTimeline

RETARGET_TOPICS = (topics.RETARGET_ARM, topics.RETARGET_HAND)
ACTION_SOURCES = ("retarget", "commands")


@dataclass
class JointSeries:
    """A joint group over time, columns in the embodiment's order for the group."""

    t_ns: np.ndarray  # int64 [n], sorted
    position: np.ndarray  # float64 [n, d]
    velocity: np.ndarray | None = None  # float64 [n, d]
    effort: np.ndarray | None = None  # float64 [n, d]
    ee_pose: np.ndarray | None = None  # float64 [n, 16], O_T_EE column-major
    effort_unit: str = ""


@dataclass
class TrackingSeries:
    """One hand's tracking packets (Unity world frame, as sent)."""

    t_ns: np.ndarray  # int64 [n]
    p_wrist_unity: np.ndarray  # float64 [n, 3]; NaN when the packet had no wrist
    q_wrist_unity: np.ndarray  # float64 [n, 4] (x, y, z, w)
    landmarks_unity: np.ndarray  # float64 [n, 21, 3] wrist-local; NaN when absent


@dataclass
class CameraIndex:
    name: str
    topic: str
    t_ns: np.ndarray  # int64 [n] acquisition times, sorted
    log_t_ns: np.ndarray  # int64 [n] the same frames' log times: what identifies a frame in the file
    height: int
    width: int
    file: Path = Path()  # the session, or the derived cameras file the frames are in


@dataclass
class SessionStreams:
    path: Path
    start_ns: int
    end_ns: int
    events: list[tuple[int, int, str]]
    metadata: dict[str, dict[str, str]]
    derived_metadata: list[dict[str, dict[str, str]]]
    arm_state: JointSeries | None
    hand_state: JointSeries | None
    arm_action: JointSeries | None
    hand_action: JointSeries | None
    action_source: str
    tracking: dict[str, TrackingSeries] = field(default_factory=dict)
    cameras: dict[str, CameraIndex] = field(default_factory=dict)
    sha256: dict[str, str] = field(default_factory=dict)  # file name → content hash
    # VR→base calibration from /tf_static (parent "base", child "vr"): R_cal [3, 3], t [3] (m).
    calibration: tuple[np.ndarray, np.ndarray] | None = None
    sim: SimTimeline | None = None  # a sim session's sim ↔ host clock pairs
    robot: Robot | None = None  # the embodiment the state and the actions are of
    # The cube's pose in the world (x, y, z m; qw, qx, qy, qz) per /sim/state sample, on simulated
    # time: (sim_time_ns [n], pose [n, 7]); only when asked for (`environment_state=True`).
    cube: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def task(self) -> str:
        return self.metadata.get(SESSION_METADATA, {}).get("task", "")


class _Joints:
    """Accumulates JointState/JointCommand/…Retarget messages for one group, reordered by name.

    Rows are kept as the messages' own lists and turned into arrays once at the end (per-message
    numpy calls cost more than the whole protobuf decode at 1 kHz).
    """

    def __init__(self, names: tuple[str, ...], what: str, file: Path, *, ee_pose: bool = False) -> None:
        self.names, self.what, self.file, self.with_ee = names, what, file, ee_pose
        self.t: list[int] = []
        self.order_of: list[int] = []  # per row: which name order it came in
        self.pos: list[list[float]] = []
        self.vel: list[list[float]] = []
        self.eff: list[list[float]] = []
        self.ee: list[list[float]] = []
        self.device_t: list[int] = []
        self.unit = ""
        self._orders: dict[tuple[str, ...], int] = {}
        self._perms: list[np.ndarray] = []
        self._nan = [float("nan")] * len(names)
        self._nan16 = [float("nan")] * 16

    def _order(self, names: Sequence[str]) -> int:
        key = tuple(names)
        i = self._orders.get(key)
        if i is None:
            where = {n: i for i, n in enumerate(key)}
            missing = [n for n in self.names if n not in where]
            if missing:
                raise UserError(f"{self.file}: {self.what} lacks joint {missing[0]} (it names {', '.join(key) or 'none'})")
            i = self._orders[key] = len(self._perms)
            self._perms.append(np.array([where[n] for n in self.names]))
        return i

    def add(self, t_ns: int, msg) -> None:
        o = self._order(msg.names)
        d = len(msg.names)
        self.t.append(t_ns)
        if isinstance(msg, pb.JointState):
            self.device_t.append(msg.device_time_ns)
        self.order_of.append(o)
        self.pos.append(list(msg.position))
        if isinstance(msg, pb.JointState):
            self.vel.append(list(msg.velocity) if len(msg.velocity) == d else [float("nan")] * d)
            self.eff.append(list(msg.effort) if len(msg.effort) == d else [float("nan")] * d)
            if self.with_ee:
                self.ee.append(list(msg.ee_pose) if len(msg.ee_pose) == 16 else self._nan16)
            self.unit = self.unit or msg.effort_unit

    def _columns(self, rows: list[list[float]]) -> np.ndarray:
        width = len(rows[0])
        if any(len(r) != width for r in rows):
            raise UserError(f"{self.file}: {self.what} messages disagree on their number of joints")
        arr = np.asarray(rows, np.float64)
        out = np.empty((arr.shape[0], len(self.names)))
        which = np.asarray(self.order_of)
        for i, perm in enumerate(self._perms):
            rows_i = which == i
            out[rows_i] = arr[rows_i][:, perm]
        return out

    def series(self, sim: SimTimeline | None = None) -> JointSeries | None:
        """The rows sorted by time; with a sim timeline, robot state goes to the host time of its
        simulated instant (its `device_time_ns`, the server loop's clock, mapped through it)."""
        if not self.t:
            return None
        t = np.asarray(self.t, np.int64)
        if sim is not None and len(sim) and self.device_t and all(self.device_t):
            t = sim.host_of_device(np.asarray(self.device_t, np.int64))
        order = np.argsort(t, kind="stable")

        def stack(rows: list[list[float]]) -> np.ndarray | None:
            return self._columns(rows)[order] if rows else None

        ee = np.asarray(self.ee, np.float64)[order] if self.ee else None
        return JointSeries(t[order], stack(self.pos), stack(self.vel), stack(self.eff), ee, self.unit)


_NAN63 = [float("nan")] * 63


class _Tracking:
    def __init__(self) -> None:
        self.t: list[int] = []
        self.p: list[tuple[float, float, float]] = []
        self.q: list[tuple[float, float, float, float]] = []
        self.lm: list[list[float]] = []

    def add(self, t_ns: int, m: pb.HandTracking) -> None:
        self.t.append(t_ns)
        w = m.wrist
        if m.has_wrist:
            self.p.append((w.x, w.y, w.z))
            self.q.append((w.qx, w.qy, w.qz, w.qw))
        else:
            self.p.append((np.nan,) * 3)
            self.q.append((np.nan,) * 4)
        self.lm.append(list(m.landmarks) if len(m.landmarks) == 63 else _NAN63)

    def series(self) -> TrackingSeries | None:
        if not self.t:
            return None
        t = np.asarray(self.t, np.int64)
        o = np.argsort(t, kind="stable")
        lm = np.asarray(self.lm, np.float64).reshape(-1, 21, 3)
        return TrackingSeries(t[o], np.asarray(self.p)[o], np.asarray(self.q)[o], lm[o])


def load_session(
    path: str | os.PathLike[str],
    derived: Sequence[str | os.PathLike[str]] = (),
    *,
    action_source: str = "retarget",
    sha256: Mapping[str, str] | None = None,
    robot: Robot | None = None,
    environment_state: bool = False,
) -> SessionStreams:
    """Read one session (and its derived retargeting files) into arrays.

    Derived files are retargeting outputs (`levr retarget`) or camera frames (`levr render`), told
    apart by their `levr.derived` kind. When retargeting files are given, `/retarget/*` come only
    from them (a live session may carry its own, and two sets of actions must never be interleaved).
    `sha256` holds content hashes the caller already computed (`str(path)` → hex digest); every
    other file is hashed here. `environment_state`: also keep the cube's pose from the sim state (a
    levr_cube sim session only; anything else is refused in one sentence).
    """
    if action_source not in ACTION_SOURCES:
        raise UserError(f"actions must come from one of {', '.join(ACTION_SOURCES)}, not {action_source!r}")
    path = Path(path)
    derived_paths = tuple(Path(p) for p in derived)
    kinds = {p: derived_kind(p) for p in derived_paths}
    retarget_derived = any(k == "retarget" for k in kinds.values())
    robot = robot if robot is not None else session_embodiment(path)
    for d in derived_paths:
        if kinds[d] == "retarget":
            _same_embodiment(d, robot, path)
    arm_names, hand_names = robot.arm_joints, robot.ee_joints
    arm_state = _Joints(arm_names, topics.ROBOT_ARM_STATE, path, ee_pose=True)
    hand_state = _Joints(hand_names, topics.ROBOT_HAND_STATE, path)
    arm_act = _Joints(arm_names, topics.RETARGET_ARM if action_source == "retarget" else topics.ROBOT_ARM_COMMAND, path)
    hand_act = _Joints(hand_names, topics.RETARGET_HAND if action_source == "retarget" else topics.ROBOT_HAND_COMMAND, path)
    tracking = {side: _Tracking() for side in topics.HAND_TOPICS}
    side_of = {t: s for s, t in topics.HAND_TOPICS.items()}
    cam_times: dict[str, list[int]] = {}
    cam_log: dict[str, list[int]] = {}
    cam_first: dict[str, object] = {}
    cam_file: dict[str, Path] = {}
    sim_rows: list[tuple[int, int, int, int]] = []  # (tick, sim, device, host) per /sim/state sample
    cube_rows: list[list[float]] = []  # the cube's pose per sample, when it is wanted
    cube_qadr = -1
    events: list[tuple[int, int, str]] = []
    derived_meta: list[dict[str, dict[str, str]]] = []
    start_ns = end_ns = 0
    calibration = None

    def action_topic_wanted(topic: str, from_derived: bool) -> bool:
        if action_source == "retarget":
            return topic in RETARGET_TOPICS and (from_derived or not retarget_derived)
        return topic in (topics.ROBOT_ARM_COMMAND, topics.ROBOT_HAND_COMMAND) and not from_derived

    files = [(path, False)] + [(d, True) for d in derived_paths]
    metadata: dict[str, dict[str, str]] = {}
    for file, is_derived in files:
        with LogFile(file) as lf:
            if is_derived:
                derived_meta.append(lf.metadata())
            else:
                metadata = lf.metadata()
                start_ns, end_ns = lf.start_ns, lf.end_ns
                if environment_state:
                    cube_qadr = _cube_qadr(path, lf.attachment(SCENE_ATTACHMENT))
            arm_act.file = hand_act.file = file
            for m in lf.messages(log_time_order=False):  # file order: every series is sorted below
                topic = m.topic
                if action_topic_wanted(topic, is_derived):
                    msg = m.msg
                    if topic == topics.RETARGET_HAND and msg.side not in (pb.RIGHT, pb.SIDE_UNSPECIFIED):
                        continue  # the robot's hand is a right hand
                    (arm_act if topic in (topics.RETARGET_ARM, topics.ROBOT_ARM_COMMAND) else hand_act).add(m.log_time_ns, msg)
                elif is_derived and kinds[file] != "cameras":
                    continue
                elif topic.startswith("/camera/") and topic.endswith("/image"):
                    name = topics.camera_name(topic)
                    if cam_file.setdefault(name, file) != file:
                        raise UserError(f"camera {name} is in both {cam_file[name].name} and {file.name}; "
                                        "give one source of its frames")
                    cam_times.setdefault(name, []).append(m.publish_time_ns)
                    cam_log.setdefault(name, []).append(m.log_time_ns)
                    if name not in cam_first or m.log_time_ns < cam_first[name][0]:
                        cam_first[name] = (m.log_time_ns, m)
                elif is_derived:
                    continue
                elif topic == topics.SIM_STATE:
                    s_ = m.msg
                    sim_rows.append((s_.tick, s_.sim_time_ns, s_.device_time_ns, m.publish_time_ns))
                    if environment_state:
                        cube_rows.append(list(s_.qpos[cube_qadr : cube_qadr + 7]))
                elif topic == topics.ROBOT_ARM_STATE:
                    arm_state.add(m.publish_time_ns, m.msg)
                elif topic == topics.ROBOT_HAND_STATE:
                    hand_state.add(m.publish_time_ns, m.msg)
                elif topic in side_of:
                    tracking[side_of[topic]].add(m.publish_time_ns, m.msg)
                elif topic == topics.SESSION_EVENTS:
                    e = m.msg
                    events.append((m.log_time_ns, e.kind, e.text))
                elif topic == topics.TF_STATIC:
                    for tf in m.msg.transforms:
                        if tf.parent_frame_id == "base" and tf.child_frame_id == "vr":
                            r, t = tf.rotation, tf.translation
                            R = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
                            calibration = (R, np.array([t.x, t.y, t.z], np.float64))
    sim = _sim_timeline(sim_rows)
    cube = _cube_poses(path, sim_rows, cube_rows) if environment_state else None
    cameras = {}
    for name in sorted(cam_times):
        t = np.asarray(cam_times[name], np.int64)
        log_t = np.asarray(cam_log[name], np.int64)
        if np.unique(log_t).size != log_t.size:
            raise UserError(f"{path}: camera {name} has two frames with the same log time; levr cannot tell them apart")
        order = np.lexsort((log_t, t))
        h, w = _frame_shape(cam_first[name][1].msg, cam_file[name], name)
        cameras[name] = CameraIndex(name, topics.camera_image(name), t[order], log_t[order], h, w, cam_file[name])
    known = sha256 or {}
    sha = {str(f): known.get(str(f)) or file_sha256(f) for f, _ in files}
    return SessionStreams(
        path=path,
        start_ns=start_ns,
        end_ns=end_ns,
        events=events,
        metadata=metadata,
        derived_metadata=derived_meta,
        arm_state=arm_state.series(sim),
        hand_state=hand_state.series(sim),
        arm_action=arm_act.series(),
        hand_action=hand_act.series(),
        action_source=action_source,
        tracking={s: ts for s, tr in tracking.items() if (ts := tr.series()) is not None},
        cameras=cameras,
        sha256=sha,
        calibration=calibration,
        sim=sim,
        robot=robot,
        cube=cube,
    )


_NOT_SIM = "is not a sim session with its scene: the environment state is the simulated cube's pose"


def _cube_qadr(path: Path, scene_xml: bytes | None) -> int:
    """Where the session's scene keeps the cube's free joint in qpos, or a UserError."""
    from levr_log.robot.backends.sim.task import scene_of

    if scene_xml is None:
        raise UserError(f"{path.name} {_NOT_SIM} (it has no {SCENE_ATTACHMENT})")
    scene = scene_of(scene_xml.decode("utf-8", "replace"))
    if scene is None:
        raise UserError(f"{path.name}'s scene has no orange-cube task: the environment state is that task's cube pose")
    return scene.cube_qadr


def _cube_poses(path: Path, sim_rows: list, cube_rows: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """The cube's free-joint pose at every sim-state sample, sorted by simulated time."""
    if not sim_rows:
        raise UserError(f"{path.name} {_NOT_SIM} (it has no {topics.SIM_STATE})")
    if any(len(r) != 7 for r in cube_rows):
        raise UserError(f"{path.name}: /sim/state qpos does not fit its scene (the cube's pose is not in it)")
    t = np.asarray([r[1] for r in sim_rows], np.int64)
    order = np.argsort(t, kind="stable")
    return t[order], np.asarray(cube_rows, np.float64)[order]


def _same_embodiment(derived: Path, robot: Robot, session: Path) -> None:
    """Actions for another robot than the session's state cannot go into one dataset row."""
    with LogFile(derived) as lf:
        meta = lf.metadata()
    name = meta.get(DERIVED_METADATA, {}).get("embodiment") or meta.get(EMBODIMENT_METADATA, {}).get("name")
    h = meta.get(DERIVED_METADATA, {}).get("embodiment_action_hash", "")
    if name and (name != robot.name or (h and h != robot.action_hash)):
        raise UserError(
            f"{derived.name} holds actions for {name}, but {session.name}'s robot state is {robot.name}'s: "
            f"replay them onto that robot (`levr replay {session.name} --retargeted {derived.name} --to mujoco "
            f"--embodiment {name} --log REPLAY.mcap`) and export the replay")


def derived_kind(path: Path) -> str:
    """"retarget" or "cameras" (files from before kinds were recorded are retargeting outputs)."""
    with LogFile(path) as lf:
        return lf.metadata().get(DERIVED_METADATA, {}).get("kind", "retarget")


def _sim_timeline(rows: list[tuple[int, int, int, int]]) -> SimTimeline | None:
    if not rows:
        return None
    a = np.asarray(rows, np.int64)
    return SimTimeline.from_samples(a[:, 0], a[:, 1], a[:, 2], a[:, 3], _period_ns(a[:, 0], a[:, 1]))


def _period_ns(tick: np.ndarray, sim_ns: np.ndarray) -> int:
    """The control period: simulated time per tick (integers both, so exact)."""
    dt, dtick = np.diff(sim_ns), np.diff(tick)
    ok = dtick > 0
    return int(np.median(dt[ok] // dtick[ok])) if ok.any() else 1_000_000


def _frame_shape(msg, path: Path, name: str) -> tuple[int, int]:
    from levr_log.export.frames import decode_image

    img = decode_image(msg, where=f"{path}: camera {name}")
    return int(img.shape[0]), int(img.shape[1])


def derived_source_hash(meta: dict[str, dict[str, str]]) -> str:
    """The content hash of the session a derived file was computed from, if it says."""
    return meta.get(DERIVED_METADATA, {}).get("source_sha256", "")

