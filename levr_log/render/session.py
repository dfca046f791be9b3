"""`levr render`: camera frames of a simulated session, drawn from its logged sim state.

A sim session holds the whole scene state (`/sim/state`, every control tick by default) with both
clocks; frames are a derived product like retargeting outputs: `<stem>.cameras.mcap` holds
`/camera/<name>/image` (lossless RawImage) and `/camera/<name>/calibration` for each view, each
frame at the host time of its simulated instant (see `timeline.py`), so the file merges with the
session on one timeline and the export puts it on its grid. Same session + same views → same bytes
(deterministic writer, no timing in the file). The session is read once, streaming: memory does not
grow with its length.

A state missing from the log (the server dropped samples a slow reader did not take) is
interpolated from its neighbours when they are at most `MAX_GAP_NS` apart (joints linearly, free
and ball joints' quaternions renormalised) and counted; a longer hole leaves its frames out —
counted too, and the export then refuses the episode rather than inventing pictures.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from levr_log import __version__
from levr_log.batch.engine import publish
from levr_log.errors import UserError
from levr_log.log import LogFile, SessionWriter, topics
from levr_log.log.images import RAW, image_message
from levr_log.log.metadata import DERIVED_METADATA, RENDER_METADATA, SCENE_ATTACHMENT, file_sha256
from levr_log.render.renderer import SceneRenderer, load_scene
from levr_log.render.timeline import NS, frame_sim_ns, interp_ns
from levr_log.render.views import View, parse_view, scene_views

if TYPE_CHECKING:
    from levr_log.batch import Engine

MAX_GAP_NS = 50_000_000
_PROGRESS_EVERY = 16


class RenderInputError(UserError):
    """A session that cannot be rendered (no sim state, another scene, bad views)."""


@dataclass
class RenderResult:
    source: Path
    output: Path
    views: list[View]
    frames: dict[str, int]
    interpolated: int
    skipped: int
    sim_span_s: float
    wall_s: float
    cpu_s: float
    notes: list[str] = field(default_factory=list)


def session_views(source: str | os.PathLike[str]) -> list[View]:
    """The views a session asked for when it was recorded (`--sim-cameras`, `--camera x=sim:...`),
    else the scene's three cameras."""
    with LogFile(source) as lf:
        record = lf.metadata().get(RENDER_METADATA, {})
    specs = json.loads(record.get("views", "[]"))
    return [parse_view(s) for s in specs] if specs else scene_views()


def session_scene(lf: LogFile) -> str:
    """The MJCF the session's sim server ran (its attachment), else levr's embedded scene."""
    data = lf.attachment(SCENE_ATTACHMENT)
    if data is not None:
        return data.decode("utf-8")
    from levr_log.models.paths import model_path

    return model_path("scene.xml").read_text()


def output_path(source: Path, out_dir: Path | None = None) -> Path:
    return (out_dir or source.parent) / f"{source.stem}.cameras.mcap"


def check_renderable(source: str | os.PathLike[str]) -> int:
    """Number of sim-state samples of a session that can be rendered; else a RenderInputError."""
    with LogFile(source) as lf:
        counts = {c.topic: c.count for c in lf.channels}
        derived = DERIVED_METADATA in lf.metadata()
    n = counts.get(topics.SIM_STATE, 0)
    if n == 0:
        hint = ("it is a derived file — render the session it was made from" if derived else
                "record it from a sim robot server with --sim-cameras (real cameras are recorded as they are)")
        raise RenderInputError(f"{source}: has no {topics.SIM_STATE} to render from; {hint}")
    return n


class _QposInterpolator:
    """Linear interpolation of a scene's qpos that keeps free/ball joint quaternions unit length."""

    def __init__(self, model: mujoco.MjModel) -> None:
        quats = []
        for j in range(model.njnt):
            adr = int(model.jnt_qposadr[j])
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                quats.append(adr + 3)
            elif model.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
                quats.append(adr)
        self.quats = quats

    def __call__(self, q0: np.ndarray, q1: np.ndarray, f: float) -> np.ndarray:
        q = q0 + (q1 - q0) * f
        for a in self.quats:
            b0, b1 = q0[a:a + 4], q1[a:a + 4]
            if float(b0 @ b1) < 0.0:  # the short way round
                b1 = -b1
            w = b0 + (b1 - b0) * f
            q[a:a + 4] = w / np.linalg.norm(w)
        return q


