"""`levr view`: a session (and its derived files) as one Rerun recording on the log-time timeline.

Entity layout (what the blueprint shows and what tests read back):
- /base/hands/<side>/{landmarks,bones,wrist}   operator hands in the robot base frame (z up)
- /vr_raw/hands/<side>/{landmarks,bones,wrist} the same hands in Unity, z mirrored (y up)
- /robot/…, /robot_commanded/…                 the URDF, measured and (ghosted) commanded
- /cameras/<name>                              camera frames as logged
- /plots/…                                     joints with limits, retarget diagnostics, counters
- /events                                      session events as text-log markers
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from levr_log import ui
from levr_log.errors import UserError
from levr_log.log import LoggedMessage, SessionReader, topics
from levr_log.viz import geometry as G
from levr_log.viz import rerun_robot as R
from levr_log.viz.data import (
    CommandSeries,
    JointSeries,
    RetargetSeries,
    SessionData,
    joint_limits,
    load_session,
)
from levr_log.viz.images import media_type, raw_to_array
from levr_log.viz.timeseries import decimate_indices

# Rerun's own MCAP loader names its timeline this way; using the same name lets a viewer show a
# levr recording next to `rerun session.mcap` on one timeline.
TIMELINE = "message_log_time"
APP_ID = "levr"
HAND_RGB = {"right": (240, 120, 40), "left": (60, 150, 240)}
_LEVEL = {"ERROR": "ERROR", "FAILURE": "WARN", "TRACKING_LOST": "WARN", "CLIENT_DISCONNECTED": "WARN"}


@dataclass
class ViewSummary:
    files: tuple[Path, ...]
    duration_s: float
    hand_frames: dict[str, int] = field(default_factory=dict)
    robot_poses: dict[str, int] = field(default_factory=dict)  # "measured"/"commanded" → poses per joint
    images: dict[str, int] = field(default_factory=dict)
    plot_series: int = 0
    events: int = 0
    calibration: str = "reference M (no /tf_static base→vr)"
    output: str = ""


def _ts(t_ns: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, timestamp=np.asarray(t_ns, np.int64).astype("datetime64[ns]"))


def view(
    paths: Iterable[str | os.PathLike[str]],
    *,
    save: Path | None = None,
    spawn: bool = False,
    serve: bool = False,
    pose_hz: float = 30.0,
) -> ViewSummary:
    """Build the recording and send it to the chosen sink (exactly one of save/spawn/serve)."""
    paths = [Path(p) for p in paths]
    if sum((save is not None, spawn, serve)) != 1:
        raise UserError("choose exactly one of --save OUT.rrd, --spawn or --serve")
    if pose_hz <= 0:
        raise UserError(f"--pose-hz must be positive, got {pose_hz}")
    if spawn and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        # Rerun would wait for a viewer that cannot open a window, with no error.
        raise UserError("there is no display to open a viewer on (DISPLAY is not set); use --save OUT.rrd or --serve")
    with SessionReader(paths) as reader:  # validate every input before creating any output
        cameras = sorted({c for t in reader.topics if t.endswith("/image") and (c := topics.camera_name(t))})
        total = sum(f.message_count for f in reader.files)
    rec = rr.RecordingStream(APP_ID, recording_id=_recording_id(paths))
    blueprint = _blueprint(cameras)
    if save is not None:
        if save.suffix != ".rrd":
            raise UserError(f"{save}: the output of --save must end in .rrd")
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(save, default_blueprint=blueprint)
        where = str(save)
    elif spawn:
        rec.spawn(default_blueprint=blueprint)
        where = "a spawned Rerun viewer"
    else:
        url = rec.serve_grpc(default_blueprint=blueprint)
        rr.serve_web_viewer(connect_to=url, open_browser=False)
        where = f"{url} (web viewer on http://localhost:9090)"
    try:
        with ui.progress() as bar:
            task = bar.add_task("reading session", total=total)
            summary = _log_all(rec, paths, pose_hz, lambda n: bar.update(task, completed=n))
            bar.update(task, completed=total)
    finally:
        rec.flush()
    summary.output = where
    if save is not None:
        rec.disconnect()
    return summary


def keep_serving() -> None:
    """Block while the gRPC/web servers of `--serve` run (they live as long as this process)."""
    while True:
        time.sleep(1.0)


def _recording_id(paths: list[Path]) -> str:
    # Same input files → same recording id, so a re-run replaces rather than duplicates in a viewer.
    h = hashlib.sha256()
    for p in paths:
        st = p.stat() if p.exists() else None
        h.update(f"{p.name}:{st.st_size if st else 0}:{st.st_mtime_ns if st else 0}".encode())
    return h.hexdigest()[:32]


def _log_all(rec: rr.RecordingStream, paths: list[Path], pose_hz: float, progress) -> ViewSummary:
    rec.log("base", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("vr_raw", rr.ViewCoordinates.RUB, static=True)
    images: dict[str, int] = {}

    def on_image(camera: str, m: LoggedMessage) -> None:
        rec.set_time(TIMELINE, timestamp=np.datetime64(m.log_time_ns, "ns"))
        rec.log(f"cameras/{camera}", _image(m))
        images[camera] = images.get(camera, 0) + 1

    data = load_session(paths, on_image=on_image, progress=progress)
    rec.reset_time()
    summary = ViewSummary(files=data.paths, duration_s=data.duration_s, images=images)
    A, t = G.T_base_vr(data.R_cal, data.t_cal_m)
    if data.R_cal is not None:
        summary.calibration = "/tf_static base←vr"
    for side, hand in data.hands.items():
        summary.hand_frames[side] = _log_hand(rec, side, hand, A, t)
    summary.robot_poses = _log_robot(rec, data, pose_hz)
    summary.plot_series = _log_joint_plots(rec, data) + _log_retarget(rec, data) + _log_stats(rec, data)
    summary.events = _log_events(rec, data)
    return summary


def _image(m: LoggedMessage):
    msg = m.msg
    if m.schema_name.endswith("CompressedImage"):
        return rr.EncodedImage(contents=msg.data, media_type=media_type(msg.format))
    arr = raw_to_array(msg)
    if arr is None:
        return rr.TextLog(f"raw image encoding {msg.encoding!r} is not shown", level="WARN")
    return rr.Image(arr)


def _log_hand(rec: rr.RecordingStream, side: str, hand, A: np.ndarray, t_m: np.ndarray) -> int:
    n = len(hand.t_pose_ns)
    if n == 0:
        return 0
    R_unity = G.quat_xyzw_to_matrix(hand.q_wrist_xyzw)
    p_world = G.landmarks_world_unity(hand.p_wrist_unity_m, R_unity, hand.p_local_unity_m)
    strips = G.skeleton_strips(hand.pinky_shifted)
    color = HAND_RGB.get(side, (200, 200, 200))
    frames = {
        "base": (G.points_to_base(p_world, A, t_m), G.points_to_base(hand.p_wrist_unity_m, A, t_m),
                 G.rotations_to_base(R_unity, A)),
        "vr_raw": (G.points_to_rub(p_world), G.points_to_rub(hand.p_wrist_unity_m), G.rotations_to_rub(R_unity)),
    }
    time = [_ts(hand.t_pose_ns)]
    for root, (pts, p_wrist, R_wrist) in frames.items():
        base = f"{root}/hands/{side}"
        rec.log(f"{base}/landmarks", rr.Points3D.from_fields(radii=[0.004], colors=[color]), static=True)
        rr.send_columns(f"{base}/landmarks", indexes=time,
                        columns=rr.Points3D.columns(positions=pts.reshape(-1, 3)).partition([21] * n), recording=rec)
        rec.log(f"{base}/bones", rr.LineStrips3D.from_fields(radii=[0.0015], colors=[color]), static=True)
        bone_strips = [pts[i, list(chain)] for i in range(n) for chain in strips]
        rr.send_columns(f"{base}/bones", indexes=time,
                        columns=rr.LineStrips3D.columns(strips=bone_strips).partition([len(strips)] * n),
                        recording=rec)
        rec.log(f"{base}/wrist", rr.TransformAxes3D(0.05), static=True)
        rr.send_columns(f"{base}/wrist", indexes=time,
                        columns=rr.Transform3D.columns(translation=p_wrist, mat3x3=R_wrist), recording=rec)
    return n


def _command_source(data: SessionData, group: str) -> tuple[np.ndarray, tuple[str, ...], np.ndarray] | None:
    """What the ghost shows: the command actually sent, else the (latest file's) retarget output."""
    c: CommandSeries | None = data.commands.get(group)
    if c is not None:
        return c.t_ns, c.names, c.position
    topic = topics.RETARGET_ARM if group == "arm" else topics.RETARGET_HAND
    series = [r for r in data.retarget if r.topic == topic]
    if series:
        r = series[-1]
        return r.t_ns, r.names, r.position
    return None


def _log_robot(rec: rr.RecordingStream, data: SessionData, pose_hz: float) -> dict[str, int]:
    robot = data.robot
    home = {**dict(zip(robot.arm_joints, robot.home_arm, strict=True)),
            **dict(zip(robot.ee_joints, robot.home_ee, strict=True))}
    import tempfile

    tmp = tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False)  # Rerun's loader reads a file
    with tmp:
        tmp.write(robot.urdf_text())
    urdf = Path(tmp.name)
    out: dict[str, int] = {}
    for copy in (R.MEASURED, R.COMMANDED):
        tree = R.log_robot_model(rec, urdf, copy, parent_frame="tf#/base")
        driven: set[str] = set()
        poses = 0
        for group in ("arm", "hand"):
            if copy is R.MEASURED:
                js: JointSeries | None = data.joints.get(group)
                src = None if js is None else (js.t_ns, js.names, js.position)
            else:
                src = _command_source(data, group)
            if src is None:
                continue
            t_ns, names, q = src
            idx = decimate_indices(t_ns, pose_hz)
            if R.send_joint_columns(rec, tree, copy, TIMELINE, t_ns[idx], names, q[idx]):
                driven.update(n for n in names if tree.get_joint_by_name(n) is not None)
                poses = max(poses, len(idx))
        R.hold_undriven(rec, tree, copy, driven, home)
        out[copy.frame_prefix.rstrip("/")] = poses
    urdf.unlink(missing_ok=True)
    return out


