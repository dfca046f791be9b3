"""One thread per camera source: acquire → encode → hand to the recorder.

Encoding happens here, not in the recorder's writer thread, so the three cameras' PNG work runs
in parallel (OpenCV releases the GIL) and a slow encoder only ever delays its own camera."""

from __future__ import annotations

import os
import threading
import time
from collections import Counter
from collections.abc import Callable

from levr_log.capture.cameras.camera import CameraSource
from levr_log.log import SessionClock, topics
from levr_log.log.images import image_message
from levr_log.log.pb import levr_pb2 as pb

Emit = Callable[..., bool | None]  # emit(topic, msg, mono_ns, publish_mono_ns=None)


class CameraRunner:
    def __init__(self, source: CameraSource, emit: Emit, clock: SessionClock, codec: str) -> None:
        self.source = source
        self._emit = emit
        self._clock = clock
        self.codec = codec
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._frames: Counter[str] = Counter()
        self._lock = threading.Lock()
        self.finished = threading.Event()
        self.ready = threading.Event()  # the first frame is out (or the source gave up)

    def start(self) -> CameraRunner:
        now = time.monotonic_ns()
        for name in self.source.names:
            cal = self.source.calibration(name)
            if cal is not None:
                cal.timestamp.FromNanoseconds(self._clock.to_log_ns(now))
                self._emit(topics.camera_calibration(name), cal, now)
        self._thread = threading.Thread(target=self._run, name=f"camera-{'+'.join(self.source.names)}", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        last: dict[str, tuple[object, bytes]] = {}
        _yield_cpu()
        try:
            for frame in self.source.frames(self._stop):
                cached = last.get(frame.camera)
                data = cached[1] if cached is not None and cached[0] is frame.image else None
                msg = image_message(frame.camera, frame.image, self._clock.to_log_ns(frame.acquired_mono_ns),
                                    self.codec, data)
                # An unchanged render (same array) is stored again, but encoded once.
                last[frame.camera] = (frame.image, msg.data)
                self._emit(topics.camera_image(frame.camera), msg, time.monotonic_ns(), frame.acquired_mono_ns)
                with self._lock:
                    self._frames[frame.camera] += 1
                self.ready.set()
        except Exception as e:  # noqa: BLE001 — a camera failure is an event in the file, not a crash
            self._event(pb.SessionEvent.ERROR, f"camera stopped: {type(e).__name__}: {e}")
        else:
            if not self._stop.is_set():
                self._event(pb.SessionEvent.NOTE, "camera source ended")
        finally:
            self.ready.set()
            self.finished.set()

    def _event(self, kind: int, text: str) -> None:
        ev = pb.SessionEvent(kind=kind, text=text, source=f"camera/{'+'.join(self.source.names)}")
        self._emit(topics.SESSION_EVENTS, ev, time.monotonic_ns())

    def counters(self) -> dict[str, int]:
        with self._lock:
            frames = dict(self._frames)
        dropped = self.source.dropped()
        out = {}
        for name in self.source.names:
            out[f"camera/{name}/frames"] = frames.get(name, 0)
            out[f"camera/{name}/dropped"] = dropped.get(name, 0)
        return out

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None
        self.source.close()


def _yield_cpu(niceness: int = 5) -> None:
    """Run this camera thread (and the renderer threads it starts) at a lower priority: on a
    saturated machine a software renderer or encoder then drops its own frames, counted,
    instead of starving the 1 kHz robot stream and the Quest reader of CPU."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + niceness)
    except (AttributeError, OSError):
        pass  # not Linux, or not allowed: run at the normal priority
