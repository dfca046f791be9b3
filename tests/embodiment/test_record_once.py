"""Record once, make datasets for each of your robots: one 20 s stand-in-Quest session → retargeted
onto every built-in → replayed into that robot's MuJoCo scene with a log → exported with that
robot's rendered camera → a LeRobot dataset whose actions and state carry its joint names."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from levr_log.embodiment import builtin_names, load_embodiment
from levr_log.export import ExportRequest, export
from levr_log.replay.actions import load_actions
from levr_log.replay.mujoco import replay_mujoco
from levr_log.retarget import load_params, retarget_session
from tests.fixtures.sessions import build_session

# Stated bounds (docs/embodiments.md): the joints' own tracking of the server's 1 kHz setpoints in
# MuJoCo, and the commanded-vs-measured error, which adds the Ruckig limits' lag.
SERVO_RMS_RAD = 0.03
ARM_RMS_RAD = 0.1


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return build_session(tmp_path_factory.mktemp("once") / "s.mcap", seconds=20.0, hands=("right", "left"), cameras=())


@pytest.mark.parametrize("name", builtin_names())
def test_one_recording_becomes_a_dataset_for_each_robot(session, name, tmp_path):
    robot = load_embodiment(name)
    derived = tmp_path / f"s.retarget.{name}.mcap"
    r = retarget_session(session, load_params(robot.spec.params), derived, robot=robot)
    assert r.metrics.frames == 1400
    actions = load_actions(session, derived, robot)
    assert actions.robot.name == name
    log = tmp_path / f"replay.{name}.mcap"
    res = replay_mujoco(actions, cameras=("third_person",), log=log)
    arm_rms, _ = res.tracking.group(robot.arm_joints)
    servo_rms, _ = res.servo.group(robot.arm_joints)
    assert servo_rms < SERVO_RMS_RAD and arm_rms < ARM_RMS_RAD, (servo_rms, arm_rms)

    root = tmp_path / "ds"
    export(ExportRequest([log], repo_id=f"local/{name}", root=root, fps=15))  # the camera rendered on the fly
    ds = LeRobotDataset(f"local/{name}", root=root, video_backend="pyav")
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == robot.spec.robot_type
    names = list(ds.meta.features["action"]["names"])
    assert names == [f"{j}.pos" for j in robot.joint_names] or names == list(robot.joint_names), names
    assert ds.num_frames >= 15 * 19
    frame = ds[ds.num_frames // 2]
    img = frame["observation.images.third_person"]
    assert tuple(img.shape[-2:]) == (240, 320) and float(img.std()) > 0.01  # that robot's scene, drawn
    a = frame["action"].numpy()
    assert a.shape == (len(robot.joint_names),) and np.isfinite(a).all()