def _scalars(rec: rr.RecordingStream, entity: str, t_ns: np.ndarray, values: np.ndarray, name: str,
             color: tuple[int, int, int] | None = None, points: bool = False) -> int:
    ok = np.isfinite(values)
    if not ok.any():
        return 0
    style = (rr.SeriesPoints(names=[name], colors=[color] if color else None, marker_sizes=[3.0]) if points
             else rr.SeriesLines(names=[name], colors=[color] if color else None))
    rec.log(entity, style, static=True)
    rr.send_columns(entity, indexes=[_ts(t_ns[ok])], columns=rr.Scalars.columns(scalars=values[ok]), recording=rec)
    return 1


def _limit_lines(rec: rr.RecordingStream, entity: str, t0: int, t1: int, lo: float, hi: float) -> int:
    n = 0
    for tag, v in (("lower", lo), ("upper", hi)):
        if np.isfinite(v):
            n += _scalars(rec, f"{entity}/{tag}_limit", np.array([t0, t1]), np.array([v, v]), f"{tag} limit",
                          (150, 150, 150))
    return n


def _log_joint_plots(rec: rr.RecordingStream, data: SessionData) -> int:
    n = 0
    t0, t1 = data.start_ns, data.end_ns
    for group, js in data.joints.items():
        lo, hi, vmax = joint_limits(js.names, data.robot)
        for k, name in enumerate(js.names):
            pos = f"plots/{group}/position/{name}"
            n += _scalars(rec, pos, js.t_ns, js.position[:, k], "measured", (40, 160, 90))
            n += _limit_lines(rec, pos, t0, t1, lo[k], hi[k])
            vel = f"plots/{group}/velocity/{name}"
            n += _scalars(rec, vel, js.t_ns, js.velocity[:, k], "measured", (40, 160, 90))
            n += _limit_lines(rec, vel, t0, t1, -vmax[k], vmax[k])
    for group in ("arm", "hand"):
        src = _command_source(data, group)
        if src is None:
            continue
        t_ns, names, q = src
        for k, name in enumerate(names):
            n += _scalars(rec, f"plots/{group}/position/{name}/commanded", t_ns, q[:, k], "commanded", (110, 180, 255))
    return n


