"""A video file as a camera (PyAV decodes; frames are released at the file's rate)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import av

from levr_log.capture.cameras.camera import CameraSource, Frame
from levr_log.capture.cameras.video.configuration_video import VideoCameraConfig
from levr_log.errors import UserError


class VideoCamera(CameraSource):
    def __init__(self, name: str, config: VideoCameraConfig) -> None:
        self.names = (name,)
        self.config = config
        self.fps = 0.0
        self._dropped = 0

    def open(self) -> None:
        path, name = Path(self.config.path), self.names[0]
        if not path.is_file():
            raise UserError(f"camera {name}: video file {path} does not exist")
        try:
            with av.open(str(path)) as c:
                if not c.streams.video:
                    raise UserError(f"camera {name}: {path} has no video stream")
                rate = c.streams.video[0].average_rate
        except av.FFmpegError as e:
            raise UserError(f"camera {name}: cannot read {path} as a video ({e})") from None
        self.fps = float(self.config.fps or (rate if rate else 30))

    def dropped(self) -> dict[str, int]:
        return {self.names[0]: self._dropped}

    def frames(self, stop: threading.Event) -> Iterator[Frame]:
        period_ns = int(1e9 / self.fps)
        t0: int | None = None  # the clock starts with the first frame, as a camera's does
        k = 0
        while not stop.is_set():
            with av.open(self.config.path) as c:
                for vf in c.decode(video=0):
                    t0 = time.monotonic_ns() if t0 is None else t0
                    due = t0 + k * period_ns
                    now = time.monotonic_ns()
                    if now < due and stop.wait((due - now) / 1e9):
                        return
                    if stop.is_set():
                        return
                    if now - due > period_ns:
                        self._dropped += 1  # we fell a frame behind the file's clock: skip it
                        k += 1
                        continue
                    yield Frame(camera=self.names[0], image=vf.to_ndarray(format="rgb24"),
                                acquired_mono_ns=time.monotonic_ns(), index=k)
                    k += 1
            if not self.config.loop:
                return
