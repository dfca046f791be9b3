from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators import TeleoperatorConfig


@TeleoperatorConfig.register_subclass("levr_vr")
@dataclass(kw_only=True)
class LevrVRConfig(TeleoperatorConfig):
    """Meta Quest hand tracking → levr's retargeting pipeline → the embodiment's joint targets.

    Listens for the headset like `levr capture` (TCP 8000 / UDP 9000 on loopback by default;
    `adb reverse tcp:8000 tcp:8000` for a USB headset) and writes levr's raw MCAP, one file per
    LeRobot episode, so a `lerobot-record` dataset can be re-retargeted later with `levr retarget`.

    Actions: franka_xhand keeps the reference names (arm_joint_i.pos, hand_joint_i.pos); any other
    embodiment gives `<joint>.pos` for its arm joints then its end-effector joints, in radians — or,
    driving one of LeRobot's own arms (`--robot.type=so101_follower`), that arm's `<motor>.pos` in
    its units (degrees or −100…100, gripper 0…100) from its LeRobot calibration.
    """

    tcp_port: int | None = 8000
    udp_port: int | None = 9000
    bind: str = "127.0.0.1"
    # The robot: a built-in embodiment (franka_xhand, fr3_xhand, panda_gripper, ur5_allegro, so101)
    # or an embodiment YAML file.
    embodiment: str = "franka_xhand"
    # Retargeting parameters: a YAML file or a shipped name; default: the embodiment's own set.
    params: str | None = None
    # levr's robot I/O server: anchors use its measured pose, and its 1 kHz state goes to the MCAP.
    # Default: 127.0.0.1:5000, except when driving one of LeRobot's own arms, which has no levr
    # server. "" or "none": no server — anchor at the embodiment's home pose (then at the last
    # target), hold at home before the first tracking frame, record no robot state.
    robot: str | None = None
    secret: str | None = None
    record_robot_state: bool = True
    # Where the raw MCAP files go; default: beside the dataset (<dataset root>_levr_raw/), or
    # ./levr_raw when no dataset root is known.
    log_dir: str | None = None
    # None: from the app dialect (legacy builds send the little finger shifted).
    pinky_shifted: bool | None = None
    # -- LeRobot's own arms (so100_follower / so101_follower) ------------------------------------------
    # "auto": LeRobot units when the command line's --robot.type is one of LeRobot's arms levr knows,
    # or a calibration is given; "lerobot": always; "rad": never (radians for levr's robot plugin).
    units: str = "auto"
    # The arm's LeRobot calibration: its JSON file, or a robot id looked up where LeRobot keeps it
    # ($HF_LEROBOT_CALIBRATION/robots/so_follower/<id>.json). Default: the command line's --robot.id
    # (and --robot.calibration_dir), i.e. the very file the LeRobot robot class reads.
    calibration: str | None = None
    # As LeRobot's SO101FollowerConfig: degrees (True) or −100…100 (False) for the body joints.
    # Default: the command line's --robot.use_degrees, else True (LeRobot's default).
    use_degrees: bool | None = None
