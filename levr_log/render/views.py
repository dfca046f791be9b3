"""Camera views of a simulated scene: which camera, what resolution, what rate.

A view is a camera of the scene (`overhead`) or an explicit pose (`look:EYE>TARGET[/FOVY]`,
metres in the world frame, vertical field of view in degrees), with a size and a frame rate:

    NAME=VIEW[@WxH][:FPS]        e.g.  top=overhead@640x480:15
                                       side=look:1.2,0.8,0.9>0.4,0,0.2/50

`View.spec()` writes the canonical text, which parses back to the same view: sessions and derived
files store views as that text.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from levr_log.errors import UserError

DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_FPS = 320, 240, 30.0
DEFAULT_FOVY_DEG = 45.0
SCENE_CAMERAS = ("overhead", "third_person", "wrist")  # the orange-cube scene's own cameras
MAX_SIDE_PX = 4096

_NAME = re.compile(r"[A-Za-z0-9_\-]+")
_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_VEC = rf"{_NUM},{_NUM},{_NUM}"
_SPEC = re.compile(
    rf"(?P<view>[A-Za-z0-9_\-]+|look:(?P<eye>{_VEC})>(?P<target>{_VEC})(?:/(?P<fovy>{_NUM}))?)"
    r"(?:@(?P<w>\d+)x(?P<h>\d+))?(?::(?P<fps>\d+(?:\.\d+)?))?"
)
EXAMPLES = "top=overhead@640x480:15, side=look:1.2,0.8,0.9>0.4,0,0.2/50"


@dataclass(frozen=True)
class View:
    name: str
    camera: str = ""  # a camera of the scene; "" for an explicit pose
    eye: tuple[float, float, float] | None = None  # explicit pose: camera position, world frame (m)
    target: tuple[float, float, float] | None = None  # the point it looks at (m)
    fovy_deg: float = DEFAULT_FOVY_DEG  # explicit pose only: vertical field of view
    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    fps: float = DEFAULT_FPS

    @property
    def explicit(self) -> bool:
        return not self.camera

    def spec(self) -> str:
        """Canonical `NAME=VIEW@WxH:FPS` text (parses back to this view)."""
        if self.explicit:
            view = f"look:{_vec(self.eye)}>{_vec(self.target)}/{_num(self.fovy_deg)}"
        else:
            view = self.camera
        return f"{self.name}={view}@{self.width}x{self.height}:{_num(self.fps)}"

    def as_dict(self) -> dict:
        return {"name": self.name, "spec": self.spec()}


def _num(x: float) -> str:
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else repr(x)


def _vec(v: tuple[float, float, float] | None) -> str:
    assert v is not None
    return ",".join(_num(c) for c in v)


def _floats(text: str) -> tuple[float, float, float]:
    a, b, c = (float(x) for x in text.split(","))
    return (a, b, c)


def parse_view(text: str) -> View:
    """`NAME=VIEW[@WxH][:FPS]` → View, or a one-sentence UserError."""
    name, eq, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not eq or not spec:
        raise UserError(f"camera {text!r} is not NAME=VIEW[@WxH][:FPS] (e.g. {EXAMPLES})")
    if not _NAME.fullmatch(name):
        raise UserError(f"camera name {name!r} may only use letters, digits, '_' and '-'")
    m = _SPEC.fullmatch(spec)
    if m is None:
        raise UserError(f"camera {name}: cannot read {spec!r} (a scene camera or look:EYE>TARGET[/FOVY], "
                        f"then optional @WxH and :FPS; e.g. {EXAMPLES})")
    size = {}
    if m["w"]:
        w, h = int(m["w"]), int(m["h"])
        if not (0 < w <= MAX_SIDE_PX and 0 < h <= MAX_SIDE_PX):
            raise UserError(f"camera {name}: {w}x{h} is not a size between 1 and {MAX_SIDE_PX} pixels a side")
        size = {"width": w, "height": h}
    fps = {}
    if m["fps"]:
        f = float(m["fps"])
        if not 0 < f <= 1000:
            raise UserError(f"camera {name}: the frame rate must be above 0 and at most 1000 (the sim's tick rate)")
        fps = {"fps": f}
    if m["eye"] is None:
        return View(name, camera=m["view"], **size, **fps)
    eye, target = _floats(m["eye"]), _floats(m["target"])
    fovy = float(m["fovy"]) if m["fovy"] else DEFAULT_FOVY_DEG
    if not all(math.isfinite(v) for v in (*eye, *target, fovy)):
        raise UserError(f"camera {name}: the pose must be finite numbers")
    if not 1.0 <= fovy <= 170.0:
        raise UserError(f"camera {name}: the field of view must be between 1 and 170 degrees, not {fovy:g}")
    if math.dist(eye, target) < 1e-6:
        raise UserError(f"camera {name}: the eye and the point it looks at are the same")
    return View(name, eye=eye, target=target, fovy_deg=fovy, **size, **fps)


def parse_views(texts: list[str]) -> list[View]:
    views = [parse_view(t) for t in texts]
    names = [v.name for v in views]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(f"camera name {dup[0]!r} is used twice")
    return views


def scene_views(width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT, fps: float = DEFAULT_FPS) -> list[View]:
    """`--sim-cameras`: the scene's own three cameras."""
    return [View(c, camera=c, width=width, height=height, fps=fps) for c in SCENE_CAMERAS]


def look_at_quat(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """MuJoCo camera orientation (w, x, y, z) looking from `eye` at `target` with world +z up
    in the image (+x when looking straight down or up). A MuJoCo camera looks along its −z."""
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 1.0 - 1e-9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    R = np.column_stack([x, y, -f])
    return _matrix_to_wxyz(R)


def _matrix_to_wxyz(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])
