"""Joint limits the server enforces and smooths with: position (refuse/clamp) and Ruckig v/a/j.

A sim server takes them from its embodiment (levr_log/embodiment). The Franka and XHand hardware
backends keep the reference's: the arm uses the reference server's Ruckig limits (spec/robot-io-protocol.md) — far below
the FER's datasheet, which is what makes teleoperation feel safe — and the FER's position range;
the hand uses the model's velocities and an acceleration/jerk chosen so a full close (~1.9 rad)
takes ~0.35 s, like the real XHand. A YAML file overrides any of them (`load_limits`).
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from levr_log.embodiment.limits import JointLimits, OutOfLimits, plan_within_limits
from levr_log.errors import UserError
from levr_log.models import franka, xhand

__all__ = ["JointLimits", "OutOfLimits", "hand_limits", "load_limits", "plan_within_limits", "reference_arm_limits"]

REFERENCE_ARM_V_RAD_S = (1.5, 1.5, 1.8, 1.8, 2.0, 2.0, 2.0)
REFERENCE_ARM_A_RAD_S2 = (4.0, 4.0, 4.0, 4.0, 6.0, 6.0, 6.0)
REFERENCE_ARM_J_RAD_S3 = (8.0, 8.0, 8.0, 8.0, 12.0, 12.0, 12.0)
HAND_A_RAD_S2 = 60.0
HAND_J_RAD_S3 = 600.0
MOVE_TO_START_SCALE = 0.1  # MOVE_TO_START runs at 10 % of every limit


def reference_arm_limits() -> JointLimits:
    return JointLimits(franka.JOINT_NAMES, np.array(franka.Q_MIN_RAD), np.array(franka.Q_MAX_RAD),
                       np.array(REFERENCE_ARM_V_RAD_S), np.array(REFERENCE_ARM_A_RAD_S2),
                       np.array(REFERENCE_ARM_J_RAD_S3))


def hand_limits(q_min: np.ndarray | None = None, q_max: np.ndarray | None = None) -> JointLimits:
    """XHand limits; position range defaults to the URDF's (the sim's ctrlrange)."""
    n = len(xhand.JOINT_NAMES)
    return JointLimits(xhand.JOINT_NAMES,
                       np.array(xhand.Q_MIN_RAD if q_min is None else q_min, dtype=float),
                       np.array(xhand.Q_MAX_RAD if q_max is None else q_max, dtype=float),
                       np.array(xhand.VELOCITY_RAD_S), np.full(n, HAND_A_RAD_S2), np.full(n, HAND_J_RAD_S3))


_KEYS = {"q_min": "q_min", "q_max": "q_max", "max_velocity": "v_max", "max_acceleration": "a_max",
         "max_jerk": "j_max"}


def load_limits(path: str | os.PathLike[str], arm: JointLimits, hand: JointLimits) -> tuple[JointLimits, JointLimits]:
    """Override limits from YAML: `{arm: {max_velocity: [7 numbers], ...}, hand: {...}}`.

    Keys: q_min, q_max, max_velocity, max_acceleration, max_jerk (rad, rad/s, rad/s², rad/s³); a
    scalar applies to every joint of the group.
    """
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text()) or {}
    except OSError as e:
        raise UserError(f"{p}: cannot read the limits file ({e.strerror})") from None
    except yaml.YAMLError:
        raise UserError(f"{p}: the limits file is not valid YAML") from None
    if not isinstance(doc, dict) or set(doc) - {"arm", "hand"}:
        raise UserError(f"{p}: a limits file has only the sections 'arm' and 'hand'")
    out = []
    for group, base in (("arm", arm), ("hand", hand)):
        section = doc.get(group) or {}
        if not isinstance(section, dict) or set(section) - set(_KEYS):
            raise UserError(f"{p}: '{group}' takes only {', '.join(_KEYS)}")
        changes = {}
        for key, value in section.items():
            v = np.broadcast_to(np.asarray(value, dtype=float), (base.dof,)).copy() \
                if np.ndim(value) == 0 else np.asarray(value, dtype=float)
            if v.shape != (base.dof,) or not np.isfinite(v).all():
                raise UserError(f"{p}: {group}.{key} needs {base.dof} finite numbers (or one)")
            if key.startswith("max_") and not (v > 0).all():
                raise UserError(f"{p}: {group}.{key} must be above 0 for every joint")
            changes[_KEYS[key]] = v
        lim = replace(base, **changes)
        if not (lim.q_min < lim.q_max).all():
            raise UserError(f"{p}: {group}.q_min must be below q_max for every joint")
        out.append(lim)
    return out[0], out[1]
