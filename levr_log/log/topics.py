"""The one place topics are named: topic → allowed schema(s) and what the topic holds.

Camera topics carry the camera name (`/camera/<name>/image`); everything else is fixed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.message import Message

from levr_log.log.pb import levr_pb2 as pb

VR_RAW = "/vr/raw"
VR_LEFT_HAND = "/vr/left_hand"
VR_RIGHT_HAND = "/vr/right_hand"
VR_HEAD = "/vr/head"
ROBOT_ARM_STATE = "/robot/arm/joint_state"
ROBOT_HAND_STATE = "/robot/hand/joint_state"
ROBOT_ARM_COMMAND = "/robot/arm/command"
ROBOT_HAND_COMMAND = "/robot/hand/command"
# The robot I/O server's 1 kHz Ruckig output (what the joints were commanded each period).
ROBOT_ARM_SETPOINT = "/robot/arm/setpoint"
ROBOT_HAND_SETPOINT = "/robot/hand/setpoint"
RETARGET_ARM = "/retarget/arm"
RETARGET_HAND = "/retarget/hand"
TF_STATIC = "/tf_static"
TF = "/tf"
SESSION_EVENTS = "/session/events"
CAPTURE_STATS = "/capture/stats"
# ROS 2 std_msgs/String (CDR) — the only way Rerun picks up a URDF from an MCAP file.
ROBOT_DESCRIPTION = "/robot_description"
# A sim robot server's whole scene state (every joint and free body) with its simulated time.
SIM_STATE = "/sim/state"

HAND_TOPICS = {"left": VR_LEFT_HAND, "right": VR_RIGHT_HAND}


@dataclass(frozen=True)
class TopicSpec:
    pattern: str  # exact name, or a regex when it contains a group
    schemas: tuple[str, ...]  # allowed schema names (first is the default)
    description: str

    def matches(self, topic: str) -> bool:
        if "(" in self.pattern:
            return re.fullmatch(self.pattern, topic) is not None
        return topic == self.pattern


def _n(*classes: type[Message]) -> tuple[str, ...]:
    return tuple(c.DESCRIPTOR.full_name for c in classes)


_CAMERA_NAME = r"(?P<camera>[A-Za-z0-9_\-]+)"

TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(VR_RAW, _n(pb.RawLine), "every line received from the headset, raw bytes + receive clocks"),
    TopicSpec(VR_LEFT_HAND, _n(pb.HandTracking), "left hand: wrist pose + 21 wrist-local landmarks (Unity)"),
    TopicSpec(VR_RIGHT_HAND, _n(pb.HandTracking), "right hand: wrist pose + 21 wrist-local landmarks (Unity)"),
    TopicSpec(VR_HEAD, _n(pb.HeadPose), "head pose (Unity world)"),
    TopicSpec(
        rf"/camera/{_CAMERA_NAME}/image",
        _n(CompressedImage, RawImage),
        "lossless camera frames (PNG CompressedImage or RawImage)",
    ),
    TopicSpec(rf"/camera/{_CAMERA_NAME}/calibration", _n(CameraCalibration), "camera intrinsics"),
    TopicSpec(ROBOT_ARM_STATE, _n(pb.JointState), "measured arm joint state + O_T_EE"),
    TopicSpec(ROBOT_HAND_STATE, _n(pb.JointState), "measured hand joint state"),
    TopicSpec(ROBOT_ARM_COMMAND, _n(pb.JointCommand), "arm joint targets actually sent"),
    TopicSpec(ROBOT_HAND_COMMAND, _n(pb.JointCommand), "hand joint targets actually sent"),
    TopicSpec(ROBOT_ARM_SETPOINT, _n(pb.JointState), "arm setpoints of the server's 1 kHz loop (Ruckig output)"),
    TopicSpec(ROBOT_HAND_SETPOINT, _n(pb.JointState), "hand setpoints of the server's 1 kHz loop (Ruckig output)"),
    TopicSpec(RETARGET_ARM, _n(pb.ArmRetarget), "arm retargeting output + diagnostics"),
    TopicSpec(RETARGET_HAND, _n(pb.HandRetarget), "hand retargeting output + diagnostics"),
    TopicSpec(TF_STATIC, _n(FrameTransforms), "calibration frames (VR→base, mount, cameras)"),
    TopicSpec(TF, _n(FrameTransforms), "moving frames"),
    TopicSpec(SESSION_EVENTS, _n(pb.SessionEvent), "start/stop, task, outcome, notes, clutch"),
    TopicSpec(CAPTURE_STATS, _n(pb.CaptureStats), "cumulative capture counters (drops, rejects)"),
    TopicSpec(SIM_STATE, _n(pb.SimState), "the sim scene's full state per control tick, sim + host clocks"),
    TopicSpec(ROBOT_DESCRIPTION, ("std_msgs/msg/String",), "URDF for viewers (ROS 2 String, CDR)"),
)


class UnknownTopicError(KeyError):
    pass


def spec_for(topic: str) -> TopicSpec | None:
    for spec in TOPICS:
        if spec.matches(topic):
            return spec
    return None


def default_schema(topic: str) -> str:
    spec = spec_for(topic)
    if spec is None:
        raise UnknownTopicError(f"{topic!r} is not a levr topic (see levr_log/log/topics.py)")
    return spec.schemas[0]


def camera_image(name: str) -> str:
    return _camera_topic(name, "image")


def camera_calibration(name: str) -> str:
    return _camera_topic(name, "calibration")


def _camera_topic(name: str, leaf: str) -> str:
    if not re.fullmatch(r"[A-Za-z0-9_\-]+", name):
        raise ValueError(f"camera name {name!r} may only use letters, digits, '_' and '-'")
    return f"/camera/{name}/{leaf}"


def camera_name(topic: str) -> str | None:
    m = re.fullmatch(rf"/camera/{_CAMERA_NAME}/(image|calibration)", topic)
    return m.group("camera") if m else None
