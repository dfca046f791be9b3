"""The embodiment file: one YAML says everything levr needs to know about a robot.

Which file owns what (docs/embodiments.md):
- **the embodiment** owns the robot: its URDFs and where they come from, base/flange frames, joints,
  limits, home and neutral poses, the IK plugin, the end effector (mount, the operator-frame
  alignment, fingertips, mimic joints through the URDF, the hand's size relative to a human hand,
  the gripper's range), how its sim scene is built, which backends drive it;
- **the retargeting parameters** (levr_log/retarget/params.py) own the operator mapping and the
  tuning: VR→base, scale, workspace clamp, IK weights, DexPilot weights, filters.

Validation is strict and every mistake is one sentence naming the key (levr_log/config.py).
URDF references are `levr:NAME` (a model levr authored, `urdf/`), `package://PKG/PATH` (a file of an
installed package: example-robot-data, franky-sim, ...) or a path (relative to the YAML's folder).
"""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Literal

from pydantic import Field, model_validator

from levr_log import config
from levr_log.config import Strict

VERSION = 1
FINGERS = ("thumb", "index", "middle", "ring", "little")

Vec3 = Annotated[tuple[float, ...], Field(min_length=3, max_length=3)]
Vector = Annotated[tuple[float, ...], Field(min_length=1, max_length=64)]
Name = Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.\-]+$")]
Link = Annotated[str, Field(min_length=1, max_length=200)]


class Pose(Strict):
    """A rigid transform: translation (m), then URDF fixed-axis roll/pitch/yaw (rad)."""

    xyz_m: Vec3 = (0.0, 0.0, 0.0)
    rpy_rad: Vec3 = (0.0, 0.0, 0.0)


class Frame(Strict):
    """A frame rigidly attached to a URDF link: the link's frame, then `pose`."""

    link: Link
    pose: Pose = Pose()


class JointLimits(Strict):
    """Overrides, one value per joint in the group's order; absent: the URDF's position limits and
    velocities, and accelerations/jerks from `default_*`."""

    position_min_rad: Vector | None = None
    position_max_rad: Vector | None = None
    velocity_rad_s: Vector | None = None
    acceleration_rad_s2: Vector | None = None
    jerk_rad_s3: Vector | None = None
    # What Ruckig uses where neither the URDF nor the lists above say (per joint).
    default_acceleration_rad_s2: Annotated[float, Field(gt=0)] = 4.0
    default_jerk_rad_s3: Annotated[float, Field(gt=0)] = 8.0


class GeofikIK(Strict):
    """GeoFIK's analytical IK with the q7 search (Franka FER / FR3 / Panda kinematics only)."""

    type: Literal["geofik"]


class NumericIK(Strict):
    """Damped, joint-limited, prioritised numerical IK on the URDF (any serial arm, 5–7+ joints)."""

    type: Literal["numeric"]


IK = Annotated[GeofikIK | NumericIK, Field(discriminator="type")]


class ArmSpec(Strict):
    urdf: str
    base_link: Link
    flange_link: Link
    joints: tuple[str, ...] | None = None  # default: the movable joints from base to flange
    home_rad: Vector
    neutral_rad: Vector | None = None  # the IK's rest pose (default: home)
    limits: JointLimits = JointLimits()
    ik: IK


class VectorPairs(Strict):
    """Explicit vectors (dex-retargeting's `vector` type): robot origin→task links and the
    MediaPipe indices (0 wrist … 20 little tip) of the human points they follow."""

    origin_links: tuple[str, ...]
    task_links: tuple[str, ...]
    human_origin: tuple[int, ...]
    human_task: tuple[int, ...]


class PositionTargets(Strict):
    """Explicit points (dex-retargeting's `position` type): robot links and the human points."""

    links: tuple[str, ...]
    human: tuple[int, ...]


class HandRetargeting(Strict):
    type: Literal["dexpilot", "vector", "position"] = "dexpilot"
    fingertips: tuple[str, ...] = ()  # robot fingertip links, thumb first (dexpilot)
    human_fingers: tuple[Literal["thumb", "index", "middle", "ring", "little"], ...] | None = None
    vectors: VectorPairs | None = None  # type vector
    positions: PositionTargets | None = None  # type position


class HandEE(Strict):
    kind: Literal["hand"]
    urdf: str  # "arm": the hand is part of the arm's URDF
    root_link: Link  # the link the mount attaches (ignored when the hand is in the arm's URDF)
    mount: Pose = Pose()  # flange → root_link
    # The operator's hand frame on the robot — MANO axes: x out of the palm, y to the thumb, z to
    # the fingers; origin at the robot's wrist point. The human vectors are expressed in it, and it
    # is the tool frame the arm follows the operator's wrist with.
    frame: Frame
    joints: tuple[str, ...] | None = None  # driven joints (default: the URDF's movable, non-mimic ones)
    home_rad: Vector | None = None
    limits: JointLimits = JointLimits()
    # How much larger the robot's hand is than a human's (dex-retargeting's scaling_factor).
    hand_scale: Annotated[float, Field(gt=0, le=10)] = 1.0
    retargeting: HandRetargeting = HandRetargeting()
    # A dex-retargeting config file instead of `retargeting` (its URDF unless `urdf` is given).
    dex_retargeting: str | None = None
    # Finger names as the hardware reports them (for docs and viewers); informative only.
    effort_unit: str = "Nm"


