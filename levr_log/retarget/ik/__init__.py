"""Arm IK plugins, one folder each, chosen by the embodiment's `arm.ik.type` and tuned by the
retargeting parameters: `geofik` (GeoFIK's analytical IK with the q7 search, Franka kinematics)
and `numeric` (damped, joint-limited, prioritised Gauss–Newton on any serial arm)."""

from __future__ import annotations

from levr_log.embodiment import Robot
from levr_log.retarget.ik.base import ArmIK, ArmSolution
from levr_log.retarget.params import ArmParams


def make_ik(robot: Robot, p: ArmParams) -> ArmIK:
    kind = robot.spec.arm.ik.type
    if kind == "geofik":
        from levr_log.retarget.ik.geofik import GeofikIK

        return GeofikIK(robot, p)
    from levr_log.retarget.ik.numeric import NumericIK

    return NumericIK(robot, p)


__all__ = ["ArmIK", "ArmSolution", "make_ik"]
