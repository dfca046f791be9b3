"""Every message type survives a real MCAP file bit-exactly; files pass an independent checker."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from levr_log.log import SessionReader, SessionWriter, topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.log.schemas import encode

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


def _examples() -> list[tuple[str, object]]:
    wrist = pb.UnityPose(x=0.2502, y=1.0635, z=0.2540, qx=0.194, qy=-0.116, qz=0.094, qw=-0.970)
    tf = FrameTransforms()
    t = tf.transforms.add(parent_frame_id="base", child_frame_id="vr")
    t.translation.x = 0.3
    t.rotation.w = 1.0
    cal = CameraCalibration(frame_id="wrist", width=320, height=240, K=[200, 0, 160, 0, 200, 120, 0, 0, 1])
    return [
        (topics.VR_RAW, pb.RawLine(data=b"Right wrist:, 1, 2\xff", transport=pb.RawLine.TCP, peer="127.0.0.1:5",
                                   connection_id=3, line_index=1, recv_mono_ns=5, recv_wall_ns=7,
                                   reject_reason="wrong_count")),
        (topics.VR_RIGHT_HAND, pb.HandTracking(side=pb.RIGHT, dialect=pb.HTS_V1, has_wrist=True, wrist=wrist,
                                               landmarks=[i * 1e-3 for i in range(63)],
                                               device=pb.DeviceHeader(present=True, frame=12, time_ns=99),
                                               left_fist=pb.HandTracking.FIST_CLOSED)),
        (topics.VR_HEAD, pb.HeadPose(pose=wrist)),
        (topics.ROBOT_ARM_STATE, pb.JointState(group="arm", names=[f"fer_joint{i}" for i in range(1, 8)],
                                               position=[0.1] * 7, velocity=[0.0] * 7, effort=[1.5] * 7,
                                               ee_pose=[float(i) for i in range(16)], tick=7)),
        (topics.ROBOT_HAND_COMMAND, pb.JointCommand(group="hand", names=["a"], position=[0.3], source="teleop",
                                                    sent_mono_ns=9, reply="OK")),
        (topics.RETARGET_ARM, pb.ArmRetarget(names=["j"], position=[0.2], hold=pb.HOLD_NO_IK_SOLUTION, q7=0.5,
                                             target_position=[1, 2, 3], target_quaternion=[0, 0, 0, 1])),
        (topics.RETARGET_HAND, pb.HandRetarget(side=pb.RIGHT, names=["k"], position=[0.4], pinch_error_mm=[1, 2, 3, 4])),
        (topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.TASK, text="pick the orange cube")),
        (topics.SIM_STATE, pb.SimState(tick=12, sim_time_ns=12_000_000, device_time_ns=5_012_000_000,
                                       qpos=[0.1, -0.2, 0.5, 1.0, 0.0, 0.0, 0.0])),
        (topics.CAPTURE_STATS, pb.CaptureStats(counters=[pb.CaptureStats.Counter(name="vr/lines", value=3)])),
        (topics.camera_image("wrist"), CompressedImage(frame_id="wrist", format="png", data=b"\x89PNG...")),
        (topics.camera_image("overhead"), RawImage(width=2, height=1, encoding="rgb8", step=6, data=bytes(6))),
        (topics.camera_calibration("wrist"), cal),
        (topics.TF_STATIC, tf),
    ]


def test_every_type_round_trips_bit_exactly(tmp_path):
    path = tmp_path / "all.mcap"
    sent = _examples()
    with SessionWriter(path, live=False) as w:
        for i, (topic, msg) in enumerate(sent):
            w.write(topic, msg, log_time_ns=1_000 + i, publish_time_ns=500 + i)
    with SessionReader([path]) as r:
        got = list(r.messages())
    assert [(m.topic, m.log_time_ns, m.publish_time_ns) for m in got] == [
        (t, 1_000 + i, 500 + i) for i, (t, _) in enumerate(sent)
    ]
    for m, (_, msg) in zip(got, sent, strict=True):
        assert m.data == encode(msg)
        assert m.msg == msg


def test_decodes_without_levr_through_mcap_protobuf(tmp_path):
    """The schemas embedded in the file are enough for a generic protobuf reader."""
    path = tmp_path / "generic.mcap"
    sent = _examples()
    with SessionWriter(path, live=False) as w:
        for i, (topic, msg) in enumerate(sent):
            w.write(topic, msg, log_time_ns=i)
    with open(path, "rb") as f:
        decoded = [(c.topic, type(m).__name__, m.SerializeToString(deterministic=True))
                   for _, c, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert [(t, type(m).__name__, encode(m)) for t, m in sent] == decoded


# rerun-sdk is a dependency: its CLI sits beside this interpreter, whether or not the venv is on PATH.
RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun") or "rerun"


def test_rerun_mcap_check_accepts_levr_files(tmp_path):
    path = tmp_path / "check.mcap"
    with SessionWriter(path) as w:  # live mode: periodic flushes make many small chunks
        for i, (topic, msg) in enumerate(_examples() * 20):
            w.write(topic, msg, log_time_ns=10_000 + i)
        w.write_robot_description("<robot name='x'/>", 1)
    res = subprocess.run([RERUN, "mcap", "check", str(path)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


@settings(max_examples=40, deadline=None)
@given(
    pos=st.lists(finite, min_size=0, max_size=19),
    data=st.binary(max_size=300),
    times=st.lists(st.integers(min_value=0, max_value=2**62), min_size=1, max_size=30),
)
def test_property_arbitrary_payloads_round_trip(tmp_path_factory, pos, data, times):
    path = tmp_path_factory.mktemp("p") / "p.mcap"
    with SessionWriter(path, live=False) as w:
        for t in times:
            w.write(topics.ROBOT_ARM_STATE, pb.JointState(group="arm", position=pos), t)
            w.write(topics.VR_RAW, pb.RawLine(data=data, recv_mono_ns=t), t)
    with SessionReader([path]) as r:
        got = list(r.messages())
    assert sorted(m.log_time_ns for m in got) == sorted(times * 2)
    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    for m in got:
        if m.topic == topics.VR_RAW:
            assert m.msg.data == data
        else:
            assert list(m.msg.position) == pos


def test_writer_refuses_unknown_topic_and_wrong_schema(tmp_path):
    with SessionWriter(tmp_path / "x.mcap", live=False) as w:
        with pytest.raises(KeyError, match="not a levr topic"):
            w.write("/nope", pb.SessionEvent(), 0)
        with pytest.raises(ValueError, match="takes levr.HandTracking"):
            w.write(topics.VR_RIGHT_HAND, pb.SessionEvent(), 0)


def test_same_messages_give_same_bytes(tmp_path):
    def write(p):
        with SessionWriter(p, live=False, metadata={"m": {"a": "1"}}, attachments={"p.yaml": b"x: 1\n"}) as w:
            for i, (topic, msg) in enumerate(_examples()):
                w.write(topic, msg, i)
        return p.read_bytes()

    assert write(tmp_path / "a.mcap") == write(tmp_path / "b.mcap")
