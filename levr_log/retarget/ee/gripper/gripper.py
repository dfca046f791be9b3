"""Gripper branch: the distance between the operator's thumb and index tips → the gripper's
opening, linear between `closed_dist_m` and `open_dist_m` (params) and the gripper's own closed
and open positions (the embodiment), one EMA. Mimic followers are the URDF's business.

Same per-frame interface as the hand branch: `step(landmarks_unity, pinky_shifted)` and
`hold(reason)`, joint vectors in the embodiment's order; a hold repeats the last opening (the
gripper's open pose before the first frame), never zeros.
"""

from __future__ import annotations

import numpy as np

from levr_log.embodiment import Robot
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget.ee.hand.hand import HandOutput, preprocess
from levr_log.retarget.params import GripperParams, HandParams

THUMB_TIP, INDEX_TIP = 4, 8


def opening_fraction(d_m: float, closed_dist_m: float, open_dist_m: float) -> float:
    """0 (closed) … 1 (open) for a thumb–index distance; monotonic, clipped."""
    return float(min(max((d_m - closed_dist_m) / (open_dist_m - closed_dist_m), 0.0), 1.0))


class GripperBranch:
    def __init__(self, p: GripperParams, hand: HandParams, side: str, robot: Robot) -> None:
        self.p, self.hand, self.side = p, hand, side
        self.closed = np.asarray(robot.gripper_closed, dtype=float)
        self.opened = np.asarray(robot.gripper_open, dtype=float)
        self.lower, self.upper = robot.ee_limits.q_min, robot.ee_limits.q_max
        self.reset()

    def reset(self) -> None:
        self._q: np.ndarray | None = None

    def step(self, landmarks_unity: np.ndarray, pinky_shifted: bool, t_s: float = 0.0) -> HandOutput:
        P = preprocess(landmarks_unity, side=self.side, scale=self.hand.scale, wrist_frame=self.hand.wrist_frame,
                       pinky=None)
        d = float(np.linalg.norm(P[THUMB_TIP] - P[INDEX_TIP]))
        f = opening_fraction(d, self.p.closed_dist_m, self.p.open_dist_m)
        q_raw = np.clip(self.closed + f * (self.opened - self.closed), self.lower, self.upper)
        a = self.p.filter_alpha
        self._q = q_raw.copy() if self._q is None else a * q_raw + (1.0 - a) * self._q
        # pinch_error_mm: how far the opening is from what the distance asks (0 but for the filter)
        target = f * float(np.linalg.norm(self.opened - self.closed))
        now = float(np.linalg.norm(self._q - self.closed))
        return HandOutput(self._q.copy(), q_raw, pb.HOLD_NONE, pinch_error_mm=((now - target) * 1e3,))

    def hold(self, reason: int) -> HandOutput:
        q = self.opened.copy() if self._q is None else self._q.copy()
        return HandOutput(q, q.copy(), reason)
