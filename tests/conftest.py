import os

import pytest

# MuJoCo picks its GL backend when first imported; headless machines need EGL.
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def sim_server():
    """levr's sim robot server on a free port (tests/plugins overrides it with a `levr serve-robot` process)."""
    from levr_log.robot import build_server  # imported here so the MUJOCO_GL default above comes first

    s = build_server("sim", port=0).start()
    yield s
    s.close()
