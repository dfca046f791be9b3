"""Sim camera frames as a derived product of the logged sim state (`levr render`)."""

from levr_log.render.renderer import SceneRenderer, load_scene, pinhole_calibration, project
from levr_log.render.session import RenderResult, output_path, render_session, session_views
from levr_log.render.timeline import SimTimeline, frame_sim_ns
from levr_log.render.views import View, parse_view, parse_views, scene_views

__all__ = [
    "RenderResult",
    "SceneRenderer",
    "SimTimeline",
    "View",
    "frame_sim_ns",
    "load_scene",
    "output_path",
    "parse_view",
    "parse_views",
    "pinhole_calibration",
    "project",
    "render_session",
    "scene_views",
    "session_views",
]
