"""What every arm IK plugin gives the pipeline: the tool pose of a joint vector, and joint targets
for a tool pose — or a hold with its reason, never zeros."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class ArmSolution:
    """One IK result. `q` is None when the step must hold (then `hold` says why)."""

    q: np.ndarray | None
    hold: int
    q7: float = math.nan  # the redundancy parameter a plugin searched over, if it has one
    branch: int = -1  # the analytical solution branch, if it has branches
    manipulability: float = 0.0
    objective: float = 0.0
    position_error_m: float = 0.0
    orientation_error_rad: float = 0.0
    limit_hits: int = 0
    grid_search: bool = False  # a cold (global) search rather than the warm, local one
    evaluations: int = 0


class ArmIK(Protocol):
    def fk_tool(self, q_arm: np.ndarray) -> np.ndarray:
        """Pose of the tool (the end effector's operator frame) in the robot base frame, 4×4."""

    def solve(self, T_base_tool: np.ndarray, q_prev: np.ndarray, cold: bool) -> ArmSolution:
        """Joint targets reaching the tool pose, warm-started from `q_prev` (and whatever the plugin
        kept from its last solve) unless `cold` (first frame, after a re-anchor or a failure)."""
