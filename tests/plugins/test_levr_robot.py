"""levr's LeRobot robot for any embodiment, in process against a real sim robot server."""

from __future__ import annotations

import numpy as np
import pytest
from lerobot_robot_levr import LevrFrankaXHand, LevrFrankaXHandConfig, LevrRobot, LevrRobotConfig

from levr_log.embodiment import load_embodiment
from levr_log.export.presets import LEFRANX, preset
from levr_log.robot import build_server
from tests.fixtures.wait import wait_until


@pytest.fixture
def server(request):
    s = build_server("sim", port=0, embodiment=request.param).start()
    yield s
    s.close()


def test_features_come_from_the_embodiment():
    ur5 = LevrRobot(LevrRobotConfig(embodiment="ur5_allegro", sim_cameras=[]))
    robot = load_embodiment("ur5_allegro")
    assert list(ur5.action_features) == [f"{n}.pos" for n in robot.arm_joints + robot.ee_joints]
    assert list(ur5.observation_features) == list(preset("levr", robot).state_names)
    assert ur5.name == robot.spec.robot_type
    # The Franka + XHand keeps the reference's names under both robot types.
    for r in (LevrRobot(LevrRobotConfig(sim_cameras=[])), LevrFrankaXHand(LevrFrankaXHandConfig(sim_cameras=[]))):
        assert list(r.action_features) == list(LEFRANX.action_names)
        assert list(r.observation_features) == list(LEFRANX.state_names) and r.name == "franka_fer_xhand"


def test_a_bad_embodiment_or_layout_is_one_sentence():
    with pytest.raises(ValueError, match="lefranx preset is the Franka \\+ XHand reference schema"):
        LevrRobot(LevrRobotConfig(embodiment="so101", state="lefranx", sim_cameras=[]))
    with pytest.raises(ValueError, match="no_such_robot"):
        LevrRobot(LevrRobotConfig(embodiment="no_such_robot", sim_cameras=[]))


@pytest.mark.parametrize("server", ["so101"], indirect=True)
def test_so101_on_levr_server_moves_and_renders(server):
    robot = load_embodiment("so101")
    r = LevrRobot(LevrRobotConfig(embodiment="so101", port=server.port, sim_cameras=["overhead"],
                                  camera_width=64, camera_height=48, max_relative_target=0.05))
    r.connect()
    try:
        obs = r.get_observation()
        assert obs["overhead"].shape == (48, 64, 3)
        q0 = np.array([obs[f"{n}.pos"] for n in robot.arm_joints])
        target = {f"{n}.pos": float(v) for n, v in zip(robot.arm_joints, q0 + 0.2, strict=True)} | {"gripper.pos": 0.5}
        sent = r.send_action(target)
        # max_relative_target: one step moves each joint at most 0.05 rad from the last target.
        assert np.allclose([sent[f"{n}.pos"] for n in robot.arm_joints], q0 + 0.05, atol=1e-6)
        assert wait_until(lambda: abs(r.client.get_state().q[0] - (q0[0] + 0.05)) < 0.01)
        # A bad action is not sent: the last target stays in force.
        held = r.send_action({"shoulder_pan.pos": float("nan")})
        assert held == sent and r.refused == 1
    finally:
        r.disconnect()


@pytest.mark.parametrize("server", ["ur5_allegro"], indirect=True)
def test_connecting_to_a_server_of_another_robot_is_refused(server):
    r = LevrRobot(LevrRobotConfig(embodiment="so101", port=server.port, sim_cameras=[]))
    with pytest.raises(ConnectionError, match="runs ur5_allegro, not so101"):
        r.connect()
    assert not r.is_connected
