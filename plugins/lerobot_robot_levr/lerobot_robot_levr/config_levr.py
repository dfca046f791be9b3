from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots import RobotConfig


@RobotConfig.register_subclass("levr")
@dataclass(kw_only=True)
class LevrRobotConfig(RobotConfig):
    """Any levr embodiment behind a levr robot I/O server (`levr serve-robot --embodiment NAME`).

    The default is the embedded sim on loopback, with the sim's three cameras rendered in this
    process from the server's scene state. For a real robot, point `host`/`port` at its server, set
    `sim_cameras=[]` and give LeRobot camera configs in `cameras`.
    """

    # A built-in (`levr embodiments`) or an embodiment YAML file; the server must run the same robot.
    embodiment: str = "franka_xhand"
    host: str = "127.0.0.1"
    port: int = 5000
    # Shared secret of a server bound to a non-loopback address (or LEVR_ROBOT_SECRET).
    secret: str | None = None
    # Scene cameras of the sim backend to render.
    sim_cameras: list[str] = field(default_factory=lambda: ["overhead", "third_person", "wrist"])
    camera_width: int = 320
    camera_height: int = 240
    # Real cameras (LeRobot camera configs, e.g. {type: opencv, index_or_path: 0, ...}).
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    # observation.state layout, named like levr's export presets: "levr" (named by the embodiment's
    # joints, with the flange pose and end-effector effort), "joints" (only .pos/.vel channels — what
    # lerobot-rollout in LeRobot 0.6 feeds a policy) or, for the Franka + XHand, "lefranx" (the
    # reference's 54-D state). None: lefranx for the Franka + XHand, levr for any other robot.
    state: str | None = None
    # Largest change of any joint target per send_action (rad), like LeRobot's followers; None = off.
    max_relative_target: float | None = None
    # A slow move to this arm pose (rad, one per arm joint) on connect, before anything else is sent.
    start_pose: list[float] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.state not in (None, "levr", "lefranx", "joints"):
            raise ValueError(f"robot.state must be 'levr', 'lefranx' or 'joints', not {self.state!r}")


@RobotConfig.register_subclass("levr_franka_xhand")
@dataclass(kw_only=True)
class LevrFrankaXHandConfig(LevrRobotConfig):
    """The Franka + XHand (`--robot.type=levr --robot.embodiment=franka_xhand`), under the name
    earlier levr releases used."""

    embodiment: str = "franka_xhand"
