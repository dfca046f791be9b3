"""The one offscreen renderer of levr's simulated scenes: `levr render`, replay videos and the
LeRobot sim robot all draw their frames here, so the same state gives the same pixels everywhere.

Explicit views (`look:EYE>TARGET`) become cameras of the model through MuJoCo's `MjSpec` before
it is compiled, so every view — scene camera or not — has exact pinhole intrinsics. Software GL
(llvmpipe, what a machine without a GPU has) is slow at multisampling and shadows; both are off
(the scene's lights cast none), which a 320×240 training image does not miss.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless machines: must precede `import mujoco`

from collections.abc import Sequence  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration  # noqa: E402

from levr_log.errors import UserError  # noqa: E402
from levr_log.render.views import View, look_at_quat  # noqa: E402

_OFF = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)
_VIEW_PREFIX = "levr_view_"


def load_scene(xml: str, views: Sequence[View] = (), *, where: str = "the scene") -> mujoco.MjModel:
    """Compile an MJCF scene with a camera added for every explicit view."""
    try:
        spec = mujoco.MjSpec.from_string(xml)
    except (ValueError, mujoco.FatalError) as e:
        raise UserError(f"{where}: MuJoCo cannot read the scene ({str(e).splitlines()[0]})") from None
    for v in views:
        if v.explicit:
            spec.worldbody.add_camera(name=_VIEW_PREFIX + v.name, pos=list(v.eye),
                                      quat=look_at_quat(np.array(v.eye), np.array(v.target)).tolist(), fovy=v.fovy_deg)
    try:
        model = spec.compile()
    except (ValueError, mujoco.FatalError) as e:
        raise UserError(f"{where}: MuJoCo cannot compile the scene ({str(e).splitlines()[0]})") from None
    return model


def pinhole_calibration(name: str, width: int, height: int, fovy_deg: float) -> CameraCalibration:
    """Intrinsics of an ideal pinhole camera with square pixels and a vertical field of view (how
    MuJoCo defines its cameras): fy = (h/2) / tan(fovy/2), fx = fy, principal point at the centre."""
    f = (height / 2) / np.tan(np.radians(fovy_deg) / 2)
    cx, cy = width / 2, height / 2
    return CameraCalibration(
        frame_id=name, width=width, height=height, distortion_model="plumb_bob", D=[0.0] * 5,
        K=[f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0], R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=[f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


def project(K: np.ndarray, R_world_cam: np.ndarray, p_world_cam: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    """Pixel (u, v) of world points [n, 3] in a MuJoCo camera (it looks along its −z, y up):
    u = cx + f·x/(−z), v = cy − f·y/(−z), image rows counted from the top."""
    p_cam = (np.atleast_2d(p_world) - p_world_cam) @ R_world_cam
    depth = -p_cam[:, 2]
    u = K[0, 2] + K[0, 0] * p_cam[:, 0] / depth
    v = K[1, 2] - K[1, 1] * p_cam[:, 1] / depth
    return np.column_stack([u, v])


def view_cameras(model: mujoco.MjModel, views: Sequence[View]) -> dict[str, str]:
    """{view name: the model camera it draws from}, or a UserError naming a missing camera."""
    names = [model.camera(i).name for i in range(model.ncam)]
    out = {}
    for v in views:
        cam = _VIEW_PREFIX + v.name if v.explicit else v.camera
        if cam not in names:
            have = ", ".join(n for n in names if not n.startswith(_VIEW_PREFIX)) or "none"
            raise UserError(f"camera {v.name}: the scene has no camera {v.camera!r} (it has {have})")
        out[v.name] = cam
    return out


class SceneRenderer:
    """Renders views of one compiled scene from a full `qpos`; one GL context per image size."""

    def __init__(self, model: mujoco.MjModel, views: Sequence[View]) -> None:
        if not views:
            raise UserError("no camera views to render")
        self.views = list(views)
        self.model = model
        self._cam = view_cameras(model, self.views)
        g = model.vis.global_
        g.offwidth = max(g.offwidth, *(v.width for v in self.views))
        g.offheight = max(g.offheight, *(v.height for v in self.views))
        model.vis.quality.offsamples = 0
        self.data = mujoco.MjData(model)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        try:
            for v in self.views:
                size = (v.height, v.width)
                if size not in self._renderers:
                    self._renderers[size] = mujoco.Renderer(model, *size)
        except Exception as e:  # noqa: BLE001 — GL set-up errors come in many types
            self.close()
            raise UserError(f"cannot render offscreen ({e}); set MUJOCO_GL=egl or osmesa") from None

    def fovy_deg(self, view: View) -> float:
        return float(self.model.cam_fovy[self.model.camera(self._cam[view.name]).id])

    def calibration(self, view: View) -> CameraCalibration:
        return pinhole_calibration(view.name, view.width, view.height, self.fovy_deg(view))

    def set_state(self, qpos: np.ndarray) -> None:
        if qpos.shape != (self.model.nq,):
            raise UserError(f"a sim state has {qpos.size} positions, the scene {self.model.nq}: "
                            "the session was recorded with another scene")
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def camera_pose(self, view: View) -> tuple[np.ndarray, np.ndarray]:
        """(R_world_cam, p_world_cam) of a view at the current state."""
        i = self.model.camera(self._cam[view.name]).id
        return self.data.cam_xmat[i].reshape(3, 3).copy(), self.data.cam_xpos[i].copy()

    def render(self, qpos: np.ndarray | None = None, views: Sequence[View] | None = None) -> dict[str, np.ndarray]:
        """{view name: H×W×3 uint8 RGB} at `qpos` (default: the state last set)."""
        if qpos is not None:
            self.set_state(np.asarray(qpos, dtype=float))
        out = {}
        for v in views or self.views:
            r = self._renderers[(v.height, v.width)]
            r.update_scene(self.data, camera=self._cam[v.name])
            for flag in _OFF:
                r.scene.flags[flag] = False
            out[v.name] = r.render().copy()
        return out

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