def render_session(
    source: str | os.PathLike[str],
    views: Sequence[View] | None = None,
    out_path: str | os.PathLike[str] | None = None,
    progress: Callable[[int], None] | None = None,
) -> RenderResult:
    """Render every view of `source` into `out_path` (default `<stem>.cameras.mcap` beside it)."""
    src = Path(source)
    out = Path(out_path) if out_path is not None else output_path(src)
    if out.resolve() == src.resolve():
        raise RenderInputError(f"{out}: refusing to overwrite the source session with its frames")
    check_renderable(src)
    views = list(views) if views else session_views(src)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with LogFile(src) as lf:
        xml = session_scene(lf)
        model = load_scene(xml, views, where=f"{src}: {SCENE_ATTACHMENT}")
        period_ns = int(round(model.opt.timestep * NS))
        renderer = SceneRenderer(model, views)
        lerp = _QposInterpolator(model)
        meta = {DERIVED_METADATA: {
            "kind": "cameras", "levr_version": __version__, "source_file": src.name,
            "source_sha256": file_sha256(src), "views": json.dumps([v.spec() for v in views]),
            "scene_sha256": _sha256(xml.encode()),
        }}
        frames = dict.fromkeys((v.name for v in views), 0)
        by_fps: dict[float, list[View]] = {}
        for v in views:
            by_fps.setdefault(v.fps, []).append(v)
        next_k = dict.fromkeys(by_fps, -1)  # -1: not placed yet (set from the first sample)
        interpolated = skipped = 0
        tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")  # per process: a retried task never shares it
        prev: tuple[int, int, np.ndarray] | None = None
        first_sim = last_sim = None
        pending = 0
        try:
            with SessionWriter(tmp, metadata=meta, live=False) as w:
                for m in lf.messages([topics.SIM_STATE]):
                    s = m.msg
                    sim, host = int(s.sim_time_ns), int(m.publish_time_ns)
                    if prev is not None:
                        if sim <= prev[0]:
                            continue  # a repeated sample adds nothing (timeline.py does the same)
                        host = max(host, prev[1])
                    qpos = np.asarray(s.qpos, dtype=float)
                    if first_sim is None:
                        first_sim = sim
                        for fps in by_fps:
                            next_k[fps] = _first_k(sim, fps, period_ns)
                        for v in views:
                            cal = renderer.calibration(v)
                            cal.timestamp.FromNanoseconds(host)
                            w.write(topics.camera_calibration(v.name), cal, host)
                    last_sim = sim
                    due = []
                    for fps, k in next_k.items():
                        while (t := int(frame_sim_ns(np.array([k]), fps, period_ns)[0])) <= sim:
                            due.append((t, fps))
                            k += 1
                        next_k[fps] = k
                    for t, fps in sorted(due):
                        if t == sim:
                            q, h = qpos, host
                        elif prev is not None and sim - prev[0] <= MAX_GAP_NS:
                            q = lerp(prev[2], qpos, (t - prev[0]) / (sim - prev[0]))
                            h = int(interp_ns(np.array([t]), np.array([prev[0], sim]), np.array([prev[1], host]))[0])
                            interpolated += 1
                        else:
                            skipped += len(by_fps[fps])
                            continue
                        images = renderer.render(q, by_fps[fps])
                        for v in by_fps[fps]:
                            w.write(topics.camera_image(v.name), image_message(v.name, images[v.name], h, RAW), h)
                            frames[v.name] += 1
                        pending += len(by_fps[fps])
                    if progress is not None and pending >= _PROGRESS_EVERY:
                        progress(pending)
                        pending = 0
                    prev = (sim, host, qpos)
                meta[DERIVED_METADATA].update(frames=json.dumps(frames, sort_keys=True),
                                              interpolated_frames=str(interpolated), skipped_frames=str(skipped))
                w.add_metadata(DERIVED_METADATA, meta[DERIVED_METADATA])
            if progress is not None and pending:
                progress(pending)
            publish(tmp, out)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        finally:
            renderer.close()
    notes = []
    if interpolated:
        notes.append(f"{interpolated} frame instants had no logged state and were interpolated (gaps ≤ "
                     f"{MAX_GAP_NS // 1_000_000} ms)")
    if skipped:
        notes.append(f"{skipped} frames fell in longer holes of the sim state and were left out")
    span = 0.0 if first_sim is None else (last_sim - first_sim) / NS
    return RenderResult(src, out, views, frames, interpolated, skipped, span,
                        time.perf_counter() - wall0, time.process_time() - cpu0, notes)


