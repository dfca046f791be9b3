"""Session metadata: what every levr file says about where it came from."""

from __future__ import annotations

import datetime as dt
import hashlib
import os
import platform
import socket
import sys
from pathlib import Path

SESSION_METADATA = "levr.session"
DERIVED_METADATA = "levr.derived"
# What `levr render` should draw for a sim session: the camera views asked for at capture.
RENDER_METADATA = "levr.render"
# The robot a session was recorded with (levr_log/embodiment): name, hash; the resolved YAML is the
# attachment EMBODIMENT_ATTACHMENT.
EMBODIMENT_METADATA = "levr.embodiment"
EMBODIMENT_ATTACHMENT = "embodiment.yaml"
# The MJCF a sim session's robot server ran (what `levr render` draws the logged state with).
SCENE_ATTACHMENT = "scene.xml"


def session_metadata(
    *,
    start_wall_ns: int,
    dialect: str = "",
    pinky_shifted: bool | None = None,
    task: str = "",
    kind: str = "capture",
    extra: dict[str, str] | None = None,
) -> dict[str, str]:
    """The `levr.session` metadata record of a recorded session."""
    from levr_log import __version__

    record = {
        "levr_version": __version__,
        "kind": kind,
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "start_time_ns": str(start_wall_ns),
        "start_time": dt.datetime.fromtimestamp(start_wall_ns / 1e9, dt.UTC).isoformat(),
        "dialect": dialect,
        "pinky_shifted": "" if pinky_shifted is None else str(bool(pinky_shifted)).lower(),
        "task": task,
    }
    record.update(extra or {})
    return record


def file_sha256(path: str | os.PathLike[str], chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(Path(path), "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()
