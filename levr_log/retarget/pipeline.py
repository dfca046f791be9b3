"""The stateful per-session retargeting pipeline: what live mode calls frame by frame and what
offline retargeting replays a file through.

`step(topic, msg, log_time_ns)` takes `/vr/*_hand` and `/session/events` messages in log-time
order and returns `/retarget/arm` + `/retarget/hand` messages for each tracking frame of the
configured hand, for the embodiment it is given (levr_log/embodiment: which arm joints, which IK
plugin, which end effector — `/retarget/hand` carries a hand's or a gripper's joints). Anchoring
(docs/architecture.md): the arm anchors on the joint values of the latest ANCHOR event, else on
the current target (the embodiment's home pose before the first frame); it re-anchors after an
ANCHOR event, a RECENTRE, the end of a clutch and `reset()`.
A clutch (CLUTCH_ENGAGED … CLUTCH_RELEASED, or the legacy left fist closed) holds both branches.
A FRAME_SKIPPED event skips the next frame of the hand (live mode had no time for it).

Holds repeat the last targets with a reason; they are never zeros. `compute_ns` is the only
non-deterministic field of the outputs.
"""

from __future__ import annotations

import math
import time
from collections import Counter

import numpy as np
from google.protobuf.message import Message

from levr_log.embodiment import Robot, load_embodiment
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget.ee import HandOutput, make_branch
from levr_log.retarget.frames import Anchor, intent_target, matrix_to_quat, pose_matrix, quat_to_matrix
from levr_log.retarget.ik import ArmSolution, make_ik
from levr_log.retarget.limiter import TrajectoryLimiter
from levr_log.retarget.params import RetargetParams

_EV = pb.SessionEvent
_FIST_CLOSED = pb.HandTracking.FIST_CLOSED
_FIST_ABSENT = pb.HandTracking.FIST_ABSENT
_N_LANDMARKS = 63
_MAX_WRIST_M = 100.0
_MAX_LANDMARK_M = 1.0


