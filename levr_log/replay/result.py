"""What a replay reports."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from levr_log.replay.tracking import TrackingError


@dataclass
class ReplayResult:
    target: str  # "mujoco" or "robot <address>"
    actions: int
    playback_s: float  # timeline length played (scaled by speed), settle tail included
    move_to_start_s: float
    wall_s: float
    cpu_s: float
    tracking: TrackingError  # measured vs the targets sent (includes the Ruckig limits' lag)
    servo: TrackingError | None = None  # measured vs the 1 kHz setpoints (the joints' own tracking)
    video: Path | None = None
    video_frames: int = 0
    video_codec: str = ""
    log: Path | None = None
    refused: int = 0
    notes: list[str] = field(default_factory=list)
    arm_joints: tuple[str, ...] = ()  # which of the tracked joints are the arm's (the rest: end effector)

    @property
    def speed_x(self) -> float:
        """Playback seconds per wall second (how much faster than real time)."""
        return self.playback_s / self.wall_s if self.wall_s > 0 else float("inf")
