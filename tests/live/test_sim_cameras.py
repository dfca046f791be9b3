"""Live teleop on a sim robot server that cannot keep real time (every tick costs ~2 ms of host
time): the session still renders to one frame per 1/30 s of simulated time, and exports with a
frame for every tick of every camera, nothing filled."""

from __future__ import annotations

import time

import numpy as np
import pytest

from levr_log.capture.sim_quest.motion import orange_cube
from levr_log.export import ExportRequest, export
from levr_log.export.provenance import read_provenance
from levr_log.export.streams import load_session
from levr_log.render import render_session
from levr_log.robot import build_server
from tests.live.helpers import run_live

pytestmark = pytest.mark.slow


@pytest.fixture
def slow_sim_server():
    s = build_server("sim", port=0)
    backend = s.loop.backend
    step = backend.step

    def slow_step():
        time.sleep(0.001)  # a machine far too busy for a 1 kHz sim
        return step()

    backend.step = slow_step
    s.start()
    yield s
    s.close()


def test_a_sim_running_late_gives_every_camera_tick_its_frame(slow_sim_server, tmp_path):
    run = run_live(tmp_path / "late.mcap", slow_sim_server.port, orange_cube(seed=0), seconds=4.0, sim_cameras=True,
                   stop_when_streamed=True)
    assert run.summary.counters["sent"] > 20  # how many were superseded by newer frames is the machine's speed
    s = load_session(run.out)
    sim_s = (s.sim.sim_ns[-1] - s.sim.sim_ns[0]) / 1e9
    host_s = (s.sim.host_ns[-1] - s.sim.host_ns[0]) / 1e9
    assert host_s > 1.3 * sim_s, (host_s, sim_s)  # it really ran late
    cams = render_session(run.out)
    _, host = s.sim.frames(30.0)
    assert set(cams.frames.values()) == {host.size} and cams.skipped == 0
    root = tmp_path / "ds"
    # The default rules: a sim session's ages and gaps are judged in simulated time, so however late
    # the sim ran (beside two CPU hogs its 10 ms between hand states took over 50 ms of the host's)
    # nothing is refused.
    export(ExportRequest([run.out], repo_id="local/late", root=root, cameras=[cams.output]))
    ep = read_provenance(root)["episodes"][0]
    for f in ep["features"]:
        if f["feature"].startswith("camera "):
            assert f["bad_ticks"] == 0 and f["filled_ticks"] == 0, f
    assert ep["frames"] > 0.5 * 30 * sim_s  # the teleoperated part of it
    assert np.isfinite(ep["t0_ns"])
