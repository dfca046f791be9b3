"""`--camera NAME=SPEC`: `wrist=/dev/video0@640x480:30[:MJPG]`, `cam=2`, `side=file:clip.mp4`, and
`overhead=sim:VIEW[@WxH][:FPS]` — a view of the sim scene, recorded as a request for `levr render`
(levr_log/render/views.py), not captured live."""

from __future__ import annotations

import re

from levr_log.capture.cameras.camera import CameraConfig
from levr_log.capture.cameras.opencv import OpenCVCameraConfig
from levr_log.capture.cameras.video import VideoCameraConfig
from levr_log.errors import UserError
from levr_log.render.views import View, parse_view

_NAME = re.compile(r"[A-Za-z0-9_\-]+")
_MODE = re.compile(r"(?P<base>.+?)(?:@(?P<w>\d+)x(?P<h>\d+))?(?::(?P<fps>\d+(?:\.\d+)?))?(?::(?P<fourcc>[A-Za-z0-9]{4}))?")
EXAMPLES = "wrist=/dev/video0@640x480:30, overhead=sim:overhead, side=file:clip.mp4"


def parse_camera_spec(text: str) -> tuple[str, CameraConfig | View]:
    """(name, a real camera's config) or, for `sim:`, (name, the View to render later)."""
    name, eq, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not eq or not spec:
        raise UserError(f"camera {text!r} is not NAME=SPEC (e.g. {EXAMPLES})")
    if not _NAME.fullmatch(name):
        raise UserError(f"camera name {name!r} may only use letters, digits, '_' and '-'")
    if spec.startswith("file:"):
        path = spec[len("file:") :]
        if not path:
            raise UserError(f"camera {name}: file: needs a path (e.g. side=file:clip.mp4)")
        return name, VideoCameraConfig(path=path)
    if spec.startswith("sim:"):
        return name, parse_view(f"{name}={spec[len('sim:'):]}")
    m = _MODE.fullmatch(spec)
    if m is None:
        raise UserError(f"camera {name}: cannot read {spec!r} (e.g. {EXAMPLES})")
    size = {"width": int(m["w"]), "height": int(m["h"])} if m["w"] else {}
    fps = {"fps": float(m["fps"])} if m["fps"] else {}
    if fps and fps["fps"] <= 0:
        raise UserError(f"camera {name}: the frame rate must be positive")
    base = m["base"]
    device: int | str = int(base) if base.isdigit() else base
    return name, OpenCVCameraConfig(device=device, fourcc=m["fourcc"], **size, **fps)
