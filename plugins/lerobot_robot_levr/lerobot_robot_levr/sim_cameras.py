"""The sim scene's cameras rendered in this process from the server's scene state (SIM_QPOS).

Rendering on demand (not in a background thread) keeps each image the picture of the same
instant as the joint state it is stored with, however slow the machine: a frame is never missed.
The scene comes from the server itself (SIM_SCENE) and is drawn by levr's one renderer
(`levr_log.render`), so these images equal what `levr render` makes of the same state.
"""

from __future__ import annotations

import numpy as np

from levr_log.render import SceneRenderer, View, load_scene


class SimCameraRig:
    def __init__(self, scene_xml: str, cameras: list[str], width: int, height: int) -> None:
        self.views = [View(c, camera=c, width=width, height=height) for c in cameras]
        try:
            self.renderer = SceneRenderer(load_scene(scene_xml, self.views, where="the sim server"), self.views)
        except Exception as e:  # a UserError with one sentence: LeRobot shows ValueErrors well
            raise ValueError(str(e)) from None

    def render(self, qpos: np.ndarray) -> dict[str, np.ndarray]:
        return self.renderer.render(qpos)

    def close(self) -> None:
        self.renderer.close()
