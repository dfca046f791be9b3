"""The franka backend (franky) through levr's server, against franky-sim: a simulated FR3 that
speaks libfranka's network protocol — the real driver stack, only the arm is simulated.

(franky-control 2.x bundles libfranka 0.21, which drives the FR3; franky-sim simulates one.)
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from levr_log.robot import RobotClient, build_server
from tests.fixtures.wait import wait_until


@pytest.fixture(scope="module")
def fr3():
    from franky_sim import SimulationServer  # dev extra, like franky-control
    from franky_sim.mujoco_simulator import MujocoSimulator

    with MujocoSimulator(enable_visualization=False) as sim:
        robot = sim.add_robot()
        with SimulationServer(sim) as server:
            server.run_async()
            yield robot.hostname


def near(c, target, send) -> bool:
    """`send()` at 30 Hz until the arm is within 20 mrad of `target` (or a minute passed)."""
    return wait_until(lambda: np.abs(c.get_state().q - target).max() < 2e-2, 60, every_s=1 / 30, each=send)


def at_rest(c) -> bool:
    """The measured joints stopped changing (polled: franky-sim's dq is too noisy to say)."""
    last = [c.get_state().q]

    def still() -> bool:  # over the last quarter of a second
        q = c.get_state().q
        moved, last[0] = np.abs(q - last[0]).max(), q
        return moved < 1e-3

    time.sleep(0.25)
    return wait_until(still, 60, every_s=0.25)


@pytest.mark.slow
def test_franka_backend_serves_the_protocol(fr3):
    server = build_server("franka", port=0, robot_ip=fr3, realtime_kernel=False).start()
    try:
        with RobotClient(port=server.port) as c:
            assert c.mode == "extended" and c.info.backend == "franka" and c.hand_dof == 0
            s0 = c.get_state()
            assert s0.T_base_ee.shape == (4, 4) and abs(s0.T_base_ee[3, 3] - 1) < 1e-9
            start = s0.q + np.array([0.05, -0.05, 0.05, -0.05, 0.05, 0.05, 0.05])
            assert c.move_to_start(start, timeout_s=60).clamped == ()
            assert np.abs(c.get_state().q - start).max() < 2e-3
            target = start + 0.1
            # Streamed at 30 Hz, like teleop, until it arrived (within 20 mrad of the 100): franky-sim is
            # a Python MuJoCo server that lags on a busy machine, so not for a fixed number of seconds.
            assert near(c, target, lambda: c.set_all(target))
            # Heading back (under way, however late franky-sim starts), then a controlled stop, then hold.
            away = np.abs(c.get_state().q - start).max()
            assert wait_until(lambda: np.abs(c.get_state().q - start).max() < away - 5e-3, 60, every_s=1 / 30,
                              each=lambda: c.set_arm(start))
            c.stop()
            assert at_rest(c)
            held = c.get_state().q
            time.sleep(0.5)  # a window to see it stay put
            assert np.abs(c.get_state().q - held).max() < 1e-2  # it holds (franky-sim's dq is noisy)
            assert np.abs(held - start).max() > 0.01  # it stopped short of the target it was heading to
            assert near(c, target, lambda: c.set_arm(target))  # and it moves again after a stop
    finally:
        server.close()
