"""Per-operator calibration: per-finger landmark scales from a window of any session.

Hands differ by ±15 %, and a robot hand's fingers are not a scaled human hand (the XHand's are ~17 %
longer than an average hand's, its little finger ~33 %): one global `hand.scale` leaves some
fingers short of their targets and pinches open. The open, flat hand is the pose where a finger's
length is plain to see, so the calibration takes the straightest frames of the window and sets
each finger's scale so that its wrist → tip length equals the robot's with that finger straight.
The result is a parameter file (the base set plus `hand.finger_scales`): it is hashed and stored
with every output like any parameter, so a session recorded last year can be re-retargeted with
a calibration made today (`levr retarget old.mcap --params my_hand.yaml`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levr_log.embodiment import Robot
from levr_log.embodiment.session import session_embodiment
from levr_log.errors import UserError
from levr_log.log import LogFile, topics
from levr_log.retarget.ee.hand.hand import preprocess
from levr_log.retarget.ee.hand.kinematics import HandKinematics
from levr_log.retarget.ee.hand.quality import calibrate_finger_scales
from levr_log.retarget.params import RetargetParams, parse_params


@dataclass(frozen=True)
class Calibration:
    params: RetargetParams  # the base set with finger_scales
    finger_scales: np.ndarray  # thumb first, on top of scale × the hand's hand_scale
    human_lengths_m: np.ndarray  # the operator's wrist → tip lengths (open hand, before scaling)
    robot_lengths_m: np.ndarray
    frames_used: int


def robot_finger_lengths(robot: Robot) -> np.ndarray:
    """Wrist (F's origin) → fingertip distances of the robot hand with every joint at its zero (straight)."""
    t = robot.hand.targets
    model = HandKinematics(robot, t.tips)
    q = np.clip(np.zeros(model.nq), model.lower, model.upper)
    return np.linalg.norm(model.tips(q), axis=1)


def calibrate(session: str | os.PathLike[str], base: RetargetParams, robot: Robot | None = None,
              start_s: float | None = None, end_s: float | None = None) -> Calibration:
    robot = robot if robot is not None else session_embodiment(session)
    if robot.ee_kind != "hand" or robot.hand.targets.kind != "dexpilot":
        raise UserError(f"{robot.name}: per-finger calibration is for DexPilot hands, not a {robot.ee_kind}")
    hp = base.hand
    scale = hp.scale * robot.hand.hand_scale
    pinky = (tuple(hp.pinky_extension_range_m), tuple(hp.pinky_gamma_range))
    topic = topics.HAND_TOPICS[base.side]
    frames = []
    with LogFile(session) as f:
        t0 = None
        for m in f.messages([topic]):
            t0 = m.log_time_ns if t0 is None else t0
            t = (m.log_time_ns - t0) / 1e9
            if (start_s is not None and t < start_s) or (end_s is not None and t > end_s):
                continue
            if len(m.msg.landmarks) != 63:
                continue
            use_pinky = hp.pinky_compensation == "on" or (hp.pinky_compensation == "auto" and m.msg.pinky_shifted)
            p = preprocess(np.array(m.msg.landmarks, dtype=float).reshape(21, 3), side=base.side, scale=1.0,
                           wrist_frame=hp.wrist_frame, pinky=pinky if use_pinky else None)
            frames.append(p)
    if not frames:
        window = "" if start_s is None and end_s is None else f" between {start_s or 0:g} s and {end_s if end_s is not None else 'the end'} s"
        raise UserError(f"{session}: no {topic} frames with landmarks{window} to calibrate from")
    tips = tuple(robot.hand.targets.human_tips)
    robot_len = robot_finger_lengths(robot)
    human_scales, human_len = calibrate_finger_scales(np.array(frames), tips, robot_len)
    scales = human_scales / scale  # on top of the global scale the pipeline applies first
    name = f"{base.name}.cal.{Path(session).stem}"[:80].replace(" ", "_")
    data = base.model_dump(mode="json")
    data["name"] = "".join(c if c.isalnum() or c in "_.-" else "_" for c in name)
    data["description"] = (f"{base.name} calibrated on {Path(session).name}"
                           + (f" ({start_s or 0:g}–{end_s if end_s is not None else 'end'} s)" if start_s or end_s else ""))
    data["hand"]["finger_scales"] = [round(float(s), 4) for s in scales]
    import yaml

    params = parse_params(yaml.safe_dump(data, sort_keys=True), "calibration")
    return Calibration(params, np.array(params.hand.finger_scales), human_len, robot_len, len(frames))