def _retarget_root(r: RetargetSeries, data: SessionData) -> str:
    branch = "arm" if r.topic == topics.RETARGET_ARM else "hand"
    if r.file == data.paths[0]:
        return f"plots/retarget/{branch}"
    return f"plots/retarget/{rr.escape_entity_path_part(r.file.stem)}/{branch}"


def _log_retarget(rec: rr.RecordingStream, data: SessionData) -> int:
    n = 0
    for r in data.retarget:
        root = _retarget_root(r, data)
        for metric, values in r.metrics.items():
            if np.all(values == 0) and metric not in ("position_error_mm", "fingertip_error_mm"):
                continue  # a diagnostic the producer did not fill in
            n += _scalars(rec, f"{root}/{metric}", r.t_ns, values, metric)
        n += _scalars(rec, f"{root}/hold", r.t_ns, r.hold.astype(float), "hold reason (0 = none)", (220, 60, 60),
                      points=True)
    return n


def _log_stats(rec: rr.RecordingStream, data: SessionData) -> int:
    n = 0
    for name, values in data.stats.items():
        n += _scalars(rec, f"plots/capture/{name}", data.stats_t_ns, values.astype(float), name)
    return n


def _log_events(rec: rr.RecordingStream, data: SessionData) -> int:
    for e in data.events:
        rec.set_time(TIMELINE, timestamp=np.datetime64(e.t_ns, "ns"))
        text = e.kind + (f": {e.text}" if e.text else "") + (f" [{e.source}]" if e.source else "")
        rec.log("events", rr.TextLog(text, level=_LEVEL.get(e.kind, "INFO")))
    rec.reset_time()
    return len(data.events)


def _blueprint(cameras: list[str]) -> rrb.Blueprint:
    robot = ["/robot/**", "/robot_commanded/**", "- /robot/**/collision_geometries/**",
             "- /robot_commanded/**/collision_geometries/**"]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="robot base frame", origin="/base", contents=["/base/**", *robot]),
                rrb.Spatial3DView(name="hands, Unity (z mirrored)", origin="/vr_raw"),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.Horizontal(*[rrb.Spatial2DView(name=c, origin=f"/cameras/{c}") for c in cameras])
                if cameras else rrb.TextLogView(name="no cameras", origin="/cameras"),
                rrb.Tabs(
                    rrb.TimeSeriesView(name="arm position", origin="/plots/arm/position"),
                    rrb.TimeSeriesView(name="arm velocity", origin="/plots/arm/velocity"),
                    rrb.TimeSeriesView(name="hand position", origin="/plots/hand/position"),
                    rrb.TimeSeriesView(name="retarget", origin="/plots/retarget"),
                    rrb.TimeSeriesView(name="capture", origin="/plots/capture"),
                ),
                rrb.TextLogView(name="events", origin="/events"),
                row_shares=[2, 2, 1],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )
