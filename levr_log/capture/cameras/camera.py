"""The camera interface: a source yields timestamped RGB frames, knows its calibration and
counts the frames it missed. Config dataclasses register by name (`opencv`, `video`, `mujoco`)
beside their source class, as LeRobot's camera folders do."""

from __future__ import annotations

import abc
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration


@dataclass(frozen=True, slots=True)
class Frame:
    camera: str
    image: np.ndarray  # H×W×3 uint8, RGB
    acquired_mono_ns: int  # host monotonic time the pixels were captured (or rendered)
    index: int  # the source's frame counter; a gap means frames missed at the source


class CameraSource(abc.ABC):
    """One device or process that produces frames for one or more named cameras."""

    names: tuple[str, ...]

    def open(self) -> None:  # noqa: B027 — optional hook
        """Acquire the device; raise UserError with one sentence when it cannot."""

    @abc.abstractmethod
    def frames(self, stop: threading.Event) -> Iterator[Frame]:
        """Frames as they are acquired, paced by the device, until `stop` is set or the source ends."""

    def calibration(self, name: str) -> CameraCalibration | None:
        return None

    def dropped(self) -> dict[str, int]:
        """Frames the source knows it missed, per camera (cumulative)."""
        return {}

    def close(self) -> None:  # noqa: B027 — optional hook
        pass


@dataclass(kw_only=True)
class CameraConfig:
    """Base of the per-backend configs; `make_source(name)` builds the source."""

    _registry: ClassVar[dict[str, type[CameraConfig]]] = {}
    type: ClassVar[str] = ""

    @classmethod
    def register(cls, name: str) -> Callable[[type[CameraConfig]], type[CameraConfig]]:
        def deco(sub: type[CameraConfig]) -> type[CameraConfig]:
            sub.type = name
            cls._registry[name] = sub
            return sub

        return deco

    @classmethod
    def get(cls, name: str) -> type[CameraConfig]:
        return cls._registry[name]

    @classmethod
    def types(cls) -> tuple[str, ...]:
        return tuple(sorted(cls._registry))

    def make_source(self, name: str) -> CameraSource:
        raise NotImplementedError
