"""Dataset schemas: which features an export writes, named how, filled from a plan's sampled values.
Every schema is made for the embodiment the session is of (`preset(name, robot)`): its joints name
the features and its `robot_type` is the dataset's.

- `lefranx` (the Franka + XHand only) reproduces the reference (LeFranX) dataset exactly: `robot_type="franka_fer_xhand"`,
  `action` float32[19] = `arm_joint_0..6.pos` + `hand_joint_0..11.pos`, `observation.state`
  float32[54] = arm pos 7, arm vel 7, `arm_ee_pose.00..15` (O_T_EE column-major), hand pos 12,
  hand "torque" 12 (the XHand reports motor current, mA), cameras 240×320×3 as
  `observation.images.<name>` with the reference's third-person camera called `tpv`.
- `levr` (default) keeps that layout — arm pos, arm vel, flange pose, end-effector pos, effort —
  under the embodiment's real joint names (19/54-D for the Franka + XHand) and adds what only raw
  logging can give: per tracked hand `operator.<side>.wrist_pose` (x, y, z, qx, qy, qz, qw in the
  base frame), `operator.<side>.landmarks` (21 points in the base frame) and `operator.<side>.tracking_valid`.
  They are deliberately *not* `observation.*`: a policy does not have the operator's hand at
  deployment, so LeRobot's policies must not pick them up as inputs by default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from levr_log.embodiment import Robot
from levr_log.errors import UserError
from levr_log.export import operator
from levr_log.export.plan import EpisodePlan
from levr_log.viz.geometry import T_base_vr, points_to_base

IMAGE_NAMES = ["height", "width", "channels"]
ENV_STATE = "observation.environment_state"
# The cube's free joint as MuJoCo stores it, in the world frame (m; unit quaternion w, x, y, z).
ENV_STATE_NAMES = ("cube.x", "cube.y", "cube.z", "cube.qw", "cube.qx", "cube.qy", "cube.qz")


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
    # observation.environment_state: the sim cube's pose. Opt-in: it is privileged state a real
    # robot's policy does not have, and LeRobot's policies take every observation.* they are given.
    environment_state: bool = False

    def camera_key(self, camera: str) -> str:
        return f"observation.images.{dict(self.camera_renames).get(camera, camera)}"

    def features(self, cameras: dict[str, tuple[int, int]], sides: tuple[str, ...]) -> dict[str, dict]:
        feats = {"action": _float(list(self.action_names)), "observation.state": _float(list(self.state_names))}
        if self.environment_state:
            feats[ENV_STATE] = _float(list(ENV_STATE_NAMES))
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
        if self.environment_state:
            out[ENV_STATE] = v["env.cube_pose"]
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


LEFRANX_ROBOT_TYPE = "franka_fer_xhand"


def _levr(robot: Robot) -> Preset:
    arm, ee = robot.arm_joints, robot.ee_joints
    return Preset(
        name="levr", robot_type=robot.spec.robot_type,
        action_names=tuple(f"{n}.pos" for n in arm + ee),
        state_names=(tuple(f"{n}.pos" for n in arm) + tuple(f"{n}.vel" for n in arm)
                     + tuple(f"ee_pose.{i:02d}" for i in range(16))
                     + tuple(f"{n}.pos" for n in ee) + tuple(f"{n}.effort" for n in ee)),
        operator_features=True,
    )


LEFRANX = Preset(
    name="lefranx",
    robot_type=LEFRANX_ROBOT_TYPE,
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


def _joints(robot: Robot) -> Preset:
    """lerobot-rollout (LeRobot 0.6) feeds a policy only the `.pos`/`.vel` state features of a robot
    (lerobot/rollout/context.py), so a policy trained on the 54-D lefranx state cannot be rolled
    out. `joints` keeps the reference's index names but only those channels (arm pos, arm vel,
    end-effector pos, end-effector vel: 38-D for the Franka + XHand). `--robot.state=joints` on
    levr's LeRobot robot records and rolls out the same layout."""
    ee = "hand" if robot.ee_kind == "hand" else "gripper"
    na, ne = robot.arm_dof, robot.ee_dof
    return Preset(
        name="joints", robot_type=robot.spec.robot_type,
        action_names=tuple(f"arm_joint_{i}.pos" for i in range(na)) + tuple(f"{ee}_joint_{i}.pos" for i in range(ne)),
        state_names=(tuple(f"arm_joint_{i}.pos" for i in range(na)) + tuple(f"arm_joint_{i}.vel" for i in range(na))
                     + tuple(f"{ee}_joint_{i}.pos" for i in range(ne)) + tuple(f"{ee}_joint_{i}.vel" for i in range(ne))),
        camera_renames=LEFRANX.camera_renames,
        state_columns=("arm.pos", "arm.vel", "hand.pos", "hand.vel"),
    )


PRESET_NAMES = ("levr", "lefranx", "joints")
DEFAULT_PRESET = "levr"


def lerobot_action_names(robot: Robot) -> tuple[str, ...]:
    """The action keys levr's LeRobot robot and teleoperator use for `robot`: the reference's index
    names for the Franka + XHand (so lerobot-record and `levr export --preset lefranx` datasets are
    interchangeable), else `<joint>.pos` in radians (the `levr` preset's)."""
    if robot.spec.robot_type == LEFRANX_ROBOT_TYPE and (robot.arm_dof, robot.ee_dof) == (7, 12):
        return LEFRANX.action_names
    return _levr(robot).action_names


def preset(name: str, robot: Robot) -> Preset:
    """The schema `name` for `robot`'s datasets, or a UserError in one sentence."""
    if name == "levr":
        return _levr(robot)
    if name == "joints":
        return _joints(robot)
    if name == "lefranx":
        if robot.spec.robot_type != LEFRANX_ROBOT_TYPE or (robot.arm_dof, robot.ee_dof) != (7, 12):
            raise UserError(f"the lefranx preset is the Franka + XHand reference schema; {robot.name} is "
                            f"{robot.spec.robot_type} ({robot.arm_dof} arm + {robot.ee_dof} end-effector joints): "
                            "use --preset levr or joints")
        return LEFRANX
    raise UserError(f"unknown preset {name!r}; choose one of {', '.join(PRESET_NAMES)}")
