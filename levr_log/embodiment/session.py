"""The embodiment a recorded session was made with: written by capture and teleop (name, hash, the
resolved YAML as an attachment, the robot's URDF for viewers), read back by every later stage.
Sessions from before embodiments existed are the default, franka_xhand."""

from __future__ import annotations

import os

from levr_log.embodiment.model import DEFAULT, EmbodimentError, Robot, load_embodiment, parse_embodiment
from levr_log.log import LogFile
from levr_log.log.metadata import EMBODIMENT_ATTACHMENT, EMBODIMENT_METADATA


def record(robot: Robot) -> tuple[dict[str, str], dict[str, bytes]]:
    """(metadata record, attachments) that say which robot a session was recorded with."""
    meta = {"name": robot.name, "hash": robot.hash, "action_hash": robot.action_hash, "source": robot.source,
            "robot_type": robot.spec.robot_type,
            "arm_joints": ",".join(robot.arm_joints), "ee_joints": ",".join(robot.ee_joints),
            "end_effector": robot.ee_kind}
    return meta, {EMBODIMENT_ATTACHMENT: robot.to_yaml().encode(), f"{robot.name}.urdf": robot.urdf_text().encode()}


def session_embodiment(path: str | os.PathLike[str] | LogFile) -> Robot:
    """The robot of a session (or of a derived file that names one), else franka_xhand."""
    if isinstance(path, LogFile):
        return _from(path)
    with LogFile(path) as lf:
        return _from(lf)


def _from(lf: LogFile) -> Robot:
    record = lf.metadata().get(EMBODIMENT_METADATA)
    if record is None:
        return load_embodiment(DEFAULT)
    data = lf.attachment(EMBODIMENT_ATTACHMENT)
    if data is None:
        raise EmbodimentError(f"{lf.path}: names embodiment {record.get('name')!r} but lacks its {EMBODIMENT_ATTACHMENT}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise EmbodimentError(f"{lf.path}: its {EMBODIMENT_ATTACHMENT} is not text (the attachment is damaged)") from None
    return parse_embodiment(text, source=f"{lf.path}: {EMBODIMENT_ATTACHMENT}", label=record.get("name", "recorded"))


def embodiment_arg(spec: str | os.PathLike[str] | None, session: str | os.PathLike[str] | None = None) -> Robot:
    """`--embodiment NAME|FILE`, else the session's, else the default."""
    if spec is not None:
        return load_embodiment(spec)
    if session is not None:
        return session_embodiment(session)
    return load_embodiment(DEFAULT)
