"""Embodiments as data: one YAML per robot (arm URDF + IK plugin, end effector: hand retargeting or
gripper, mount, sim, I/O), loaded into a `Robot` every stage is given (docs/embodiments.md)."""

from levr_log.embodiment.limits import JointLimits, OutOfLimits
from levr_log.embodiment.model import (
    DEFAULT,
    EmbodimentError,
    HandModel,
    HandTargets,
    Robot,
    builtin_names,
    load_embodiment,
    parse_embodiment,
)

__all__ = [
    "DEFAULT",
    "EmbodimentError",
    "HandModel",
    "HandTargets",
    "JointLimits",
    "OutOfLimits",
    "Robot",
    "builtin_names",
    "load_embodiment",
    "parse_embodiment",
]
