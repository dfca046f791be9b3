"""MP4 writing with PyAV's bundled FFmpeg: H.264 (libx264) when the build has it, else MPEG-4 Part 2.

The file is written as `.NAME.partial` beside NAME and renamed when the last frame is in: an MP4 cut
short (a killed or interrupted run) still plays up to where it stopped, so under its final name it would
look finished."""

from __future__ import annotations

import os
from pathlib import Path

import av
import numpy as np


def pick_codec() -> str:
    return "libx264" if "libx264" in av.codecs_available else "mpeg4"


class VideoWriter:
    def __init__(self, path: str | os.PathLike[str], width: int, height: int, fps: int) -> None:
        self.path = Path(path)
        self.partial = self.path.with_name(f".{self.path.name}.partial")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._c = av.open(str(self.partial), "w", format="mp4")
        self.codec = pick_codec()
        s = self._c.add_stream(self.codec, rate=fps)
        s.width, s.height, s.pix_fmt = width, height, "yuv420p"
        if self.codec == "libx264":
            s.options = {"preset": "ultrafast", "crf": "20"}
        else:
            s.bit_rate = 4_000_000
        s.codec_context.thread_count = 1  # same bytes on every run, and no fight for the 2 cores
        self._s = s
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        for packet in self._s.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
            self._c.mux(packet)
        self.frames += 1

    def close(self, complete: bool = True) -> None:
        """Finish the file; publish it under its name only when `complete` (else the .partial stays)."""
        try:
            for packet in self._s.encode():
                self._c.mux(packet)
        finally:
            self._c.close()
        if complete:
            os.replace(self.partial, self.path)


def count_frames(path: str | os.PathLike[str]) -> int:
    with av.open(str(path)) as c:
        return sum(1 for _ in c.decode(video=0))
