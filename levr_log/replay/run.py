"""`levr replay`: pick the target, play, and summarise on one screen."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from levr_log.errors import UserError
from levr_log.replay.actions import load_actions
from levr_log.replay.mujoco import CAMERAS, replay_mujoco
from levr_log.replay.result import ReplayResult


def parse_cameras(text: str) -> tuple[str, ...]:
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    if not names:
        raise UserError("--cameras needs at least one camera name (e.g. overhead,third_person,wrist)")
    return names


def run_replay(
    session: Path,
    *,
    retargeted: Path | None = None,
    to: str = "mujoco",
    host: str = "127.0.0.1",
    port: int = 5000,
    secret: str | None = None,
    speed: float = 1.0,
    render: Path | None = None,
    cameras: str = ",".join(CAMERAS),
    log: Path | None = None,
    yes: bool = False,
    ask: Callable[[str], bool] | None = None,
    progress: Callable[[int, int], None] | None = None,
    embodiment: str | None = None,
) -> ReplayResult:
    from levr_log.embodiment import load_embodiment

    actions = load_actions(session, retargeted, load_embodiment(embodiment) if embodiment else None)
    if to == "mujoco":
        return replay_mujoco(actions, speed=speed, render=render, cameras=parse_cameras(cameras), log=log,
                             progress=progress)
    if to == "robot":
        if render:
            raise UserError("--render works with --to mujoco only (a robot's cameras are recorded by capture)")
        from levr_log.replay.robot import replay_robot
        from levr_log.robot import RobotClient

        with RobotClient(host, port, secret=secret) as client:
            return replay_robot(actions, client, speed=speed, yes=yes, ask=ask, log=log, progress=progress)
    raise UserError(f"--to takes mujoco or robot, not {to!r}")


def summary(r: ReplayResult) -> list[str]:
    lines = [
        f"replayed {r.actions} actions to {r.target}: {r.playback_s:.2f} s of playback "
        f"(+{r.move_to_start_s:.2f} s slow move to the first pose) in {r.wall_s:.2f} s wall, "
        f"{r.cpu_s:.2f} s CPU ({r.speed_x:.1f}x real time)",
    ]
    arm = set(r.arm_joints)
    arm_rms, arm_max = r.tracking.group(arm)
    hand_rms, hand_max = r.tracking.group(n for n in r.tracking.names if n not in arm)
    lines.append(f"tracking error commanded vs measured over {r.tracking.samples} samples: "
                 f"arm worst joint RMS {arm_rms * 1e3:.1f} mrad, max {arm_max * 1e3:.1f} mrad; "
                 f"hand worst joint RMS {hand_rms * 1e3:.1f} mrad, max {hand_max * 1e3:.1f} mrad")
    if r.servo is not None:
        s_rms, s_max = r.servo.group(arm)
        lines.append(f"  of which the joints' own tracking of the 1 kHz setpoints: arm worst RMS "
                     f"{s_rms * 1e3:.2f} mrad, max {s_max * 1e3:.2f} mrad (the rest is the Ruckig limits' lag)")
    for name, rms, mx in zip(r.tracking.names, r.tracking.rms_rad, r.tracking.max_rad, strict=True):
        lines.append(f"  {name:32s} RMS {rms * 1e3:7.2f} mrad   max {mx * 1e3:7.2f} mrad")
    if r.video:
        lines.append(f"video: {r.video} ({r.video_frames} frames, {r.video_codec})")
    if r.log:
        lines.append(f"replay log: {r.log} (levr info {r.log})")
    if r.refused:
        lines.append(f"the robot server refused {r.refused} targets (they caused no motion)")
    lines += r.notes
    return lines