class RetargetPipeline:
    def __init__(self, params: RetargetParams, robot: Robot | None = None) -> None:
        self.params = params
        self.robot = robot if robot is not None else load_embodiment()
        self.hand_topic = topics.HAND_TOPICS[params.side]
        self.arm = make_ik(self.robot, params.arm)
        self.hand = make_branch(self.robot, params)
        self._side = pb.LEFT if params.side == "left" else pb.RIGHT
        self._home = np.asarray(self.robot.home_arm, dtype=float)
        self._lo, self._hi = self.robot.arm_limits.q_min, self.robot.arm_limits.q_max
        self._arm_names = list(self.robot.arm_joints)
        self._ee_names = list(self.robot.ee_joints)
        lim = self.robot.arm_limits
        self._limiter = TrajectoryLimiter(lim.v_max, lim.a_max, lim.j_max) if params.arm.within_limits else None
        self.counters: Counter[str] = Counter()
        self._t0_ns: int | None = None
        self.reset()

    def reset(self) -> None:
        """Forget everything: the next frame anchors afresh (on the latest ANCHOR event after this
        call, else on the home pose) and the hand filter restarts."""
        self.hand.reset()
        self._anchor: Anchor | None = None
        self._next_anchor_q: np.ndarray | None = None
        self._q_arm = self._home.copy()  # the last arm target: what a hold repeats
        self._q_ik = self._home.copy()  # the last IK solution (the same unless `arm.within_limits`)
        if self._limiter is not None:
            self._limiter.reset()
        self._cold = True  # the next solve searches afresh (first frame, re-anchor, after a failure)
        self._clutch_event = False
        self._clutch_fist = False
        self._was_clutched = False
        self._skip = 0  # frames of the hand still to skip (FRAME_SKIPPED events before them)

    # -- inputs ------------------------------------------------------------------------------------
    def step(self, topic: str, msg: Message, log_time_ns: int) -> list[tuple[str, Message]]:
        if topic == topics.SESSION_EVENTS:
            self._on_event(msg)
            return []
        if topic not in (topics.VR_LEFT_HAND, topics.VR_RIGHT_HAND):
            return []
        if self.params.clutch_on_left_fist and msg.left_fist != _FIST_ABSENT:
            self._clutch_fist = msg.left_fist == _FIST_CLOSED
        if topic != self.hand_topic:
            return []
        if self._skip:
            self._skip -= 1
            self.counters["frames_skipped"] += 1
            return []
        return self._on_frame(msg, log_time_ns)

    def _on_event(self, ev: pb.SessionEvent) -> None:
        kind = ev.kind
        if kind == _EV.ANCHOR:
            q = np.asarray(ev.values, dtype=float)
            if q.shape != self._home.shape or not np.isfinite(q).all() or ((q < self._lo) | (q > self._hi)).any():
                self.counters["anchor_event_ignored"] += 1
                return
            self._next_anchor_q = q
            self._anchor = None
        elif kind == _EV.RECENTRE:
            self._anchor = None
        elif kind == _EV.CLUTCH_ENGAGED:
            self._clutch_event = True
        elif kind == _EV.CLUTCH_RELEASED:
            self._clutch_event = False
        elif kind == _EV.FRAME_SKIPPED:
            self._skip += 1

    # -- one tracking frame --------------------------------------------------------------------------
    def _on_frame(self, msg: pb.HandTracking, t_ns: int) -> list[tuple[str, Message]]:
        t0 = time.thread_time_ns()
        # Time-aware filters get seconds since this pipeline's first frame: a log time in seconds
        # (~1.8e9) keeps only 0.2 µs, so the same session's intervals rounded differently for each
        # wall-clock start (levr collect's outcome moved by up to 31 ms between runs of one seed),
        # and a follower joins the limited states in exactly their interval.
        if self._t0_ns is None:
            self._t0_ns = t_ns
        if self._clutch_event or self._clutch_fist:
            self._was_clutched = True
            arm, target = ArmSolution(None, pb.HOLD_CLUTCH), None
            t1 = time.thread_time_ns()
            hand = self.hand.hold(pb.HOLD_CLUTCH)
        else:
            if self._was_clutched:
                self._was_clutched = False
                self._anchor = None  # the operator moved their hand while clutched
            arm, target = self._arm_step(msg)
            t1 = time.thread_time_ns()
            hand = self._hand_step(msg, t_ns)
        if self._limiter is not None:
            # Solved or held, the command moves towards the last solution within the arm's limits: a
            # hold brakes to rest instead of stopping dead.
            self._q_arm = self._limiter(self._q_ik, (t_ns - self._t0_ns) / 1e9)
        t2 = time.thread_time_ns()
        return [
            (topics.RETARGET_ARM, self._arm_msg(arm, target, t_ns, t1 - t0)),
            (topics.RETARGET_HAND, self._hand_msg(hand, t_ns, t2 - t1)),
        ]

    def _arm_step(self, msg: pb.HandTracking) -> tuple[ArmSolution, object]:
        if not msg.has_wrist:
            return ArmSolution(None, pb.HOLD_TRACKING_LOST), None
        w = msg.wrist
        p_vr = np.array([w.x, w.y, w.z])
        q_vr = np.array([w.qx, w.qy, w.qz, w.qw])
        # A headset reports metres within a room and a (3-decimal) unit quaternion.
        if not (np.all(np.abs(p_vr) < _MAX_WRIST_M) and np.all(np.abs(q_vr) < 2.0)):  # NaN fails too
            return ArmSolution(None, pb.HOLD_INVALID_INPUT), None
        n = float(np.sqrt(q_vr @ q_vr))
        if n < 0.5:
            return ArmSolution(None, pb.HOLD_INVALID_INPUT), None
        q_vr /= n
        if self._anchor is None:
            q_a = self._next_anchor_q if self._next_anchor_q is not None else self._q_arm
            if self._next_anchor_q is not None and self._limiter is not None:
                self._limiter.reset()  # an ANCHOR event gives the robot's joints: the command starts there
            T = self.arm.fk_tool(q_a)
            self._anchor = Anchor(p_vr, q_vr, T[:3, 3].copy(), matrix_to_quat(T[:3, :3]))
            self._q_arm, self._q_ik, self._cold, self._next_anchor_q = q_a.copy(), q_a.copy(), True, None
        a = self.params.arm
        target = intent_target(self._anchor, p_vr, q_vr, a.M, a.scale, a.max_displacement_m)
        sol = self.arm.solve(pose_matrix(target.p_tool_base, quat_to_matrix(target.q_tool_base)),
                             self._q_ik, self._cold)
        self._cold = sol.q is None  # after a failure the next frame searches afresh
        if sol.q is not None:
            self._q_ik = sol.q
            if self._limiter is None:
                self._q_arm = sol.q
        return sol, target

    def _hand_step(self, msg: pb.HandTracking, t_ns: int) -> HandOutput:
        n = len(msg.landmarks)
        if n == 0:
            return self.hand.hold(pb.HOLD_TRACKING_LOST)
        pts = np.array(msg.landmarks, dtype=float)
        if n != _N_LANDMARKS or not np.all(np.abs(pts) < _MAX_LANDMARK_M):  # wrist-local; NaN fails too
            return self.hand.hold(pb.HOLD_INVALID_INPUT)
        return self.hand.step(pts.reshape(21, 3), msg.pinky_shifted, (t_ns - self._t0_ns) / 1e9)

    # -- outputs -----------------------------------------------------------------------------------
    def _arm_msg(self, s: ArmSolution, target, t_ns: int, compute_ns: int) -> pb.ArmRetarget:
        m = pb.ArmRetarget(names=self._arm_names, position=self._q_arm.tolist(), hold=s.hold,
                           source_log_time_ns=t_ns, compute_ns=compute_ns, grid_search=s.grid_search)
        if self._limiter is not None:
            _, v, a = self._limiter.state()
            m.velocity.extend(v.tolist())
            m.acceleration.extend(a.tolist())
            m.goal.extend(self._q_ik.tolist())
        if target is not None:
            m.target_position.extend(target.p_tool_base.tolist())
            m.target_quaternion.extend(target.q_tool_base.tolist())
            m.clamped = target.clamped
        if s.q is not None:
            m.position_error_mm = s.position_error_m * 1e3
            m.orientation_error_deg = math.degrees(s.orientation_error_rad)
            m.q7, m.manipulability, m.objective = s.q7, s.manipulability, s.objective
            m.branch, m.limit_hits = s.branch, s.limit_hits
        else:
            m.branch = -1
        return m

    def _hand_msg(self, h: HandOutput, t_ns: int, compute_ns: int) -> pb.HandRetarget:
        return pb.HandRetarget(
            side=self._side, names=self._ee_names, position=h.q.tolist(), raw_position=h.q_raw.tolist(),
            hold=h.hold, source_log_time_ns=t_ns, objective=h.objective, evaluations=h.evaluations,
            fingertip_error_mm=h.fingertip_error_mm, pinch_error_mm=h.pinch_error_mm,
            projected_pairs=h.projected_pairs, limit_hits=h.limit_hits, compute_ns=compute_ns,
            pinch_distance_mm=h.pinch_distance_mm, pinched=h.pinched,
        )
