"""End-effector branches by kind: `hand` (DexPilot / vector / position retargeting), `gripper`
(pinch → opening) and `none`. Each turns one tracking frame's landmarks into the end effector's
joint targets in the embodiment's order, and holds (never zeros) when it cannot."""

from __future__ import annotations

import numpy as np

from levr_log.embodiment import Robot
from levr_log.retarget.ee.hand.hand import HandBranch, HandOutput
from levr_log.retarget.params import RetargetParams


class NoBranch:
    """An arm without an end effector: nothing to retarget, nothing to hold."""

    def reset(self) -> None:
        pass

    def step(self, landmarks_unity: np.ndarray, pinky_shifted: bool) -> HandOutput:
        e = np.zeros(0)
        return HandOutput(e, e, 0)

    def hold(self, reason: int) -> HandOutput:
        e = np.zeros(0)
        return HandOutput(e, e, reason)


def make_branch(robot: Robot, params: RetargetParams):
    kind = robot.ee_kind
    if kind == "hand":
        return HandBranch(params.hand, params.side, robot)
    if kind == "gripper":
        from levr_log.retarget.ee.gripper.gripper import GripperBranch

        return GripperBranch(params.gripper, params.hand, params.side, robot)
    return NoBranch()


__all__ = ["HandBranch", "HandOutput", "NoBranch", "make_branch"]
