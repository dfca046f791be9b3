"""Any levr embodiment over levr's robot client; its features come from the embodiment.

Observation: `observation.state` in one of levr's export presets (`levr`: arm pos, vel, flange pose
16 (column-major), end-effector pos and effort, named by the embodiment's joints; `joints`: only the
pos/vel channels LeRobot 0.6's rollout passes to a policy; for the Franka + XHand `lefranx`, the
reference's 54-D layout and the default) plus cameras; action: one target per arm and end-effector
joint, named as `levr_log.export.presets.lerobot_action_names` says (the reference's index names for
the Franka + XHand, `<joint>.pos` for every other robot), so a `lerobot-record` dataset and a
`levr export` dataset of the same robot are interchangeable. `name` (LeRobot's robot_type) is the
embodiment's `robot_type` (the reference's `franka_fer_xhand` for the Franka + XHand).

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

from lerobot_robot_levr.config_levr import LevrFrankaXHandConfig, LevrRobotConfig
from levr_log.embodiment import load_embodiment
from levr_log.errors import UserError
from levr_log.export.presets import LEFRANX, LEFRANX_ROBOT_TYPE, lerobot_action_names, preset
from levr_log.live.run import embodiment_for
from levr_log.robot.client import RobotClient, RobotError

log = logging.getLogger(__name__)


class LevrRobot(Robot):
    config_class = LevrRobotConfig
    name = "levr"

    def __init__(self, config: LevrRobotConfig) -> None:
        try:
            self.embodiment = load_embodiment(config.embodiment)
            lefranx = self.embodiment.spec.robot_type == LEFRANX_ROBOT_TYPE
            self.state_layout = config.state or ("lefranx" if lefranx else "levr")
            self.state_names = preset(self.state_layout, self.embodiment).state_names
        except UserError as e:
            raise ValueError(str(e)) from None  # LeRobot's CLIs show a ValueError as one line
        self.name = self.embodiment.spec.robot_type  # LeRobot writes it as the dataset's robot_type
        super().__init__(config)
        self.config = config
        self.action_names = lerobot_action_names(self.embodiment)
        # sim camera name → dataset key: the reference's (third_person → tpv) for the Franka + XHand
        self._renames = dict(LEFRANX.camera_renames) if lefranx else {}
        self.arm_dof = self.embodiment.arm_dof
        self.cameras = make_cameras_from_configs(config.cameras)
        self.client: RobotClient | None = None
        self._sim = None
        self._limits: tuple[np.ndarray, np.ndarray] | None = None
        self._last_sent: dict[str, float] | None = None
        self.refused = 0

    # -- features -------------------------------------------------------------------------------
    @cached_property
    def _camera_keys(self) -> dict[str, str]:
        keys = {c: self._renames.get(c, c) for c in self.config.sim_cameras}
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
        return dict.fromkeys(self.action_names, float)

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
        robot = self.embodiment
        try:
            embodiment_for(self.config.embodiment, client.info)
            if robot.ee_dof and client.hand_dof != robot.ee_dof:
                raise UserError(f"the robot server at {client.address} has no {robot.ee_dof}-joint end effector "
                                f"({client.mode} mode); {robot.name} needs `levr serve-robot` (extended protocol)")
        except UserError as e:
            client.close()
            raise ConnectionError(str(e)) from None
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
        if self.state_layout == "joints":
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
            q = np.array([float(action[n]) for n in self.action_names])
        except (KeyError, TypeError, ValueError) as e:
            return self._hold(f"action is missing or has a bad value ({e})")
        if not np.all(np.isfinite(q)):
            return self._hold("action has a non-finite value")
        lo, hi = self._limits
        q = np.clip(q, lo, hi)
        if self.config.max_relative_target is not None:
            # From the last target, or (the first action) from where the robot is, as LeRobot's
            # followers do: a first action far away must not go out whole either.
            if self._last_sent is not None:
                prev = np.array([self._last_sent[n] for n in self.action_names])
            else:
                try:
                    prev = self._measured(client)
                except RobotError as e:
                    return self._hold(str(e))
            step = self.config.max_relative_target
            q = np.clip(q, prev - step, prev + step)
        try:
            client.set_all(q[:self.arm_dof], q[self.arm_dof:])
        except RobotError as e:
            return self._hold(str(e))
        self._last_sent = {n: float(v) for n, v in zip(self.action_names, q, strict=True)}
        return dict(self._last_sent)

    def _hold(self, why: str) -> dict:
        """Send nothing (the robot keeps its last target); report what is in force."""
        self.refused += 1
        log.warning("%s: not sent, holding: %s", self, why)
        if self._last_sent is not None:
            return dict(self._last_sent)
        q = self._measured(self._require())
        return {n: float(v) for n, v in zip(self.action_names, q, strict=True)}

    def _measured(self, client: RobotClient) -> np.ndarray:
        arm = client.get_state().q
        return np.concatenate([arm, client.get_hand_state().q]) if self.embodiment.ee_dof else arm


class LevrFrankaXHand(LevrRobot):
    """`--robot.type=levr_franka_xhand`: the Franka + XHand, as earlier levr releases named it."""

    config_class = LevrFrankaXHandConfig


