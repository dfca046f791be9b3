"""The actions to replay: `/retarget/arm` + `/retarget/hand` of a session (or of a derived file),
as arrays on the source's log-time axis, assembled by joint name for the embodiment they are for
(the derived file's, else the session's)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levr_log.embodiment import Robot
from levr_log.embodiment.session import session_embodiment
from levr_log.errors import UserError
from levr_log.log import LogFile, SessionReader, topics
from levr_log.log.metadata import EMBODIMENT_METADATA


@dataclass(frozen=True)
class Actions:
    t_ns: np.ndarray  # (N,) source log times of the arm outputs
    q_arm: np.ndarray  # (N, arm dof) rad, the embodiment's arm joints
    q_hand: np.ndarray  # (N, ee dof) its end effector's joints (home when the file has none)
    has_hand: bool
    source: Path  # the file the actions came from
    robot: Robot  # the embodiment they are for
    task: str = ""
    # The arm's velocity (rad/s) and acceleration (rad/s²) at each action, when its retargeting
    # limited the path (`arm.within_limits`): a robot then follows the path (FOLLOW) instead of
    # stopping at each action.
    dq_arm: np.ndarray | None = None
    ddq_arm: np.ndarray | None = None
    goal_arm: np.ndarray | None = None  # where the path comes to rest (the IK solution), rad

    def __len__(self) -> int:
        return len(self.t_ns)

    @property
    def duration_s(self) -> float:
        return float(self.t_ns[-1] - self.t_ns[0]) / 1e9 if len(self) else 0.0


def _by_name(names, position, wanted: tuple[str, ...], where: str) -> np.ndarray:
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in wanted if n not in index]
    if missing:
        raise UserError(f"{where} lacks joint {missing[0]} (it has {', '.join(names) or 'none'})")
    return np.array([position[index[n]] for n in wanted], dtype=float)


def load_actions(session: str | os.PathLike[str], retargeted: str | os.PathLike[str] | None = None,
                 robot: Robot | None = None) -> Actions:
    """Actions from `retargeted` when given (a `levr retarget` output), else from the session; for
    the embodiment that file names (a UserError if `robot` is given and differs)."""
    source = Path(retargeted) if retargeted else Path(session)
    with LogFile(source) as lf:
        own = session_embodiment(lf) if (EMBODIMENT_METADATA in lf.metadata() or not retargeted) else None
    if own is None:
        own = session_embodiment(session)
    if robot is not None and robot.action_hash != own.action_hash:
        which = (f"another {own.name} (its arm or end effector differs from this file's)" if own.name == robot.name
                 else f"{own.name}, not {robot.name}")
        raise UserError(f"{source} holds actions for {which}: retarget onto it first "
                        f"(`levr retarget {session} --embodiment {robot.source}`)")
    robot = robot if robot is not None else own  # e.g. the same robot in another sim scene
    with SessionReader([session]) as r:
        task = next((m.msg.text for m in r.messages([topics.SESSION_EVENTS]) if m.msg.kind == m.msg.TASK), "")
    with SessionReader([source]) as r:
        arm_t, arm_q, hand_t, hand_q, arm_dq, arm_ddq, arm_goal = [], [], [], [], [], [], []
        for m in r.messages([topics.RETARGET_ARM, topics.RETARGET_HAND]):
            msg = m.msg
            if m.topic == topics.RETARGET_ARM:
                arm_t.append(m.log_time_ns)
                where = f"{source}: /retarget/arm"
                arm_q.append(_by_name(msg.names, msg.position, robot.arm_joints, where))
                if len(msg.velocity) == len(msg.names) == len(msg.acceleration) == len(msg.goal):
                    arm_dq.append(_by_name(msg.names, msg.velocity, robot.arm_joints, where))
                    arm_ddq.append(_by_name(msg.names, msg.acceleration, robot.arm_joints, where))
                    arm_goal.append(_by_name(msg.names, msg.goal, robot.arm_joints, where))
            elif msg.side in (0, 2):  # the robot's hand is a right hand
                hand_t.append(m.log_time_ns)
                hand_q.append(_by_name(msg.names, msg.position, robot.ee_joints, f"{source}: /retarget/hand"))
    if not arm_t:
        hint = "" if retargeted else "; run `levr retarget` first and pass its output with --retargeted"
        raise UserError(f"{source}: no /retarget/arm messages to replay{hint}")
    t = np.array(arm_t, dtype=np.int64)
    if hand_t:
        # Each arm frame takes the latest hand output at or before it (same frame: same log time).
        idx = np.searchsorted(np.array(hand_t, dtype=np.int64), t, side="right") - 1
        hand = np.array(hand_q).reshape(len(hand_q), robot.ee_dof)[np.maximum(idx, 0)]
        hand[idx < 0] = hand[idx >= 0][0] if (idx >= 0).any() else robot.home_ee
    else:
        hand = np.tile(np.asarray(robot.home_ee), (len(t), 1))
    path = len(arm_dq) == len(arm_t)
    return Actions(t, np.array(arm_q), hand, bool(hand_t), source, robot, task,
                   *((np.array(arm_dq), np.array(arm_ddq), np.array(arm_goal)) if path else (None, None, None)))
