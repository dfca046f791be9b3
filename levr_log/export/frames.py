"""Camera frames out of a session: decode PNG/JPEG/raw images to RGB and stream them per tick.

Decoding is the dominant cost of an export (≈2 ms per 320×240 noisy PNG), and OpenCV releases the
GIL while it decodes, so frames are decoded a few ticks ahead in a small thread pool while the main
thread feeds the dataset writer.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from levr_log.errors import UserError
from levr_log.log import LogFile
from levr_log.viz.images import RAW_CHANNELS, decode_rgb


def decode_image(msg, where: str = "") -> np.ndarray:
    """RGB uint8 [H, W, 3] from a foxglove CompressedImage or RawImage (`levr_log.viz.images`), or a
    one-sentence UserError."""
    if hasattr(msg, "format"):  # CompressedImage
        img = decode_rgb("CompressedImage", msg) if msg.data else None
        if img is None:
            raise UserError(f"{where}: a {msg.format or 'compressed'} frame could not be decoded")
        return img
    ch = RAW_CHANNELS.get(msg.encoding.lower())
    if ch is None:
        raise UserError(f"{where}: raw image encoding {msg.encoding!r} is not supported (use rgb8, bgr8, mono8)")
    need = (msg.step or msg.width * ch) * msg.height
    if len(msg.data) < need:
        raise UserError(f"{where}: a raw frame holds {len(msg.data)} bytes, expected {need}")
    img = decode_rgb("RawImage", msg)
    if img is None:
        raise UserError(f"{where}: a raw frame is {msg.width}×{msg.height} pixels")
    return img


def iter_tick_frames(
    path: str | os.PathLike[str],
    topics_by_camera: Mapping[str, str],
    frame_log_ns: Mapping[str, np.ndarray],
    shapes: Mapping[str, tuple[int, int]],
    *,
    threads: int = 2,
    lookahead: int = 6,
) -> Iterator[dict[str, np.ndarray]]:
    """Yield, for each tick, {camera: RGB frame} for the frame the plan chose.

    `frame_log_ns[cam]` holds, per tick, the log time of the chosen frame — a frame's identity in
    the file — so only the episode's stretch of the file is read, in log-time order.
    """
    cams = list(topics_by_camera)
    n_ticks = len(next(iter(frame_log_ns.values()))) if frame_log_ns else 0
    if n_ticks == 0:
        return
    wanted = [[int(x) for x in frame_log_ns[c]] for c in cams]
    last_use: dict[tuple[str, int], int] = {}
    for c, times in zip(cams, wanted, strict=True):
        for k, t in enumerate(times):
            last_use[(c, t)] = k
    first = min(min(times) for times in wanted)
    last = max(max(times) for times in wanted)
    cam_of_topic = {topics_by_camera[c]: c for c in cams}
    where = {c: f"{path}: camera {c}" for c in cams}
    pending: dict[tuple[str, int], Future] = {}
    with LogFile(path) as lf, ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        stream = lf.messages(list(cam_of_topic), start_ns=first, end_ns=last + 1)

        def read_one() -> bool:
            m = next(stream, None)
            if m is None:
                return False
            key = (cam_of_topic[m.topic], m.log_time_ns)
            if key in last_use and key not in pending:
                pending[key] = pool.submit(_decode_checked, m.msg, where[key[0]], shapes[key[0]])
            return True

        def submit_until(k: int) -> None:
            """Frames of ticks k … k+lookahead−1 submitted for decoding (tick k's are required)."""
            for kk in range(k, min(k + lookahead, n_ticks)):
                for i, c in enumerate(cams):
                    while (c, wanted[i][kk]) not in pending:
                        if not read_one():
                            if kk == k:
                                raise UserError(f"{where[c]}: the frame logged at {wanted[i][kk]} ns is missing from the file")
                            return

        for k in range(n_ticks):
            submit_until(k)
            out = {c: pending[(c, wanted[i][k])].result() for i, c in enumerate(cams)}
            for i, c in enumerate(cams):
                if last_use[(c, wanted[i][k])] == k:
                    del pending[(c, wanted[i][k])]
            yield out


def _decode_checked(msg, where: str, shape: tuple[int, int]) -> np.ndarray:
    img = decode_image(msg, where)
    if img.shape[:2] != tuple(shape):
        raise UserError(f"{where}: a frame is {img.shape[1]}×{img.shape[0]}, the camera's first was {shape[1]}×{shape[0]}")
    return img

