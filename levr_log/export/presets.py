"""Dataset schemas: which features an export writes, named how, filled from a plan's sampled values.

- `lefranx` reproduces the reference (LeFranX) dataset exactly: `robot_type="franka_fer_xhand"`,
  `action` float32[19] = `arm_joint_0..6.pos` + `hand_joint_0..11.pos`, `observation.state`
  float32[54] = arm pos 7, arm vel 7, `arm_ee_pose.00..15` (O_T_EE column-major), hand pos 12,
  hand "torque" 12 (the XHand reports motor current, mA), cameras 240×320×3 as
  `observation.images.<name>` with the reference's third-person camera called `tpv`.
- `levr` (default) keeps the same 19/54 layout under real joint names and adds what only raw
  logging can give: per tracked hand `operator.<side>.wrist_pose` (x, y, z, qx, qy, qz, qw in the
  base frame), `operator.<side>.landmarks` (21 points in the base frame) and `operator.<side>.tracking_valid`.
  They are deliberately *not* `observation.*`: a policy does not have the operator's hand at
  deployment, so LeRobot's policies must not pick them up as inputs by default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from levr_log.export import operator
from levr_log.export.plan import EpisodePlan
from levr_log.export.streams import ARM_NAMES, HAND_NAMES
from levr_log.viz.geometry import T_base_vr, points_to_base

IMAGE_NAMES = ["height", "width", "channels"]


def _float(names: list[str]) -> dict:
    return {"dtype": "float32", "shape": (len(names),), "names": names}


@dataclass(frozen=True)
class Preset:
    name: str
    robot_type: str
    action_names: tuple[str, ...]
    state_names: tuple[str, ...]
    camera_renames: tuple[tuple[str, str], ...] = ()
    operator_features: bool = False
    # Which sampled values make observation.state, in order (see plan.py).
    state_columns: tuple[str, ...] = ("arm.pos", "arm.vel", "arm.ee_pose", "hand.pos", "hand.effort")

    def camera_key(self, camera: str) -> str:
        return f"observation.images.{dict(self.camera_renames).get(camera, camera)}"

    def features(self, cameras: dict[str, tuple[int, int]], sides: tuple[str, ...]) -> dict[str, dict]:
        feats = {"action": _float(list(self.action_names)), "observation.state": _float(list(self.state_names))}
        for cam in sorted(cameras):
            h, w = cameras[cam]
            feats[self.camera_key(cam)] = {"dtype": "video", "shape": (h, w, 3), "names": list(IMAGE_NAMES)}
        if self.operator_features:
            for side in sides:
                feats[f"operator.{side}.wrist_pose"] = _float(["x", "y", "z", "qx", "qy", "qz", "qw"])
                feats[f"operator.{side}.landmarks"] = _float([f"lm{i:02d}.{a}" for i in range(21) for a in "xyz"])
                feats[f"operator.{side}.tracking_valid"] = _float(["valid"])
        return feats

    def tracking_sides(self, sides: tuple[str, ...]) -> tuple[str, ...]:
        return sides if self.operator_features else ()

    def columns(self, plan: EpisodePlan, sides: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Non-image features for every tick, float32 [ticks, d]."""
        v = plan.values
        out = {
            "action": np.concatenate([v["action.arm"], v["action.hand"]], axis=1),
            "observation.state": np.concatenate([v[c] for c in self.state_columns], axis=1),
        }
        if self.operator_features:
            A, t = T_base_vr(*(plan.calibration or ()))
            for side in sides:
                pre = f"tracking.{side}"
                valid = v[f"{pre}.valid"]
                p = points_to_base(v[f"{pre}.p_unity"], A, t)
                q = operator.q_base(v[f"{pre}.q_unity"], A)
                lm = operator.landmarks_base(v[f"{pre}.p_unity"], v[f"{pre}.q_unity"],
                                             v[f"{pre}.landmarks"].reshape(-1, 21, 3), A, t)
                out[f"operator.{side}.wrist_pose"] = np.concatenate([p, q], axis=1)
                out[f"operator.{side}.landmarks"] = lm.reshape(-1, 63)
                out[f"operator.{side}.tracking_valid"] = valid
        return {k: np.ascontiguousarray(a, dtype=np.float32) for k, a in out.items()}


def _levr_state_names() -> tuple[str, ...]:
    return (
        tuple(f"{n}.pos" for n in ARM_NAMES)
        + tuple(f"{n}.vel" for n in ARM_NAMES)
        + tuple(f"ee_pose.{i:02d}" for i in range(16))
        + tuple(f"{n}.pos" for n in HAND_NAMES)
        + tuple(f"{n}.effort" for n in HAND_NAMES)
    )


LEFRANX = Preset(
    name="lefranx",
    robot_type="franka_fer_xhand",
    action_names=tuple(f"arm_joint_{i}.pos" for i in range(7)) + tuple(f"hand_joint_{i}.pos" for i in range(12)),
    state_names=(
        tuple(f"arm_joint_{i}.pos" for i in range(7))
        + tuple(f"arm_joint_{i}.vel" for i in range(7))
        + tuple(f"arm_ee_pose.{i:02d}" for i in range(16))
        + tuple(f"hand_joint_{i}.pos" for i in range(12))
        + tuple(f"hand_joint_{i}.torque" for i in range(12))
    ),
    camera_renames=(("third_person", "tpv"),),
)

LEVR = Preset(
    name="levr",
    robot_type="franka_fer_xhand",
    action_names=tuple(f"{n}.pos" for n in ARM_NAMES + HAND_NAMES),
    state_names=_levr_state_names(),
    operator_features=True,
)

# lerobot-rollout (LeRobot 0.6) feeds a policy only the `.pos`/`.vel` state features of a robot
# (lerobot/rollout/context.py), so a policy trained on the 54-D lefranx state cannot be rolled
# out. `joints` keeps the reference's names but only those channels (hand velocity instead of
# the O_T_EE and hand-current channels): 7 + 7 + 12 + 12 = 38-D. `--robot.state=joints` on the
# levr_franka_xhand plugin records and rolls out the same layout.
JOINTS = Preset(
    name="joints",
    robot_type="franka_fer_xhand",
    action_names=LEFRANX.action_names,
    state_names=(
        tuple(f"arm_joint_{i}.pos" for i in range(7))
        + tuple(f"arm_joint_{i}.vel" for i in range(7))
        + tuple(f"hand_joint_{i}.pos" for i in range(12))
        + tuple(f"hand_joint_{i}.vel" for i in range(12))
    ),
    camera_renames=LEFRANX.camera_renames,
    state_columns=("arm.pos", "arm.vel", "hand.pos", "hand.vel"),
)

PRESETS: dict[str, Preset] = {p.name: p for p in (LEVR, LEFRANX, JOINTS)}
DEFAULT_PRESET = LEVR.name
