from __future__ import annotations

import pytest

from tests.fixtures.sessions import SessionSpec, build_session


@pytest.fixture(scope="session")
def late_sim_session(tmp_path_factory):
    """2 s of host time of a sim that ran at 1/1.3 of real time, with actions and robot state."""
    d = tmp_path_factory.mktemp("sim")
    return build_session(d / "late.mcap", SessionSpec(seconds=2.0, sim=True, sim_slowdown=1.3, retarget=True))
