"""The replay's own MCAP log: a session like a capture of a sim robot (joint state, commands, actions,
and the whole scene's state every tick with the views to draw), so a replay can be viewed, rendered
(`levr render`) and exported — as a session of the robot it was replayed on. Times follow the
source's timeline, and simulated time runs with it; same input and parameters give the same bytes
(deterministic chunking, no wall clock in the file). It is written as `.NAME.partial` and renamed
when finished, so a killed replay never leaves a final-named file that does not open."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from levr_log.embodiment.session import record
from levr_log.log import SessionWriter, topics
from levr_log.log.metadata import (
    EMBODIMENT_METADATA,
    RENDER_METADATA,
    SCENE_ATTACHMENT,
    SESSION_METADATA,
    file_sha256,
    session_metadata,
)
from levr_log.log.pb import levr_pb2 as pb
from levr_log.replay.actions import Actions


class ReplayLog:
    def __init__(self, path: str | os.PathLike[str], actions: Actions, *, target: str, speed: float,
                 scene_xml: str | None = None, views: list | None = None) -> None:
        self.t0_ns = int(actions.t_ns[0])
        robot = actions.robot
        self.arm, self.hand = list(robot.arm_joints), list(robot.ee_joints)
        extra = {"replay_of": str(actions.source), "replay_of_sha256": file_sha256(actions.source),
                 "replay_target": target, "replay_speed": f"{speed:g}"}
        meta = session_metadata(start_wall_ns=self.t0_ns, task=actions.task, kind="replay", extra=extra)
        for k in ("host", "platform", "python"):  # keep the bytes a function of the inputs
            meta[k] = ""
        emb_meta, files = record(robot)
        metadata = {SESSION_METADATA: meta, EMBODIMENT_METADATA: emb_meta}
        if scene_xml is not None:  # a sim replay: what `levr render` draws its frames from
            files[SCENE_ATTACHMENT] = scene_xml.encode()
            metadata[RENDER_METADATA] = {"views": json.dumps([v.spec() for v in views or []])}
        self.path = Path(path)
        self.w = SessionWriter(self.path.with_name(f".{self.path.name}.partial"), metadata=metadata, live=False,
                               attachments=files)
        self._seq = 0
        self.event(pb.SessionEvent.SESSION_START, 0)
        if actions.task:
            self.w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.TASK, text=actions.task),
                         self.t0_ns)
        self.w.write_robot_description(robot.urdf_text(), self.t0_ns)

    def at(self, t_s: float) -> int:
        return self.t0_ns + round(t_s * 1e9)

    def event(self, kind: int, t_s: float, text: str = "") -> None:
        self.w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=kind, text=text, source="replay"), self.at(t_s))

    def arm_state(self, t_s: float, q, dq, tau, T_base_ee: np.ndarray, tick: int) -> None:
        t = self.at(t_s)  # the loop clock of a replay is its timeline (what /sim/state pairs with)
        self.w.write(topics.ROBOT_ARM_STATE, pb.JointState(
            group="arm", names=self.arm, position=q.tolist(), velocity=dq.tolist(), effort=tau.tolist(),
            effort_unit="Nm", ee_pose=T_base_ee.ravel(order="F").tolist(), tick=tick, device_time_ns=t), t)

    def hand_state(self, t_s: float, q, dq, effort, tick: int) -> None:
        t = self.at(t_s)
        self.w.write(topics.ROBOT_HAND_STATE, pb.JointState(
            group="hand", names=self.hand, position=q.tolist(), velocity=dq.tolist(), effort=effort.tolist(),
            effort_unit="Nm", tick=tick, device_time_ns=t), t)

    def sim_state(self, t_s: float, tick: int, sim_time_ns: int, qpos: np.ndarray) -> None:
        t = self.at(t_s)
        self.w.write(topics.SIM_STATE, pb.SimState(tick=tick, sim_time_ns=sim_time_ns, device_time_ns=t,
                                                   qpos=qpos.tolist()), t)

    def command(self, t_s: float, q_arm: np.ndarray, q_hand: np.ndarray, source: str, reply: str = "OK") -> None:
        t = self.at(t_s)
        for group, names, q, topic in (("arm", self.arm, q_arm, topics.ROBOT_ARM_COMMAND),
                                       ("hand", self.hand, q_hand, topics.ROBOT_HAND_COMMAND)):
            self.w.write(topic, pb.JointCommand(group=group, names=names, position=q.tolist(), source=source,
                                                reply=reply, sequence=self._seq), t)
        self._seq += 1

    def action(self, t_s: float, q_arm: np.ndarray, q_hand: np.ndarray, source_log_time_ns: int) -> None:
        """The action as retargeting output, on the replay's timeline (what export reads)."""
        t = self.at(t_s)
        self.w.write(topics.RETARGET_ARM, pb.ArmRetarget(names=self.arm, position=q_arm.tolist(),
                                                         source_log_time_ns=source_log_time_ns), t)
        self.w.write(topics.RETARGET_HAND, pb.HandRetarget(side=pb.RIGHT, names=self.hand, position=q_hand.tolist(),
                                                           raw_position=q_hand.tolist(),
                                                           source_log_time_ns=source_log_time_ns), t)

    def close(self, t_s: float, complete: bool = True) -> None:
        """Finish the file; rename it to its name only when the replay ran to its end."""
        if complete:
            self.event(pb.SessionEvent.SESSION_STOP, t_s)
        self.w.finish()
        if complete:
            os.replace(self.w.path, self.path)
