"""Protobuf schema registry: message classes by full name and their MCAP schema bytes.

MCAP stores a protobuf schema as a serialised FileDescriptorSet holding the message's file and
its dependencies; any protobuf-aware reader (Foxglove, Rerun, mcap-protobuf-support) can then
decode levr's files without levr.
"""

from __future__ import annotations

from functools import cache

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.descriptor import FileDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import Message

from levr_log.log.pb import levr_pb2 as pb

MESSAGE_CLASSES: dict[str, type[Message]] = {
    cls.DESCRIPTOR.full_name: cls
    for cls in (
        pb.RawLine,
        pb.HandTracking,
        pb.HeadPose,
        pb.JointState,
        pb.JointCommand,
        pb.ArmRetarget,
        pb.HandRetarget,
        pb.SessionEvent,
        pb.CaptureStats,
        pb.SimState,
        CompressedImage,
        RawImage,
        CameraCalibration,
        FrameTransforms,
    )
}


def schema_name(cls: type[Message]) -> str:
    return cls.DESCRIPTOR.full_name


@cache
def file_descriptor_set(cls: type[Message]) -> bytes:
    """Serialised FileDescriptorSet for `cls`, dependencies first, deterministic."""
    fds = FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        for dep in fd.dependencies:
            if dep.name not in seen:
                seen.add(dep.name)
                add(dep)
        fd.CopyToProto(fds.file.add())

    seen.add(cls.DESCRIPTOR.file.name)
    add(cls.DESCRIPTOR.file)
    return fds.SerializeToString(deterministic=True)


def message_class(name: str) -> type[Message] | None:
    return MESSAGE_CLASSES.get(name)


def decode(name: str, data: bytes) -> Message:
    """Decode `data` with the registered class for schema `name` (KeyError when unknown)."""
    msg = MESSAGE_CLASSES[name]()
    msg.ParseFromString(data)
    return msg


def encode(msg: Message) -> bytes:
    # deterministic=True pins the byte order of map fields; levr promises byte-identical outputs.
    return msg.SerializeToString(deterministic=True)
