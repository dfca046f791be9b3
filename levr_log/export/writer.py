"""Writing one shard (one session's episodes) with LeRobot's own writer.

`LeRobotDataset.create(…, streaming_encoding=True)` → `add_frame` per tick → `save_episode` per
episode → `finalize`. Frames go straight to LeRobot's per-camera streaming encoders (no PNG round
trip). That encoder *drops* a frame when its queue stays full for 0.1 s — fine for a live
recorder, wrong for an offline export that can always wait — so the feeder waits for queue room
before every frame; the final validation still counts every video's frames.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from levr_log.export.frames import iter_tick_frames
from levr_log.export.plan import EpisodePlan
from levr_log.export.presets import Preset


@dataclass(frozen=True)
class Encoding:
    """Video encoding of every camera (chosen by benchmarks/b4_export.py; see README)."""

    vcodec: str = "h264"
    crf: int = 23
    preset: str | int | None = None  # None: "ultrafast" for h264/hevc, LeRobot's default otherwise
    gop: int = 10  # ≤ 9 extra frames to decode for a random item: as fast as LeRobot's 2, 4× smaller
    queue_frames: int = 64  # per camera, ≈ 15 MB at 320×240
    encoder_threads: int = 1  # fixed, not "auto": x264's output depends on its thread count

    @property
    def codec_preset(self) -> str | int | None:
        if self.preset is None and self.vcodec in ("h264", "hevc"):
            return "ultrafast"
        return self.preset

    def as_dict(self) -> dict:
        return {**asdict(self), "preset": self.codec_preset}

    def rgb_encoder(self):
        from lerobot.configs import RGBEncoderConfig

        from levr_log.errors import UserError

        try:
            return RGBEncoderConfig(vcodec=self.vcodec, crf=self.crf, preset=self.codec_preset, g=self.gop)
        except ValueError as e:
            raise UserError(f"video encoding {self.vcodec} (crf {self.crf}) is not usable here: {e}") from None


@dataclass(frozen=True)
class CameraSource:
    topic: str
    shape: tuple[int, int]
    file: Path  # the session, or the derived cameras file (`levr render`) holding the frames


@dataclass
class ShardJob:
    """Everything a worker process needs to write one shard; picklable."""

    index: int
    session: Path
    root: Path
    repo_id: str
    preset: Preset
    features: dict
    sides: tuple[str, ...]
    fps: int
    episodes: list[tuple[EpisodePlan, str]]  # (plan, task)
    cameras: dict[str, CameraSource]
    encoding: Encoding = field(default_factory=Encoding)
    decode_threads: int = 2

    @property
    def frames(self) -> int:
        return sum(p.n for p, _ in self.episodes)


ProgressFn = Callable[[str, int, int], None]  # (what, done, total)


def write_shard(job: ShardJob, progress: ProgressFn | None = None) -> dict:
    """Write the shard's episodes into a new LeRobot dataset at `job.root` and finalize it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from levr_log.export.image_stats import exact_uint8_image_stats

    quiet_codecs()
    preset = job.preset
    t0, c0 = time.perf_counter(), time.process_time()
    with exact_uint8_image_stats():
        ds = LeRobotDataset.create(
            repo_id=job.repo_id, fps=job.fps, features=job.features, root=job.root,
            robot_type=preset.robot_type, use_videos=True, streaming_encoding=bool(job.cameras),
            rgb_encoder=job.encoding.rgb_encoder(), encoder_threads=job.encoding.encoder_threads,
            encoder_queue_maxsize=job.encoding.queue_frames,
        )
        try:
            _write_episodes(ds, job, preset, progress)
        except BaseException:
            with contextlib.suppress(Exception):
                ds.clear_episode_buffer()  # stops the encoder threads; the shard is redone on --resume
            raise
        ds.finalize()
    return {"frames": job.frames, "episodes": len(job.episodes), "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0}


def _write_episodes(ds, job: ShardJob, preset, progress: ProgressFn | None) -> None:
    for e, (plan, task) in enumerate(job.episodes):
        cols = preset.columns(plan, job.sides)
        keys = {cam: preset.camera_key(cam) for cam in job.cameras}
        frames = _tick_frames(job, plan)
        label = f"{job.session.name} episode {e + 1}/{len(job.episodes)}"
        for k, images in enumerate(frames):
            frame = {name: col[k] for name, col in cols.items()}
            for cam, img in images.items():
                _wait_for_room(ds, keys[cam], job.encoding.queue_frames)
                frame[keys[cam]] = img
            frame["task"] = task
            ds.add_frame(frame)
            if progress and (k % 15 == 0 or k == plan.n - 1):
                progress(label, k + 1, plan.n)
        try:
            ds.save_episode()
        except RuntimeError as e:
            disk = _disk_error(e)
            if disk is None:
                raise
            raise disk from e


def _disk_error(e: RuntimeError) -> OSError | None:
    """LeRobot's encoder threads report their OSError as text in a RuntimeError: a full disk or a file
    too large becomes an OSError again, so the export says so in one sentence."""
    m = re.search(r"\[Errno (\d+)\] ([^:'\]]+)", str(e))
    if m and int(m.group(1)) in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
        return OSError(int(m.group(1)), m.group(2).strip())
    return None


def _tick_frames(job: ShardJob, plan: EpisodePlan):
    """{camera: frame} per tick, reading each file that holds cameras once, side by side."""
    by_file: dict[Path, dict[str, CameraSource]] = {}
    for c, src in job.cameras.items():
        by_file.setdefault(src.file, {})[c] = src
    streams = [
        iter_tick_frames(f, {c: s.topic for c, s in cams.items()}, {c: plan.camera_log_ns[c] for c in cams},
                         {c: s.shape for c, s in cams.items()}, threads=job.decode_threads)
        for f, cams in sorted(by_file.items())
    ]
    if not streams:
        yield from ({} for _ in range(plan.n))
        return
    for parts in zip(*streams, strict=True):
        yield {c: img for part in parts for c, img in part.items()}


def _wait_for_room(ds, key: str, limit: int) -> None:
    """Block until the streaming encoder's queue for `key` can take a frame without dropping it.

    Reaches into LeRobot's writer (no public hook exists in 0.6); without the attribute it does
    nothing and the final frame-count validation is the safety net.
    """
    enc = getattr(getattr(ds, "writer", None), "_streaming_encoder", None)
    queues = getattr(enc, "_frame_queues", None)
    q = queues.get(key) if queues else None
    if q is None:
        return
    thread = getattr(enc, "_threads", {}).get(key)
    while q.qsize() >= limit - 1:
        if thread is not None and not thread.is_alive():
            return  # the encoder died (e.g. disk full): save_episode() raises its error, no wait forever
        time.sleep(0.002)


def quiet_codecs() -> None:
    """Keep encoder and library chatter (x264 stats, SVT banners, dataset map bars) off the terminal."""
    import os

    import av

    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1: errors only
    av.logging.set_level(av.logging.ERROR)
    av.logging.set_libav_level(av.logging.ERROR)  # LeRobot restores FFmpeg's own printer after each video
    for name in ("libav", "lerobot", "datasets"):
        logging.getLogger(name).setLevel(logging.ERROR)
    # An encoder thread's error (a full disk) is re-raised by save_episode and said once, by levr.
    logging.getLogger("lerobot.datasets.video_utils").setLevel(logging.CRITICAL)
    try:
        import datasets

        datasets.disable_progress_bars()
    except ImportError:  # pragma: no cover - a dependency of lerobot
        pass