def expected_frames(source: str | os.PathLike[str], views: Sequence[View]) -> int:
    """How many frames `render_session` will draw (for progress bars), from the summary alone."""
    with LogFile(source) as lf:
        span_s = (lf.end_ns - lf.start_ns) / NS
    return int(sum(v.fps * span_s for v in views)) + len(views)


def _first_k(sim_ns: int, fps: float, period_ns: int) -> int:
    """The first frame index whose instant is at or after `sim_ns`."""
    k = max(int(np.floor(sim_ns * fps / NS)) - 1, 0)
    while int(frame_sim_ns(np.array([k]), fps, period_ns)[0]) < sim_ns:
        k += 1
    return k


def _sha256(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class Job:
    source: Path
    views: tuple[View, ...]
    output: Path
    frames: int = 0  # expected frames (the progress units)


def split_derived(paths: Sequence[str | os.PathLike[str]]) -> tuple[list[Path], list[Path]]:
    """(sessions, derived files) of the inputs: `levr render demos/*.mcap` run a second time matches the
    cameras files the first run wrote, which are outputs, not sessions to draw."""
    sessions, derived = [], []
    for p in map(Path, paths):
        if p.is_file():
            with LogFile(p) as lf:
                if DERIVED_METADATA in lf.metadata():
                    derived.append(p)
                    continue
        sessions.append(p)
    return sessions, derived


def plan(sessions: Sequence[str | os.PathLike[str]], views: Sequence[View] | None = None,
         out_dir: str | os.PathLike[str] | None = None) -> tuple[list[Job], int]:
    """Jobs for every session, all checked before anything is drawn; and the expected frame count."""
    if not sessions:
        raise RenderInputError("no session files were given")
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        if out.exists() and not out.is_dir():
            raise RenderInputError(f"{out}: --out must be a directory")
        out.mkdir(parents=True, exist_ok=True)
    jobs, total = [], 0
    for source in map(Path, sessions):
        check_renderable(source)
        vs = tuple(views) if views else tuple(session_views(source))
        n = expected_frames(source, vs)
        jobs.append(Job(source, vs, output_path(source, out), n))
        total += n
    outs = [j.output.resolve() for j in jobs]
    if len(set(outs)) != len(outs):
        raise RenderInputError("two sessions would write the same output file; give them distinct names")
    return jobs, total


def _job_task(job: Job, progress: Callable[[int], None]) -> RenderResult:
    return render_session(job.source, job.views, job.output, progress)


def render_many(jobs: Sequence[Job], workers: int = 1, progress: Callable[[int], None] | None = None,
                engine: Engine | None = None) -> list[RenderResult]:
    """Run jobs on `engine` (default: this machine, `workers` spawned processes; one: in order, per-frame
    progress)."""
    from levr_log.batch import Task, map_on

    tasks = [Task(_job_task, j, str(j.source), j.frames) for j in jobs]
    return map_on(engine, tasks, progress, workers)


def render_to_file(session: Path, out: Path) -> Path:
    """The session's frames, with the views it was recorded with, at `out` (reused if complete:
    `render_session` renames only a finished file). What export runs for a sim session without
    a `--cameras` file."""
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    render_session(session, None, out)
    return out
