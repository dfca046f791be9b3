from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Dialect(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DIALECT_UNSPECIFIED: _ClassVar[Dialect]
    LEGACY_TCP: _ClassVar[Dialect]
    HTS_V1: _ClassVar[Dialect]

class Side(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SIDE_UNSPECIFIED: _ClassVar[Side]
    LEFT: _ClassVar[Side]
    RIGHT: _ClassVar[Side]

class HoldReason(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    HOLD_NONE: _ClassVar[HoldReason]
    HOLD_NO_IK_SOLUTION: _ClassVar[HoldReason]
    HOLD_FK_MISMATCH: _ClassVar[HoldReason]
    HOLD_JOINT_LIMITS: _ClassVar[HoldReason]
    HOLD_TRACKING_LOST: _ClassVar[HoldReason]
    HOLD_CLUTCH: _ClassVar[HoldReason]
    HOLD_INVALID_INPUT: _ClassVar[HoldReason]
    HOLD_NOT_ANCHORED: _ClassVar[HoldReason]
    HOLD_OPTIMIZER_FAILED: _ClassVar[HoldReason]
    HOLD_BRANCH_SEAM: _ClassVar[HoldReason]
DIALECT_UNSPECIFIED: Dialect
LEGACY_TCP: Dialect
HTS_V1: Dialect
SIDE_UNSPECIFIED: Side
LEFT: Side
RIGHT: Side
HOLD_NONE: HoldReason
HOLD_NO_IK_SOLUTION: HoldReason
HOLD_FK_MISMATCH: HoldReason
HOLD_JOINT_LIMITS: HoldReason
HOLD_TRACKING_LOST: HoldReason
HOLD_CLUTCH: HoldReason
HOLD_INVALID_INPUT: HoldReason
HOLD_NOT_ANCHORED: HoldReason
HOLD_OPTIMIZER_FAILED: HoldReason
HOLD_BRANCH_SEAM: HoldReason

class RawLine(_message.Message):
    __slots__ = ("data", "transport", "peer", "connection_id", "line_index", "packet_index", "recv_mono_ns", "recv_wall_ns", "reject_reason", "truncated")
    class Transport(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        TRANSPORT_UNSPECIFIED: _ClassVar[RawLine.Transport]
        TCP: _ClassVar[RawLine.Transport]
        UDP: _ClassVar[RawLine.Transport]
    TRANSPORT_UNSPECIFIED: RawLine.Transport
    TCP: RawLine.Transport
    UDP: RawLine.Transport
    DATA_FIELD_NUMBER: _ClassVar[int]
    TRANSPORT_FIELD_NUMBER: _ClassVar[int]
    PEER_FIELD_NUMBER: _ClassVar[int]
    CONNECTION_ID_FIELD_NUMBER: _ClassVar[int]
    LINE_INDEX_FIELD_NUMBER: _ClassVar[int]
    PACKET_INDEX_FIELD_NUMBER: _ClassVar[int]
    RECV_MONO_NS_FIELD_NUMBER: _ClassVar[int]
    RECV_WALL_NS_FIELD_NUMBER: _ClassVar[int]
    REJECT_REASON_FIELD_NUMBER: _ClassVar[int]
    TRUNCATED_FIELD_NUMBER: _ClassVar[int]
    data: bytes
    transport: RawLine.Transport
    peer: str
    connection_id: int
    line_index: int
    packet_index: int
    recv_mono_ns: int
    recv_wall_ns: int
    reject_reason: str
    truncated: bool
    def __init__(self, data: _Optional[bytes] = ..., transport: _Optional[_Union[RawLine.Transport, str]] = ..., peer: _Optional[str] = ..., connection_id: _Optional[int] = ..., line_index: _Optional[int] = ..., packet_index: _Optional[int] = ..., recv_mono_ns: _Optional[int] = ..., recv_wall_ns: _Optional[int] = ..., reject_reason: _Optional[str] = ..., truncated: bool = ...) -> None: ...

class UnityPose(_message.Message):
    __slots__ = ("x", "y", "z", "qx", "qy", "qz", "qw")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    QX_FIELD_NUMBER: _ClassVar[int]
    QY_FIELD_NUMBER: _ClassVar[int]
    QZ_FIELD_NUMBER: _ClassVar[int]
    QW_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ..., qx: _Optional[float] = ..., qy: _Optional[float] = ..., qz: _Optional[float] = ..., qw: _Optional[float] = ...) -> None: ...

class DeviceHeader(_message.Message):
    __slots__ = ("present", "frame", "time_ns")
    PRESENT_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    TIME_NS_FIELD_NUMBER: _ClassVar[int]
    present: bool
    frame: int
    time_ns: int
    def __init__(self, present: bool = ..., frame: _Optional[int] = ..., time_ns: _Optional[int] = ...) -> None: ...

class HandTracking(_message.Message):
    __slots__ = ("side", "dialect", "has_wrist", "wrist", "landmarks", "pinky_shifted", "device", "left_fist", "recv_mono_ns", "connection_id", "parsed_mono_ns")
    class Fist(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        FIST_ABSENT: _ClassVar[HandTracking.Fist]
        FIST_OPEN: _ClassVar[HandTracking.Fist]
        FIST_CLOSED: _ClassVar[HandTracking.Fist]
        FIST_UNKNOWN: _ClassVar[HandTracking.Fist]
    FIST_ABSENT: HandTracking.Fist
    FIST_OPEN: HandTracking.Fist
    FIST_CLOSED: HandTracking.Fist
    FIST_UNKNOWN: HandTracking.Fist
    SIDE_FIELD_NUMBER: _ClassVar[int]
    DIALECT_FIELD_NUMBER: _ClassVar[int]
    HAS_WRIST_FIELD_NUMBER: _ClassVar[int]
    WRIST_FIELD_NUMBER: _ClassVar[int]
    LANDMARKS_FIELD_NUMBER: _ClassVar[int]
    PINKY_SHIFTED_FIELD_NUMBER: _ClassVar[int]
    DEVICE_FIELD_NUMBER: _ClassVar[int]
    LEFT_FIST_FIELD_NUMBER: _ClassVar[int]
    RECV_MONO_NS_FIELD_NUMBER: _ClassVar[int]
    CONNECTION_ID_FIELD_NUMBER: _ClassVar[int]
    PARSED_MONO_NS_FIELD_NUMBER: _ClassVar[int]
    side: Side
    dialect: Dialect
    has_wrist: bool
    wrist: UnityPose
    landmarks: _containers.RepeatedScalarFieldContainer[float]
    pinky_shifted: bool
    device: DeviceHeader
    left_fist: HandTracking.Fist
    recv_mono_ns: int
    connection_id: int
    parsed_mono_ns: int
    def __init__(self, side: _Optional[_Union[Side, str]] = ..., dialect: _Optional[_Union[Dialect, str]] = ..., has_wrist: bool = ..., wrist: _Optional[_Union[UnityPose, _Mapping]] = ..., landmarks: _Optional[_Iterable[float]] = ..., pinky_shifted: bool = ..., device: _Optional[_Union[DeviceHeader, _Mapping]] = ..., left_fist: _Optional[_Union[HandTracking.Fist, str]] = ..., recv_mono_ns: _Optional[int] = ..., connection_id: _Optional[int] = ..., parsed_mono_ns: _Optional[int] = ...) -> None: ...

class HeadPose(_message.Message):
    __slots__ = ("pose", "device", "recv_mono_ns", "connection_id")
    POSE_FIELD_NUMBER: _ClassVar[int]
    DEVICE_FIELD_NUMBER: _ClassVar[int]
    RECV_MONO_NS_FIELD_NUMBER: _ClassVar[int]
    CONNECTION_ID_FIELD_NUMBER: _ClassVar[int]
    pose: UnityPose
    device: DeviceHeader
    recv_mono_ns: int
    connection_id: int
    def __init__(self, pose: _Optional[_Union[UnityPose, _Mapping]] = ..., device: _Optional[_Union[DeviceHeader, _Mapping]] = ..., recv_mono_ns: _Optional[int] = ..., connection_id: _Optional[int] = ...) -> None: ...

class JointState(_message.Message):
    __slots__ = ("group", "names", "position", "velocity", "effort", "effort_unit", "ee_pose", "device_time_ns", "tick")
    GROUP_FIELD_NUMBER: _ClassVar[int]
    NAMES_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    EFFORT_FIELD_NUMBER: _ClassVar[int]
    EFFORT_UNIT_FIELD_NUMBER: _ClassVar[int]
    EE_POSE_FIELD_NUMBER: _ClassVar[int]
    DEVICE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    group: str
    names: _containers.RepeatedScalarFieldContainer[str]
    position: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    effort: _containers.RepeatedScalarFieldContainer[float]
    effort_unit: str
    ee_pose: _containers.RepeatedScalarFieldContainer[float]
    device_time_ns: int
    tick: int
    def __init__(self, group: _Optional[str] = ..., names: _Optional[_Iterable[str]] = ..., position: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., effort: _Optional[_Iterable[float]] = ..., effort_unit: _Optional[str] = ..., ee_pose: _Optional[_Iterable[float]] = ..., device_time_ns: _Optional[int] = ..., tick: _Optional[int] = ...) -> None: ...

class JointCommand(_message.Message):
    __slots__ = ("group", "names", "position", "source", "recv_mono_ns", "parsed_mono_ns", "retargeted_mono_ns", "sent_mono_ns", "reply", "sequence", "velocity", "acceleration", "stream_time_ns", "goal")
    GROUP_FIELD_NUMBER: _ClassVar[int]
    NAMES_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    RECV_MONO_NS_FIELD_NUMBER: _ClassVar[int]
    PARSED_MONO_NS_FIELD_NUMBER: _ClassVar[int]
    RETARGETED_MONO_NS_FIELD_NUMBER: _ClassVar[int]
    SENT_MONO_NS_FIELD_NUMBER: _ClassVar[int]
    REPLY_FIELD_NUMBER: _ClassVar[int]
    SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    STREAM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    GOAL_FIELD_NUMBER: _ClassVar[int]
    group: str
    names: _containers.RepeatedScalarFieldContainer[str]
    position: _containers.RepeatedScalarFieldContainer[float]
    source: str
    recv_mono_ns: int
    parsed_mono_ns: int
    retargeted_mono_ns: int
    sent_mono_ns: int
    reply: str
    sequence: int
    velocity: _containers.RepeatedScalarFieldContainer[float]
    acceleration: _containers.RepeatedScalarFieldContainer[float]
    stream_time_ns: int
    goal: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, group: _Optional[str] = ..., names: _Optional[_Iterable[str]] = ..., position: _Optional[_Iterable[float]] = ..., source: _Optional[str] = ..., recv_mono_ns: _Optional[int] = ..., parsed_mono_ns: _Optional[int] = ..., retargeted_mono_ns: _Optional[int] = ..., sent_mono_ns: _Optional[int] = ..., reply: _Optional[str] = ..., sequence: _Optional[int] = ..., velocity: _Optional[_Iterable[float]] = ..., acceleration: _Optional[_Iterable[float]] = ..., stream_time_ns: _Optional[int] = ..., goal: _Optional[_Iterable[float]] = ...) -> None: ...

class SimState(_message.Message):
    __slots__ = ("tick", "sim_time_ns", "device_time_ns", "qpos")
    TICK_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    DEVICE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    QPOS_FIELD_NUMBER: _ClassVar[int]
    tick: int
    sim_time_ns: int
    device_time_ns: int
    qpos: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, tick: _Optional[int] = ..., sim_time_ns: _Optional[int] = ..., device_time_ns: _Optional[int] = ..., qpos: _Optional[_Iterable[float]] = ...) -> None: ...

class ArmRetarget(_message.Message):
    __slots__ = ("names", "position", "hold", "source_log_time_ns", "target_position", "target_quaternion", "position_error_mm", "orientation_error_deg", "q7", "manipulability", "objective", "branch", "limit_hits", "clamped", "grid_search", "compute_ns", "velocity", "acceleration", "goal")
    NAMES_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    HOLD_FIELD_NUMBER: _ClassVar[int]
    SOURCE_LOG_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    TARGET_POSITION_FIELD_NUMBER: _ClassVar[int]
    TARGET_QUATERNION_FIELD_NUMBER: _ClassVar[int]
    POSITION_ERROR_MM_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_ERROR_DEG_FIELD_NUMBER: _ClassVar[int]
    Q7_FIELD_NUMBER: _ClassVar[int]
    MANIPULABILITY_FIELD_NUMBER: _ClassVar[int]
    OBJECTIVE_FIELD_NUMBER: _ClassVar[int]
    BRANCH_FIELD_NUMBER: _ClassVar[int]
    LIMIT_HITS_FIELD_NUMBER: _ClassVar[int]
    CLAMPED_FIELD_NUMBER: _ClassVar[int]
    GRID_SEARCH_FIELD_NUMBER: _ClassVar[int]
    COMPUTE_NS_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    GOAL_FIELD_NUMBER: _ClassVar[int]
    names: _containers.RepeatedScalarFieldContainer[str]
    position: _containers.RepeatedScalarFieldContainer[float]
    hold: HoldReason
    source_log_time_ns: int
    target_position: _containers.RepeatedScalarFieldContainer[float]
    target_quaternion: _containers.RepeatedScalarFieldContainer[float]
    position_error_mm: float
    orientation_error_deg: float
    q7: float
    manipulability: float
    objective: float
    branch: int
    limit_hits: int
    clamped: bool
    grid_search: bool
    compute_ns: int
    velocity: _containers.RepeatedScalarFieldContainer[float]
    acceleration: _containers.RepeatedScalarFieldContainer[float]
    goal: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, names: _Optional[_Iterable[str]] = ..., position: _Optional[_Iterable[float]] = ..., hold: _Optional[_Union[HoldReason, str]] = ..., source_log_time_ns: _Optional[int] = ..., target_position: _Optional[_Iterable[float]] = ..., target_quaternion: _Optional[_Iterable[float]] = ..., position_error_mm: _Optional[float] = ..., orientation_error_deg: _Optional[float] = ..., q7: _Optional[float] = ..., manipulability: _Optional[float] = ..., objective: _Optional[float] = ..., branch: _Optional[int] = ..., limit_hits: _Optional[int] = ..., clamped: bool = ..., grid_search: bool = ..., compute_ns: _Optional[int] = ..., velocity: _Optional[_Iterable[float]] = ..., acceleration: _Optional[_Iterable[float]] = ..., goal: _Optional[_Iterable[float]] = ...) -> None: ...

class HandRetarget(_message.Message):
    __slots__ = ("side", "names", "position", "raw_position", "hold", "source_log_time_ns", "objective", "evaluations", "fingertip_error_mm", "pinch_error_mm", "projected_pairs", "limit_hits", "compute_ns", "pinch_distance_mm", "pinched")
    SIDE_FIELD_NUMBER: _ClassVar[int]
    NAMES_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    RAW_POSITION_FIELD_NUMBER: _ClassVar[int]
    HOLD_FIELD_NUMBER: _ClassVar[int]
    SOURCE_LOG_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    OBJECTIVE_FIELD_NUMBER: _ClassVar[int]
    EVALUATIONS_FIELD_NUMBER: _ClassVar[int]
    FINGERTIP_ERROR_MM_FIELD_NUMBER: _ClassVar[int]
    PINCH_ERROR_MM_FIELD_NUMBER: _ClassVar[int]
    PROJECTED_PAIRS_FIELD_NUMBER: _ClassVar[int]
    LIMIT_HITS_FIELD_NUMBER: _ClassVar[int]
    COMPUTE_NS_FIELD_NUMBER: _ClassVar[int]
    PINCH_DISTANCE_MM_FIELD_NUMBER: _ClassVar[int]
    PINCHED_FIELD_NUMBER: _ClassVar[int]
    side: Side
    names: _containers.RepeatedScalarFieldContainer[str]
    position: _containers.RepeatedScalarFieldContainer[float]
    raw_position: _containers.RepeatedScalarFieldContainer[float]
    hold: HoldReason
    source_log_time_ns: int
    objective: float
    evaluations: int
    fingertip_error_mm: float
    pinch_error_mm: _containers.RepeatedScalarFieldContainer[float]
    projected_pairs: int
    limit_hits: int
    compute_ns: int
    pinch_distance_mm: _containers.RepeatedScalarFieldContainer[float]
    pinched: _containers.RepeatedScalarFieldContainer[bool]
    def __init__(self, side: _Optional[_Union[Side, str]] = ..., names: _Optional[_Iterable[str]] = ..., position: _Optional[_Iterable[float]] = ..., raw_position: _Optional[_Iterable[float]] = ..., hold: _Optional[_Union[HoldReason, str]] = ..., source_log_time_ns: _Optional[int] = ..., objective: _Optional[float] = ..., evaluations: _Optional[int] = ..., fingertip_error_mm: _Optional[float] = ..., pinch_error_mm: _Optional[_Iterable[float]] = ..., projected_pairs: _Optional[int] = ..., limit_hits: _Optional[int] = ..., compute_ns: _Optional[int] = ..., pinch_distance_mm: _Optional[_Iterable[float]] = ..., pinched: _Optional[_Iterable[bool]] = ...) -> None: ...

class SessionEvent(_message.Message):
    __slots__ = ("kind", "text", "source", "values")
    class Kind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        KIND_UNSPECIFIED: _ClassVar[SessionEvent.Kind]
        SESSION_START: _ClassVar[SessionEvent.Kind]
        SESSION_STOP: _ClassVar[SessionEvent.Kind]
        EPISODE_START: _ClassVar[SessionEvent.Kind]
        EPISODE_END: _ClassVar[SessionEvent.Kind]
        PAUSE: _ClassVar[SessionEvent.Kind]
        RESUME: _ClassVar[SessionEvent.Kind]
        TASK: _ClassVar[SessionEvent.Kind]
        SUCCESS: _ClassVar[SessionEvent.Kind]
        FAILURE: _ClassVar[SessionEvent.Kind]
        NOTE: _ClassVar[SessionEvent.Kind]
        CLUTCH_ENGAGED: _ClassVar[SessionEvent.Kind]
        CLUTCH_RELEASED: _ClassVar[SessionEvent.Kind]
        RECENTRE: _ClassVar[SessionEvent.Kind]
        CLIENT_CONNECTED: _ClassVar[SessionEvent.Kind]
        CLIENT_DISCONNECTED: _ClassVar[SessionEvent.Kind]
        TRACKING_LOST: _ClassVar[SessionEvent.Kind]
        TRACKING_RESTORED: _ClassVar[SessionEvent.Kind]
        ERROR: _ClassVar[SessionEvent.Kind]
        ANCHOR: _ClassVar[SessionEvent.Kind]
        FRAME_SKIPPED: _ClassVar[SessionEvent.Kind]
    KIND_UNSPECIFIED: SessionEvent.Kind
    SESSION_START: SessionEvent.Kind
    SESSION_STOP: SessionEvent.Kind
    EPISODE_START: SessionEvent.Kind
    EPISODE_END: SessionEvent.Kind
    PAUSE: SessionEvent.Kind
    RESUME: SessionEvent.Kind
    TASK: SessionEvent.Kind
    SUCCESS: SessionEvent.Kind
    FAILURE: SessionEvent.Kind
    NOTE: SessionEvent.Kind
    CLUTCH_ENGAGED: SessionEvent.Kind
    CLUTCH_RELEASED: SessionEvent.Kind
    RECENTRE: SessionEvent.Kind
    CLIENT_CONNECTED: SessionEvent.Kind
    CLIENT_DISCONNECTED: SessionEvent.Kind
    TRACKING_LOST: SessionEvent.Kind
    TRACKING_RESTORED: SessionEvent.Kind
    ERROR: SessionEvent.Kind
    ANCHOR: SessionEvent.Kind
    FRAME_SKIPPED: SessionEvent.Kind
    KIND_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    VALUES_FIELD_NUMBER: _ClassVar[int]
    kind: SessionEvent.Kind
    text: str
    source: str
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, kind: _Optional[_Union[SessionEvent.Kind, str]] = ..., text: _Optional[str] = ..., source: _Optional[str] = ..., values: _Optional[_Iterable[float]] = ...) -> None: ...

class CaptureStats(_message.Message):
    __slots__ = ("counters", "queue_depth")
    class Counter(_message.Message):
        __slots__ = ("name", "value")
        NAME_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        name: str
        value: int
        def __init__(self, name: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    QUEUE_DEPTH_FIELD_NUMBER: _ClassVar[int]
    counters: _containers.RepeatedCompositeFieldContainer[CaptureStats.Counter]
    queue_depth: int
    def __init__(self, counters: _Optional[_Iterable[_Union[CaptureStats.Counter, _Mapping]]] = ..., queue_depth: _Optional[int] = ...) -> None: ...
