"""One pass over a session (and its derived files) into arrays both views read.

Images are the bulk of a session, so they are never kept: each one goes to `on_image` as it is
read (the Rerun view logs it, the report keeps a few thumbnails) and only its times stay here.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from levr_log.embodiment import Robot
from levr_log.embodiment.session import session_embodiment
from levr_log.log import LoggedMessage, SessionReader, topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.viz.geometry import quat_xyzw_to_matrix

STAGES = ("recv", "parsed", "retargeted", "sent")


@dataclass
class HandSeries:
    """One hand's tracking: every packet's times; the skeleton only where wrist + 21 points came."""

    side: str
    t_ns: np.ndarray  # log time of every packet
    recv_mono_ns: np.ndarray
    parsed_mono_ns: np.ndarray
    device_time_ns: np.ndarray  # 0 when the app sent no header
    t_pose_ns: np.ndarray  # log time of packets with wrist + landmarks
    p_wrist_unity_m: np.ndarray  # (N, 3)
    q_wrist_xyzw: np.ndarray  # (N, 4)
    p_local_unity_m: np.ndarray  # (N, 21, 3) wrist-local
    pinky_shifted: bool


@dataclass
class JointSeries:
    t_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray  # (N, J) rad
    velocity: np.ndarray  # (N, J) rad/s, NaN where not sent
    tick: np.ndarray  # (N,) server tick, 0 when absent


@dataclass
class CommandSeries:
    t_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    stage_mono_ns: np.ndarray  # (N, 4) recv, parsed, retargeted, sent; 0 when absent
    rejected: int  # replies other than OK


@dataclass
class RetargetSeries:
    """`/retarget/arm` or `/retarget/hand` of one file: targets and the diagnostics of each frame."""

    topic: str
    file: Path
    t_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    hold: np.ndarray  # HoldReason codes
    metrics: dict[str, np.ndarray]  # per-frame scalars, name → (N,) (units in the name)


@dataclass
class CameraSeries:
    name: str
    t_ns: np.ndarray  # log time
    stamp_ns: np.ndarray  # acquisition time from the message (0 when absent)
    format: str


@dataclass
class Event:
    t_ns: int
    kind: str
    text: str
    source: str


@dataclass
class SessionData:
    paths: tuple[Path, ...]
    start_ns: int
    end_ns: int
    metadata: dict[str, dict[str, str]]
    hands: dict[str, HandSeries] = field(default_factory=dict)
    joints: dict[str, JointSeries] = field(default_factory=dict)  # "arm", "hand"
    commands: dict[str, CommandSeries] = field(default_factory=dict)
    retarget: list[RetargetSeries] = field(default_factory=list)
    cameras: dict[str, CameraSeries] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    stats_t_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    stats: dict[str, np.ndarray] = field(default_factory=dict)  # counter → (len(stats_t_ns),) cumulative
    R_cal: np.ndarray | None = None  # /tf_static base ← vr calibration, if present
    t_cal_m: np.ndarray | None = None
    counts: dict[str, int] = field(default_factory=dict)
    robot: Robot | None = None  # the session's embodiment (joint order, limits, the model drawn)

    @property
    def duration_s(self) -> float:
        return max(self.end_ns - self.start_ns, 0) / 1e9


ImageCallback = Callable[[str, LoggedMessage], None]


def load_session(
    paths: Iterable[str | os.PathLike[str]],
    on_image: ImageCallback | None = None,
    progress: Callable[[int], None] | None = None,
) -> SessionData:
    """Read a session (first path) and its derived files into arrays, in log-time order."""
    with SessionReader(paths) as reader:
        files = reader.files
        meta: dict[str, dict[str, str]] = {}
        for f in files:
            for k, v in f.metadata().items():
                meta.setdefault(k, v)
        data = SessionData(
            paths=tuple(f.path for f in files),
            start_ns=min((f.start_ns for f in files if f.message_count), default=0),
            end_ns=max((f.end_ns for f in files if f.message_count), default=0),
            metadata=meta,
            robot=session_embodiment(files[0]),
        )
        acc = _Accumulator(data)
        for n, m in enumerate(reader.messages()):
            acc.add(m, on_image)
            if progress is not None and n % 2000 == 0:
                progress(n)
        acc.finish()
    return data


class _Accumulator:
    def __init__(self, data: SessionData) -> None:
        self.data = data
        self.rows: dict[str, list] = defaultdict(list)
        self.counts: dict[str, int] = defaultdict(int)
        self.pinky: dict[str, bool] = {}
        self.stats_rows: list[tuple[int, dict[str, int], int]] = []

    def add(self, m: LoggedMessage, on_image: ImageCallback | None) -> None:
        topic = m.topic
        self.counts[topic] += 1
        cam = topics.camera_name(topic)
        if cam is not None and topic.endswith("/image"):
            msg = m.msg
            fmt = getattr(msg, "format", "") or getattr(msg, "encoding", "")
            stamp = msg.timestamp.ToNanoseconds() if msg.HasField("timestamp") else 0
            self.rows[topic].append((m.log_time_ns, stamp, fmt))
            if on_image is not None:
                on_image(cam, m)
        elif topic in (topics.VR_LEFT_HAND, topics.VR_RIGHT_HAND):
            self._hand(topic, m)
        elif topic in (topics.ROBOT_ARM_STATE, topics.ROBOT_HAND_STATE):
            s = m.msg
            self.rows[topic].append((m.log_time_ns, tuple(s.names), list(s.position), list(s.velocity), s.tick))
        elif topic in (topics.ROBOT_ARM_COMMAND, topics.ROBOT_HAND_COMMAND):
            c = m.msg
            self.rows[topic].append((m.log_time_ns, tuple(c.names), list(c.position),
                                     (c.recv_mono_ns, c.parsed_mono_ns, c.retargeted_mono_ns, c.sent_mono_ns),
                                     c.reply in ("", "OK")))
        elif topic in (topics.RETARGET_ARM, topics.RETARGET_HAND):
            self.rows[(topic, m.file)].append((m.log_time_ns, m.msg))  # type: ignore[index]
        elif topic == topics.SESSION_EVENTS:
            e = m.msg
            kind = pb.SessionEvent.Kind.Name(e.kind) if e.kind in pb.SessionEvent.Kind.values() else str(e.kind)
            self.data.events.append(Event(m.log_time_ns, kind, e.text, e.source))
        elif topic == topics.CAPTURE_STATS:
            s = m.msg
            self.stats_rows.append((m.log_time_ns, {c.name: c.value for c in s.counters}, s.queue_depth))
        elif topic == topics.TF_STATIC:
            for tf in m.msg.transforms:
                if tf.parent_frame_id == "base" and tf.child_frame_id == "vr":
                    q = tf.rotation
                    self.data.R_cal = quat_xyzw_to_matrix(np.array([q.x, q.y, q.z, q.w]))
                    self.data.t_cal_m = np.array([tf.translation.x, tf.translation.y, tf.translation.z])

    def _hand(self, topic: str, m: LoggedMessage) -> None:
        h = m.msg
        side = "left" if topic == topics.VR_LEFT_HAND else "right"
        self.pinky[side] = self.pinky.get(side, False) or h.pinky_shifted
        pose = None
        if h.has_wrist and len(h.landmarks) == 63:
            w = h.wrist
            pose = ((w.x, w.y, w.z), (w.qx, w.qy, w.qz, w.qw), list(h.landmarks))
        dev = h.device.time_ns if h.device.present else 0
        self.rows[topic].append((m.log_time_ns, h.recv_mono_ns, h.parsed_mono_ns, dev, pose))

    def finish(self) -> None:
        d = self.data
        d.counts = dict(self.counts)
        for side, topic in topics.HAND_TOPICS.items():
            rows = self.rows.pop(topic, [])
            if not rows:
                continue
            posed = [r for r in rows if r[4] is not None]
            d.hands[side] = HandSeries(
                side=side,
                t_ns=np.array([r[0] for r in rows], np.int64),
                recv_mono_ns=np.array([r[1] for r in rows], np.int64),
                parsed_mono_ns=np.array([r[2] for r in rows], np.int64),
                device_time_ns=np.array([r[3] for r in rows], np.int64),
                t_pose_ns=np.array([r[0] for r in posed], np.int64),
                p_wrist_unity_m=np.array([r[4][0] for r in posed], float).reshape(-1, 3),
                q_wrist_xyzw=np.array([r[4][1] for r in posed], float).reshape(-1, 4),
                p_local_unity_m=np.array([r[4][2] for r in posed], float).reshape(-1, 21, 3),
                pinky_shifted=self.pinky.get(side, False),
            )
        for group, topic in (("arm", topics.ROBOT_ARM_STATE), ("hand", topics.ROBOT_HAND_STATE)):
            rows = self.rows.pop(topic, [])
            if rows:
                names = _names_of(rows, 1, self.data.robot)
                d.joints[group] = JointSeries(
                    t_ns=np.array([r[0] for r in rows], np.int64), names=names,
                    position=_by_name(rows, 1, 2, names), velocity=_by_name(rows, 1, 3, names),
                    tick=np.array([r[4] for r in rows], np.int64),
                )
        for group, topic in (("arm", topics.ROBOT_ARM_COMMAND), ("hand", topics.ROBOT_HAND_COMMAND)):
            rows = self.rows.pop(topic, [])
            if rows:
                names = _names_of(rows, 1, self.data.robot)
                d.commands[group] = CommandSeries(
                    t_ns=np.array([r[0] for r in rows], np.int64), names=names,
                    position=_by_name(rows, 1, 2, names),
                    stage_mono_ns=np.array([r[3] for r in rows], np.int64).reshape(-1, 4),
                    rejected=sum(1 for r in rows if not r[4]),
                )
        for key in sorted((k for k in self.rows if isinstance(k, tuple)), key=lambda k: (k[0], str(k[1]))):
            d.retarget.append(_retarget_series(key[0], key[1], self.rows[key], d.robot))
        for topic in sorted(k for k in self.rows if isinstance(k, str) and k.endswith("/image")):
            rows = self.rows[topic]
            d.cameras[topics.camera_name(topic) or topic] = CameraSeries(
                name=topics.camera_name(topic) or topic,
                t_ns=np.array([r[0] for r in rows], np.int64),
                stamp_ns=np.array([r[1] for r in rows], np.int64),
                format=rows[0][2] if rows else "",
            )
        if self.stats_rows:
            names = sorted({k for _, c, _ in self.stats_rows for k in c})
            d.stats_t_ns = np.array([t for t, _, _ in self.stats_rows], np.int64)
            d.stats = {k: np.array([c.get(k, 0) for _, c, _ in self.stats_rows], np.int64) for k in names}
            d.stats["recorder/queue_depth"] = np.array([q for _, _, q in self.stats_rows], np.int64)


def _names_of(rows: list, col: int, robot: Robot | None) -> tuple[str, ...]:
    """Joint names in the embodiment's order first (arm joints, then the end effector's)."""
    seen: dict[str, None] = {}
    for r in rows:
        for n in r[col]:
            seen.setdefault(n, None)
    order = {n: i for i, n in enumerate(robot.joint_names if robot is not None else ())}
    return tuple(sorted(seen, key=lambda n: (order.get(n, len(order)), n)))


def _by_name(rows: list, names_col: int, values_col: int, names: tuple[str, ...]) -> np.ndarray:
    """(N, J) array mapped by joint name (messages carry parallel arrays; never trust the index)."""
    out = np.full((len(rows), len(names)), np.nan)
    col = {n: j for j, n in enumerate(names)}
    for i, r in enumerate(rows):
        values = r[values_col]
        for n, v in zip(r[names_col], values, strict=False):
            out[i, col[n]] = v
    return out


_ARM_METRICS = {
    "position_error_mm": "position_error_mm",
    "orientation_error_deg": "orientation_error_deg",
    "manipulability": "manipulability",
    "objective": "objective",
    "limit_hits": "limit_hits",
    "branch": "branch",
    "clamped": "clamped",
}
_HAND_METRICS = {
    "fingertip_error_mm": "fingertip_error_mm",
    "objective": "objective",
    "evaluations": "evaluations",
    "projected_pairs": "projected_pairs",
    "limit_hits": "limit_hits",
}
PINCH_FINGERS = ("index", "middle", "ring", "little")


def _retarget_series(topic: str, file: Path, rows: list, robot: Robot | None = None) -> RetargetSeries:
    msgs = [m for _, m in rows]
    names = _names_of([(tuple(m.names),) for m in msgs], 0, robot)
    fields = _ARM_METRICS if topic == topics.RETARGET_ARM else _HAND_METRICS
    metrics = {k: np.array([float(getattr(m, f)) for m in msgs]) for k, f in fields.items()}
    metrics["compute_ms"] = np.array([m.compute_ns / 1e6 for m in msgs])
    if topic == topics.RETARGET_HAND:
        for i, finger in enumerate(PINCH_FINGERS):
            metrics[f"pinch_error_mm/{finger}"] = np.array(
                [m.pinch_error_mm[i] if len(m.pinch_error_mm) > i else np.nan for m in msgs])
    return RetargetSeries(
        topic=topic, file=file, t_ns=np.array([t for t, _ in rows], np.int64), names=names,
        position=_by_name([(tuple(m.names), list(m.position)) for m in msgs], 0, 1, names),
        hold=np.array([m.hold for m in msgs], np.int64), metrics=metrics,
    )


def joint_limits(names: Iterable[str], robot: Robot | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower rad, upper rad, max velocity rad/s) per name from the embodiment's URDF limits; NaN
    when unknown."""
    table: dict[str, tuple[float, float, float]] = {}
    if robot is not None:
        for urdf in (robot.arm_urdf, *([robot.ee_urdf] if robot.ee_urdf else [])):
            for n, j in urdf.joints.items():
                if j.kind in ("revolute", "prismatic", "continuous"):
                    table[n] = (float(j.lower), float(j.upper), float(j.velocity) if j.velocity else np.nan)
    rows = [table.get(n, (np.nan, np.nan, np.nan)) for n in names]
    arr = np.array(rows, float).reshape(-1, 3)
    return arr[:, 0], arr[:, 1], arr[:, 2]
