import os

import pytest
from hypothesis import settings

# MuJoCo picks its GL backend when first imported; headless machines need EGL.
os.environ.setdefault("MUJOCO_GL", "egl")

# Hypothesis fails an example that takes over 200 ms by default: a timing test in disguise, which
# a busy machine fails. The examples' results are what the property tests assert, not their speed.
settings.register_profile("levr", deadline=None)
settings.load_profile("levr")


@pytest.fixture
def sim_server():
    """levr's sim robot server on a free port (tests/plugins overrides it with a `levr serve-robot` process)."""
    from levr_log.robot import build_server  # imported here so the MUJOCO_GL default above comes first

    s = build_server("sim", port=0).start()
    yield s
    s.close()
