"""Export: recorded sessions → LeRobot v3.0 datasets (time alignment, presets, LeRobot's writer, hub)."""

from levr_log.export.plan import EpisodeRefused, Rules
from levr_log.export.presets import DEFAULT_PRESET, PRESET_NAMES, Preset, preset
from levr_log.export.run import ExportInterrupted, ExportRequest, ExportResult, export
from levr_log.export.writer import Encoding

__all__ = [
    "DEFAULT_PRESET",
    "PRESET_NAMES",
    "preset",
    "Encoding",
    "EpisodeRefused",
    "ExportInterrupted",
    "ExportRequest",
    "ExportResult",
    "Preset",
    "Rules",
    "export",
]
