"""The task's verdict in a live session: the logged sim state judged as it is recorded."""

from __future__ import annotations

from collections.abc import Callable

from google.protobuf.message import Message

from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.robot.backends.sim.task import SUCCESS, CubeScene, OutcomeWatch, scene_of

Tap = Callable[[str, Message, int], None]


class OutcomeTap:
    """A capture tap in front of `tap`: each `/sim/state` goes to an OutcomeWatch, and its verdict
    becomes one SUCCESS or FAILURE event in the recording (`put`), at the state's receive time.
    Live there is no time limit — the operator ends an attempt — so FAILURE means the cube fell."""

    def __init__(self, scene: CubeScene, put: Callable[[str, Message, int], object], tap: Tap | None = None) -> None:
        self.watch = OutcomeWatch(scene)
        self.put = put
        self.tap = tap

    def __call__(self, topic: str, msg: Message, mono_ns: int) -> None:
        if topic == topics.SIM_STATE and self.watch.outcome is None:
            out = self.watch.update(msg.sim_time_ns, msg.qpos)
            if out is not None:
                kind = pb.SessionEvent.SUCCESS if out.kind == SUCCESS else pb.SessionEvent.FAILURE
                self.put(topics.SESSION_EVENTS, pb.SessionEvent(kind=kind, text=out.reason, source="sim"), mono_ns)
        if self.tap is not None:
            self.tap(topic, msg, mono_ns)


__all__ = ["OutcomeTap", "scene_of"]
