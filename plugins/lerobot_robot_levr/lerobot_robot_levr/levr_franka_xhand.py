"""The Franka + XHand composite over levr's robot client, in the reference (lefranx) layout.

Observation: `observation.state` = arm pos 7, arm vel 7, O_T_EE 16 (column-major), hand pos 12,
hand effort 12 (what the reference calls "torque") — or, with `state="joints"`, only the pos/vel
channels that LeRobot 0.6's rollout passes to a policy — plus cameras; action: 7 arm + 12 hand joint
targets — the names of levr's `lefranx` export preset, so a `lerobot-record` dataset and a
`levr export --preset lefranx` dataset are interchangeable. `name` is the reference's
`franka_fer_xhand`, which LeRobot writes as the dataset's robot_type.

Fail closed: an action with a missing or non-finite value is not sent (the robot holds its last
target and the server's watchdog holds after 0.5 s); targets are clipped to the server's limits.
"""

from __future__ import annotations

import logging
from functools import cached_property

import numpy as np
from lerobot.cameras import make_cameras_from_configs
from lerobot.robots import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_robot_levr.config_levr_franka_xhand import LevrFrankaXHandConfig
from levr_log.embodiment import load_embodiment
from levr_log.export.presets import LEFRANX, preset
from levr_log.robot.client import RobotClient, RobotError

log = logging.getLogger(__name__)

ARM_DOF, HAND_DOF = 7, 12
ACTION_NAMES = LEFRANX.action_names
CAMERA_KEYS = dict(LEFRANX.camera_renames)  # sim camera name → the reference's key (third_person → tpv)


class LevrFrankaXHand(Robot):
    config_class = LevrFrankaXHandConfig
    name = "franka_fer_xhand"

    def __init__(self, config: LevrFrankaXHandConfig) -> None:
        super().__init__(config)
        self.config = config
        self.cameras = make_cameras_from_configs(config.cameras)
        self.client: RobotClient | None = None
        self._sim = None
        self._limits: tuple[np.ndarray, np.ndarray] | None = None
        self._last_sent: dict[str, float] | None = None
        self.refused = 0
        self.state_names = preset(config.state, load_embodiment("franka_xhand")).state_names

    # -- features -------------------------------------------------------------------------------
    @cached_property
    def _camera_keys(self) -> dict[str, str]:
        keys = {c: CAMERA_KEYS.get(c, c) for c in self.config.sim_cameras}
        keys.update({c: c for c in self.config.cameras})
        return keys

    @property
    def observation_features(self) -> dict:
        feats: dict = dict.fromkeys(self.state_names, float)
        for cam, key in self._camera_keys.items():
            if cam in self.config.cameras:
                c = self.config.cameras[cam]
                feats[key] = (c.height, c.width, 3)
            else:
                feats[key] = (self.config.camera_height, self.config.camera_width, 3)
        return feats

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    # -- connection -----------------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        return self.client is not None and all(c.is_connected for c in self.cameras.values())

    @property
    def is_calibrated(self) -> bool:
        return True  # joint encoders are absolute; nothing to calibrate here

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def connect(self, calibrate: bool = True) -> None:
        if self.client is not None:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        cfg = self.config
        try:
            client = RobotClient.shared(cfg.host, cfg.port, secret=cfg.secret)
        except RobotError as e:
            raise ConnectionError(f"{e} (start one with `levr serve-robot`)") from None
        if client.hand_dof != HAND_DOF:
            client.close()
            raise ConnectionError(
                f"the robot server at {client.address} has no {HAND_DOF}-DOF hand ({client.mode} mode); "
                "the XHand needs `levr serve-robot` (extended protocol)"
            )
        if cfg.sim_cameras and client.info.backend != "sim":
            client.close()
            raise ConnectionError(
                f"sim cameras need the sim backend, but {client.address} runs {client.info.backend!r}: "
                "pass --robot.sim_cameras='[]' and real cameras in --robot.cameras"
            )
        lim = client.limits()
        self._limits = (np.concatenate([lim.arm_min, lim.hand_min]), np.concatenate([lim.arm_max, lim.hand_max]))
        if cfg.sim_cameras:
            from lerobot_robot_levr.sim_cameras import SimCameraRig

            try:
                self._sim = SimCameraRig(client.sim_scene(), cfg.sim_cameras, cfg.camera_width, cfg.camera_height)
            except (RobotError, ValueError):
                client.close()
                raise
        for cam in self.cameras.values():
            cam.connect()
        self.client = client
        if cfg.start_pose is not None:
            client.move_to_start(np.asarray(cfg.start_pose, dtype=float))
        log.info("%s connected to %s (%s mode, backend %s)", self, client.address, client.mode, client.info.backend)

    def disconnect(self) -> None:
        if self.client is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        try:
            self.client.stop()  # hold where it is (controlled stop), whatever the caller does next
        except RobotError as e:
            log.warning("stop on disconnect failed: %s (the server holds on its own)", e)
        self.client.close()
        self.client = None
        for cam in self.cameras.values():
            cam.disconnect()
        if self._sim is not None:
            self._sim.close()
            self._sim = None

    # -- I/O ------------------------------------------------------------------------------------
    def _require(self) -> RobotClient:
        if self.client is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        return self.client

    def get_observation(self) -> dict:
        client = self._require()
        arm = client.get_state()
        hand = client.get_hand_state()
        if self.config.state == "joints":
            values = np.concatenate([arm.q, arm.dq, hand.q, hand.dq])
        else:
            values = np.concatenate([arm.q, arm.dq, arm.T_base_ee.ravel(order="F"), hand.q, hand.effort])
        obs: dict = {name: float(v) for name, v in zip(self.state_names, values, strict=True)}
        if self._sim is not None:
            for cam, image in self._sim.render(client.sim_qpos()).items():
                obs[self._camera_keys[cam]] = image
        for cam, device in self.cameras.items():
            obs[self._camera_keys[cam]] = device.async_read()
        return obs

    def send_action(self, action: dict) -> dict:
        client = self._require()
        try:
            q = np.array([float(action[n]) for n in ACTION_NAMES])
        except (KeyError, TypeError, ValueError) as e:
            return self._hold(f"action is missing or has a bad value ({e})")
        if not np.all(np.isfinite(q)):
            return self._hold("action has a non-finite value")
        lo, hi = self._limits
        q = np.clip(q, lo, hi)
        if self.config.max_relative_target is not None and self._last_sent is not None:
            prev = np.array([self._last_sent[n] for n in ACTION_NAMES])
            step = self.config.max_relative_target
            q = np.clip(q, prev - step, prev + step)
        try:
            client.set_all(q[:ARM_DOF], q[ARM_DOF:])
        except RobotError as e:
            return self._hold(str(e))
        self._last_sent = {n: float(v) for n, v in zip(ACTION_NAMES, q, strict=True)}
        return dict(self._last_sent)

    def _hold(self, why: str) -> dict:
        """Send nothing (the robot keeps its last target); report what is in force."""
        self.refused += 1
        log.warning("%s: not sent, holding: %s", self, why)
        if self._last_sent is not None:
            return dict(self._last_sent)
        client = self._require()
        arm, hand = client.get_state(), client.get_hand_state()
        return {n: float(v) for n, v in zip(ACTION_NAMES, np.concatenate([arm.q, hand.q]), strict=True)}