class GripperEE(Strict):
    kind: Literal["gripper"]
    urdf: str
    root_link: Link
    mount: Pose = Pose()
    frame: Frame
    joints: tuple[str, ...]  # the driven joint(s); mimic followers come from the URDF
    open_rad: Vector | None = None  # default: each joint's URDF limit farthest from closed
    closed_rad: Vector | None = None  # default: each joint's lower URDF limit
    limits: JointLimits = JointLimits()
    effort_unit: str = "Nm"


class NoEE(Strict):
    kind: Literal["none"]
    frame: Frame | None = None  # the tool frame (default: the flange)


EndEffector = Annotated[HandEE | GripperEE | NoEE, Field(discriminator="kind")]


class Drive(Strict):
    kp: Annotated[float, Field(gt=0)]
    kv: Annotated[float, Field(ge=0)]
    damping: Annotated[float, Field(ge=0)] = 0.0
    armature: Annotated[float, Field(ge=0)] = 0.0


class Camera(Strict):
    """A camera rigidly on the robot (the wrist camera): its pose in a link and a look-at point."""

    link: Link
    pos_m: Vec3
    target_m: Vec3
    up: Vec3 = (0.0, 0.0, 1.0)
    fovy_deg: Annotated[float, Field(gt=1, lt=170)] = 70.0


class SimSpec(Strict):
    """The MuJoCo scene: an authored MJCF, or the orange-cube scene built around the URDFs (MuJoCo's
    URDF import + MjSpec; primitives where a URDF's meshes are absent)."""

    mjcf: str | None = None  # "levr:scene.xml": a complete authored scene
    # Scene layout (world frame = robot base): where the cube and the bin sit, within reach.
    cube_xy_m: Annotated[tuple[float, ...], Field(min_length=2, max_length=2)] = (0.5, 0.12)
    bin_xy_m: Annotated[tuple[float, ...], Field(min_length=2, max_length=2)] = (0.5, -0.2)
    cube_edge_m: Annotated[float, Field(gt=0.005, le=0.2)] = 0.05
    bin_height_m: Annotated[float, Field(gt=0.01, le=0.3)] = 0.08  # low for a small arm, whose jaws pass over it
    table_x_m: Annotated[tuple[float, ...], Field(min_length=2, max_length=2)] = (0.15, 0.95)
    arm_drives: tuple[Drive, ...] | None = None  # default: from each joint's effort limit
    ee_drives: tuple[Drive, ...] | None = None
    wrist_camera: Camera | None = None
    third_person_camera: tuple[Vec3, Vec3] | None = None  # (position, target); default: the scene's


class Embodiment(Strict):
    version: Literal[1]
    name: Name
    description: str = ""
    robot_type: Name  # the dataset's robot_type (LeRobot)
    params: Name = "default"  # the retargeting parameter set it is tuned with by default
    arm: ArmSpec
    end_effector: EndEffector
    sim: SimSpec = SimSpec()
    backends: tuple[str, ...] = ("sim",)

    @model_validator(mode="after")
    def _check(self) -> Embodiment:
        if self.arm.neutral_rad is not None and len(self.arm.neutral_rad) != len(self.arm.home_rad):
            raise ValueError("arm.neutral_rad: must have as many values as arm.home_rad")
        ee = self.end_effector
        if isinstance(ee, HandEE) and ee.dex_retargeting is None:
            r = ee.retargeting
            if r.type == "dexpilot":
                if len(r.fingertips) < 2:
                    raise ValueError("end_effector.retargeting.fingertips: DexPilot needs at least 2 fingertips, thumb first")
                if r.human_fingers is not None and len(r.human_fingers) != len(r.fingertips):
                    raise ValueError("end_effector.retargeting.human_fingers: one per fingertip")
                if len(r.fingertips) > len(FINGERS):
                    raise ValueError("end_effector.retargeting.fingertips: a human hand has 5 fingers")
            if r.type == "vector" and r.vectors is None:
                raise ValueError("end_effector.retargeting.vectors: the vector type needs its vectors")
            if r.type == "position" and r.positions is None:
                raise ValueError("end_effector.retargeting.positions: the position type needs its points")
        return self

    @property
    def hash(self) -> str:
        return config.content_hash(self)

    @property
    def action_hash(self) -> str:
        """What joint targets depend on (the arm and the end effector): another sim scene, backend
        list or description leaves a session's actions valid for the robot."""
        doc = {"arm": self.arm.model_dump(mode="json"), "end_effector": self.end_effector.model_dump(mode="json")}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()

    def to_yaml(self) -> str:
        import yaml

        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=True, default_flow_style=None)
