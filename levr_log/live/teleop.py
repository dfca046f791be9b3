"""Live teleoperation, one tracking frame at a time: the capture's tap → RetargetPipeline → robot.

Every hand packet the recorder got is stepped through the same `RetargetPipeline` offline
retargeting uses: on the Quest receiver's thread, or (`levr teleop`) in a process of its own fed in
order from that thread (levr_log/live/worker.py), so a frame never waits for this interpreter's
recorder and 1 kHz state reader. The targets go to the robot from a sender thread through a one-slot mailbox (the newest target
wins; a superseded one is counted), so the receiver never waits on the robot's socket — a slow or
stalled robot server cannot delay the recording's receive times. Everything that shapes the outputs is *recorded before the
frame it affects* (ANCHOR with the measured arm q at the first frame and on every clutch release,
CLUTCH_ENGAGED/RELEASED), at log times just below the frame's, so `levr retarget` on the recording
replays exactly the sequence the live pipeline saw.

Fail closed: a pipeline exception or a robot error sends nothing for that frame (the robot keeps
its last target, and its watchdog holds after 0.5 s); there is no path that sends zeros.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from google.protobuf.message import Message

from levr_log.live.worker import InlineRetarget, RetargetProcess
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import RetargetPipeline
from levr_log.robot.client import InvalidTarget, RobotClient, RobotError, RobotRefused

_EV = pb.SessionEvent
ROBOT_RETRY_S = 1.0
STATE_FRESH_NS = 50_000_000  # a streamed arm state younger than this anchors without a round trip
_FIST_CLOSED = pb.HandTracking.FIST_CLOSED
_FIST_ABSENT = pb.HandTracking.FIST_ABSENT


@dataclass
class Latency:
    """Received → sent time (ns) of each command sent, for the summary; the per-stage times are in
    every recorded `JointCommand`."""

    recv_to_sent_ns: list[int] = field(default_factory=list)

    def percentiles_ms(self) -> dict[str, float]:
        a = np.array(self.recv_to_sent_ns, dtype=float) / 1e6
        if not a.size:
            return {}
        return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


class Teleop:
    """The capture tap of live mode; `capture` is the `levr_log.capture.Capture` it taps.

    A frame is retargeted live exactly when the capture recorded it (its recorder exists), so the
    recording and the live pipeline see the same frames.
    """

    def __init__(self, pipeline: RetargetPipeline, client: RobotClient | None, *, send: bool = True,
                 anchor_q: np.ndarray | None = None, process: bool = False, clock=time.monotonic_ns) -> None:
        """`client=None` (with `send=False`): no robot to measure — the arm is taken to be where it
        was last sent, so anchors use the latest target, or `anchor_q` (default: the embodiment's
        home pose) before the first one. `process`: retarget in a process of its own
        (levr_log/live/worker.py), so frames do not wait on this interpreter's other threads.
        `clock`: the host's monotonic ns; lockstep collection passes the simulation's."""
        self.pipeline = pipeline
        self.client = client
        self.send = send
        self.anchor_q = anchor_q
        self.capture = None
        self.counters: Counter[str] = Counter()
        self.latency = Latency()
        self.targets: tuple[np.ndarray, np.ndarray | None] | None = None  # the latest (arm, hand), sent or not
        self._lock = threading.Lock()  # the tap may be called from several capture threads
        self._started = False
        self.last_frame_mono_ns = 0  # the last tracking frame's receive time
        self._key_clutch = False  # requested by the key reader
        self._fist_closed = False
        self._clutch_by: str | None = None  # what engaged the clutch the pipeline was told of
        self._seq = 0
        self._with_hand = (client.hand_dof if client is not None else pipeline.robot.ee_dof) > 0
        self._robot_down_until = 0.0
        self._stream_t0_ns: int | None = None  # FOLLOW times count from the first one sent
        self.last_error = ""
        self._client_lock = threading.Lock()  # the client is one connection: one user at a time
        self._mailbox: tuple | None = None
        self._sending = False
        self._cv = threading.Condition()
        self._closing = False
        self._stopped = False  # close() began: later frames are recorded, not retargeted
        self._sender: threading.Thread | None = None
        self._arm_state: tuple[int, pb.JointState] | None = None  # (mono_ns, msg) from the state stream
        self.now_ns = clock
        self._retarget = RetargetProcess(pipeline, self._on_result) if process else InlineRetarget(
            pipeline, self._on_result, clock)

    # -- inputs ---------------------------------------------------------------------------------
    def set_key_clutch(self, engaged: bool) -> None:
        self._key_clutch = engaged

    def toggle_key_clutch(self) -> None:
        self._key_clutch = not self._key_clutch

    @property
    def recorder(self):
        return None if self.capture is None else self.capture.recorder

    def tap(self, topic: str, msg: Message, mono_ns: int) -> None:
        if topic == topics.ROBOT_ARM_STATE:
            self._arm_state = (mono_ns, msg)  # converted only when an anchor needs it (1 kHz here)
            return
        if topic not in (topics.VR_RIGHT_HAND, topics.VR_LEFT_HAND) or self.recorder is None:
            return
        with self._lock:
            if self._stopped:
                # The operator asked to stop and the episode ends at the frames before; the headset
                # streams on until the capture closes, and these are only recorded.
                self.counters["after_stop"] += 1
                return
            self._frame(topic, msg, mono_ns)

    def close(self) -> None:
        """Take the results of the frames still being retargeted, then stop sending (the sender
        finishes the command in flight); frames that come later are only recorded. Idempotent."""
        self._stopped = True
        self._retarget.drain()  # any still out after its timeout come back as errors on close
        with self._cv:
            self.send = False
            self._closing = True
            if self._mailbox is not None:
                self.counters["not_sent/closing"] += 1
            self._mailbox = None
            self._cv.notify_all()
        if self._sender is not None:
            self._sender.join(timeout=5)
            self._sender = None
        self._retarget.close()

    def flush(self, timeout_s: float = 10.0) -> bool:
        """Wait until the newest target is with the robot (or failed); False on timeout. Lockstep
        collection steps the sim only then, so thread timing never changes an outcome."""
        with self._cv:
            return self._cv.wait_for(lambda: self._mailbox is None and not self._sending, timeout_s)

    def request(self, fn):
        """Run `fn(client)` between the sender's commands (e.g. the final STOP)."""
        with self._client_lock:
            return fn(self.client)

    # -- one frame ------------------------------------------------------------------------------
    def _event(self, kind: int, mono_ns: int, text: str = "", values=()) -> None:
        ev = _EV(kind=kind, text=text, source="teleop", values=list(values))
        self.recorder.put(topics.SESSION_EVENTS, ev, mono_ns)
        self._retarget.submit(topics.SESSION_EVENTS, ev, self.recorder.clock.to_log_ns(mono_ns))

    def _anchor(self, mono_ns: int, why: str) -> None:
        state = self._arm_state
        if state is not None and 0 <= mono_ns - state[0] < STATE_FRESH_NS:
            q = np.asarray(state[1].position, dtype=float)  # the measured arm from the stream: no round trip
        elif self.client is None:
            q = self.targets[0] if self.targets is not None else np.asarray(
                self.anchor_q if self.anchor_q is not None else self.pipeline.robot.home_arm, dtype=float)
        else:
            try:
                with self._client_lock:
                    q = self.client.get_state().q
            except RobotError as e:
                self._fail("anchor", str(e))
                return  # the pipeline anchors on its last target instead; both sides see no event
        self._event(_EV.ANCHOR, mono_ns, why, q.tolist())
        self.counters["anchors"] += 1

    def _clutch_transitions(self, msg: pb.HandTracking, mono_ns: int) -> None:
        """Events for clutch changes, written before the frame (offline sees them first too).

        Fist and key are one clutch: it engages when either closes and releases (re-anchoring)
        when neither holds any more, so letting go of one while the other holds moves nothing.
        """
        if self.pipeline.params.clutch_on_left_fist and msg.left_fist != _FIST_ABSENT:
            self._fist_closed = msg.left_fist == _FIST_CLOSED
        holding = {"leftFist": self._fist_closed, "key": self._key_clutch}
        if any(holding.values()):
            if self._clutch_by is None:
                self._clutch_by = "leftFist" if self._fist_closed else "key"
                self._event(_EV.CLUTCH_ENGAGED, mono_ns - 2, self._clutch_by)
            elif not holding[self._clutch_by]:
                self._clutch_by = "key" if self._key_clutch else "leftFist"  # handed over: say who lets go
        elif self._clutch_by is not None:
            by, self._clutch_by = self._clutch_by, None
            self._event(_EV.CLUTCH_RELEASED, mono_ns - 2, by)
            self._anchor(mono_ns - 1, f"clutch released ({by})")

    def _frame(self, topic: str, msg: pb.HandTracking, mono_ns: int) -> None:
        self.last_frame_mono_ns = mono_ns
        if not self._started:
            self._started = True
            # The episode is the teleoperated part of the session: export trims to it, so the
            # seconds before the operator's first frame are not refused as "no action yet".
            self._event(_EV.EPISODE_START, mono_ns - 4, "teleop start")
            self._anchor(mono_ns - 3, "teleop start")
        if topic == self.pipeline.hand_topic or self.pipeline.params.clutch_on_left_fist:
            self._clutch_transitions(msg, mono_ns)
        self._retarget.submit(topic, msg, self.recorder.clock.to_log_ns(mono_ns), (msg, mono_ns), received_mono_ns=mono_ns)

    def _on_result(self, ctx, outputs, retargeted: int, error: str | None) -> None:
        """A step's outputs (on the caller's thread inline, on the worker's reader thread otherwise):
        recorded, then offered to the robot. `ctx` is None for an event's step."""
        if error is not None:
            self._fail("retarget", error)
            return
        if ctx is None or not outputs:
            return
        msg, mono_ns = ctx
        if outputs[0][0] == topics.SESSION_EVENTS:
            # Too late to retarget (a newer frame was waiting): FRAME_SKIPPED, just before the frame, so
            # offline retargeting skips it too. The robot keeps heading for the last target.
            self.recorder.put(topics.SESSION_EVENTS, outputs[0][1], mono_ns - 1)
            self.counters["skipped/late"] += 1
            return
        arm = hand = None
        for out_topic, out in outputs:
            self.recorder.put(out_topic, out, mono_ns, retargeted)
            if out_topic == topics.RETARGET_ARM:
                arm = out
            elif out_topic == topics.RETARGET_HAND:
                hand = out
        if arm is None:
            return
        robot = self.pipeline.robot
        q_arm = _by_name(arm.names, arm.position, robot.arm_joints)
        q_hand = _by_name(hand.names, hand.position, robot.ee_joints) if hand is not None else None
        self.targets = (q_arm, q_hand)
        if not self.send:
            self.counters["offered"] += 1
            self.counters["not_sent/closing"] += 1
            return
        # A limited path says how it moves through each target: the robot follows it (FOLLOW) instead
        # of stopping at every target and trailing by the braking distance.
        path = None
        if len(arm.velocity) == len(arm.goal) == len(arm.names) and getattr(self.client, "follows", False):
            path = (arm.source_log_time_ns, _by_name(arm.names, arm.velocity, robot.arm_joints),
                    _by_name(arm.names, arm.acceleration, robot.arm_joints), _by_name(arm.names, arm.goal, robot.arm_joints))
        self._send(msg, mono_ns, retargeted, q_arm, q_hand if self._with_hand else None, path)

    def _send(self, msg: pb.HandTracking, mono_ns: int, retargeted: int, q_arm, q_hand, path=None) -> None:
        """Hand the targets to the sender thread (never blocks on the robot)."""
        item = (msg.recv_mono_ns or mono_ns, msg.parsed_mono_ns or msg.recv_mono_ns or mono_ns, retargeted,
                q_arm, q_hand, path)
        with self._cv:
            self.counters["offered"] += 1
            if self._closing:
                self.counters["not_sent/closing"] += 1
                return
            if self._mailbox is not None:
                self.counters["superseded"] += 1  # the robot is slower than the tracking right now
            self._mailbox = item
            self._cv.notify_all()
        if self._sender is None:
            self._sender = threading.Thread(target=self._send_loop, name="teleop-sender", daemon=True)
            self._sender.start()

    def _send_loop(self) -> None:
        while True:
            with self._cv:
                while self._mailbox is None and not self._closing:
                    self._cv.wait()
                if self._closing:
                    return
                item, self._mailbox = self._mailbox, None
                self._sending = True
            try:
                with self._client_lock:
                    self._send_now(*item)
            finally:
                with self._cv:
                    self._sending = False
                    self._cv.notify_all()

    def _send_now(self, recv: int, parsed: int, retargeted: int, q_arm, q_hand, path) -> None:
        if time.monotonic() < self._robot_down_until:
            self.counters["failed/robot"] += 1  # still backing off: this frame is not sent
            return
        try:
            if path is None:
                reply = self.client.set_all(q_arm, q_hand).line()
            else:
                if self._stream_t0_ns is None:
                    self._stream_t0_ns = path[0]  # the stream's clock starts here: exact intervals
                reply = self.client.follow((path[0] - self._stream_t0_ns) / 1e9, q_arm, path[1], path[2], path[3],
                                           q_hand).line()
        except RobotRefused as e:
            reply = f"ERROR {e}"
            self.counters["refused"] += 1
        except InvalidTarget as e:  # nothing was sent
            self._fail("invalid target", str(e))
            return
        except RobotError as e:
            # Reconnecting costs this thread time the recording needs (it reads the Quest), so a
            # lost robot is retried once per ROBOT_RETRY_S, not on every frame.
            self._robot_down_until = time.monotonic() + ROBOT_RETRY_S
            self._fail("robot", str(e))
            return
        sent = self.client.last_sent_mono_ns
        seq = self._seq
        self._seq += 1
        robot = self.pipeline.robot
        for group, names, q, topic in (("arm", robot.arm_joints, q_arm, topics.ROBOT_ARM_COMMAND),
                                       ("hand", robot.ee_joints, q_hand, topics.ROBOT_HAND_COMMAND)):
            if q is None:
                continue
            cmd = pb.JointCommand(group=group, names=names, position=np.asarray(q).tolist(), source="teleop",
                                  recv_mono_ns=recv, parsed_mono_ns=parsed, retargeted_mono_ns=retargeted,
                                  sent_mono_ns=sent, reply=reply, sequence=seq)
            if group == "arm" and path is not None:
                cmd.velocity.extend(path[1].tolist())
                cmd.acceleration.extend(path[2].tolist())
                cmd.goal.extend(path[3].tolist())
                cmd.stream_time_ns = path[0]
            self.recorder.put(topic, cmd, sent)
        self.counters["sent"] += 1
        self.latency.recv_to_sent_ns.append(sent - recv)

    def _fail(self, stage: str, why: str) -> None:
        self.counters[f"failed/{stage}"] += 1
        if why != self.last_error:  # one event per distinct failure, not one per frame
            self.last_error = why
            self.recorder.put(topics.SESSION_EVENTS, _EV(kind=_EV.ERROR, text=f"{stage}: {why}", source="teleop"),
                              self.now_ns())


def _by_name(names, position, wanted: tuple[str, ...]) -> np.ndarray:
    index = {n: i for i, n in enumerate(names)}
    return np.array([position[index[n]] for n in wanted], dtype=float)
