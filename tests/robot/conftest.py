from __future__ import annotations

import pytest

from levr_log.robot import build_server
from tests.robot.reference_server import ReferenceServer


@pytest.fixture
def reference():
    s = ReferenceServer()
    yield s
    s.close()


@pytest.fixture
def fast_server():
    s = build_server("sim", port=0, realtime=False).start()
    yield s
    s.close()
