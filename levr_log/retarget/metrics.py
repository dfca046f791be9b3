"""Quality metrics of a retargeted session, computed from the output messages themselves.

Per frame, the messages already carry the diagnostics (IK pose error, fingertip-vector error,
pinch errors, holds, limit hits, q7 branch). Per session this module aggregates them and adds the
smoothness of the joint trajectories (finite-difference velocity, acceleration and jerk peaks over
the source log times). The same numbers come out of a derived file read back, so two parameter
sets are compared on exactly what was written.

Definitions:
- fingertip error: mean over the 15 DexPilot vectors of ‖v_robot − v_human‖ for the commanded
  (filtered) hand, against the scaled human hand, mm;
- pinch error: per thumb–finger pair, robot distance minus the intended distance (η1 while the
  pair is pinched, the human distance otherwise), mm; summarised as mean and p95 of |error|;
- IK error: position (mm) and orientation (deg) error of the chosen arm solution, verified by FK;
- branch switches: consecutive solved frames whose GeoFIK solution index differs;
- pinch closure: the robot's thumb–finger distance while that pair is pinched (DexPilot's
  projected state), median and p95 over pinched pair-frames, mm — what a grasp actually gets;
- over the velocity limit: the fraction of frames in which some hand joint's commanded velocity
  (finite difference) exceeds its limit (the embodiment's), when the limits are known;
- jitter: RMS of the hand targets' second difference per frame (rad) — the high-frequency part
  a robot would have to follow;
- arm jumps: frames whose step from the previous one moves some arm joint faster than its velocity
  limit allows (×1.1; levr_log/retarget/jumps.py), and the largest single-joint step (rad).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget.jumps import find_jumps

HOLD_NAMES = {v: k.removeprefix("HOLD_").lower() for k, v in pb.HoldReason.items() if v}


@dataclass
class SessionMetrics:
    frames: int = 0
    duration_s: float = 0.0
    arm_holds: dict[str, int] = field(default_factory=dict)
    hand_holds: dict[str, int] = field(default_factory=dict)
    fingertip_error_mm_mean: float = 0.0
    fingertip_error_mm_p95: float = 0.0
    pinch_error_mm_mean: float = 0.0
    pinch_error_mm_p95: float = 0.0
    pinched_frames: int = 0
    ik_position_error_mm_max: float = 0.0
    ik_orientation_error_deg_max: float = 0.0
    arm_limit_hit_frames: int = 0
    hand_limit_hit_frames: int = 0
    branch_switches: int = 0
    grid_searches: int = 0
    clamped_frames: int = 0
    manipulability_mean: float = 0.0
    hand_objective_mean: float = 0.0
    hand_evaluations_mean: float = 0.0
    arm_velocity_peak: float = 0.0  # rad/s
    arm_acceleration_peak: float = 0.0  # rad/s²
    arm_jerk_peak: float = 0.0  # rad/s³
    hand_velocity_peak: float = 0.0
    hand_acceleration_peak: float = 0.0
    hand_jerk_peak: float = 0.0
    pinch_closure_mm_median: float = 0.0
    pinch_closure_mm_p95: float = 0.0
    hand_over_velocity_limit_frac: float = 0.0
    hand_jitter_rad: float = 0.0
    arm_jump_frames: int = 0
    arm_step_rad_max: float = 0.0
    # Timing is measured, not derived from the file: None when unknown (e.g. read back).
    ms_per_frame: float | None = None

    @property
    def arm_hold_count(self) -> int:
        return sum(self.arm_holds.values())

    @property
    def hand_hold_count(self) -> int:
        return sum(self.hand_holds.values())

    def as_record(self) -> dict[str, str]:
        """Deterministic string record (no timing) for a metadata entry."""
        out: dict[str, str] = {}
        for k, v in asdict(self).items():
            if k == "ms_per_frame":
                continue
            if isinstance(v, dict):
                out[k] = ",".join(f"{r}={n}" for r, n in sorted(v.items()))
            elif isinstance(v, float):
                out[k] = f"{v:.6g}"
            else:
                out[k] = str(v)
        return out


class MetricsAccumulator:
    """Feed every (/retarget/arm, /retarget/hand) pair in order; `finish()` gives the summary."""

    def __init__(self, hand_v_max: np.ndarray | None = None, arm_v_max: np.ndarray | None = None) -> None:
        self._v_max = None if hand_v_max is None else np.asarray(hand_v_max, dtype=float)
        self._arm_v_max = None if arm_v_max is None else np.asarray(arm_v_max, dtype=float)
        self._closure: list[float] = []
        self._t: list[int] = []
        self._q_arm: list[list[float]] = []
        self._q_hand: list[list[float]] = []
        self._arm: list[tuple] = []
        self._hand: list[tuple] = []
        self._pinch: list[list[float]] = []
        self._compute_ns = 0
        self._timed = False

    def add(self, arm: pb.ArmRetarget, hand: pb.HandRetarget, compute_ns: int | None = None) -> None:
        self._t.append(arm.source_log_time_ns)
        self._q_arm.append(list(arm.position))
        self._q_hand.append(list(hand.position))
        self._arm.append((arm.hold, arm.position_error_mm, arm.orientation_error_deg, arm.limit_hits,
                          arm.branch, arm.grid_search, arm.clamped, arm.manipulability))
        self._hand.append((hand.hold, hand.fingertip_error_mm, hand.projected_pairs, hand.limit_hits,
                           hand.objective, hand.evaluations))
        if hand.hold == pb.HOLD_NONE:
            self._pinch.append(list(hand.pinch_error_mm))
            self._closure.extend(d for d, on in zip(hand.pinch_distance_mm, hand.pinched, strict=False) if on)
        if compute_ns is not None:
            self._compute_ns += compute_ns
            self._timed = True

    def finish(self) -> SessionMetrics:
        m = SessionMetrics(frames=len(self._t))
        if not self._t:
            return m
        t = (np.array(self._t, dtype=np.int64) - self._t[0]) / 1e9
        m.duration_s = float(t[-1])
        arm = np.array(self._arm, dtype=float)
        hand = np.array(self._hand, dtype=float)
        m.arm_holds = _holds(arm[:, 0])
        m.hand_holds = _holds(hand[:, 0])
        solved = arm[:, 0] == pb.HOLD_NONE
        if solved.any():
            m.ik_position_error_mm_max = float(arm[solved, 1].max())
            m.ik_orientation_error_deg_max = float(arm[solved, 2].max())
            m.manipulability_mean = float(arm[solved, 7].mean())
            branches = arm[solved, 4]
            m.branch_switches = int((branches[1:] != branches[:-1]).sum())
        m.arm_limit_hit_frames = int((arm[:, 3] > 0).sum())
        m.grid_searches = int(arm[:, 5].sum())
        m.clamped_frames = int(arm[:, 6].sum())
        ok = hand[:, 0] == pb.HOLD_NONE
        if ok.any():
            m.fingertip_error_mm_mean = float(hand[ok, 1].mean())
            m.fingertip_error_mm_p95 = float(np.percentile(hand[ok, 1], 95))
            m.hand_objective_mean = float(hand[ok, 4].mean())
            m.hand_evaluations_mean = float(hand[ok, 5].mean())
        m.pinched_frames = int((hand[:, 2] > 0).sum())
        m.hand_limit_hit_frames = int((hand[:, 3] > 0).sum())
        if self._pinch:
            pinch = np.abs(np.array(self._pinch, dtype=float))
            m.pinch_error_mm_mean = float(pinch.mean())
            m.pinch_error_mm_p95 = float(np.percentile(pinch, 95))
        q_arm = np.array(self._q_arm)
        (m.arm_velocity_peak, m.arm_acceleration_peak, m.arm_jerk_peak) = _peaks(t, q_arm)
        if self._arm_v_max is not None and q_arm.ndim == 2 and q_arm.shape[1] == self._arm_v_max.size:
            j = find_jumps(np.array(self._t, dtype=np.int64), q_arm, self._arm_v_max)
            m.arm_jump_frames, m.arm_step_rad_max = j.frames, j.max_step_rad
        q_hand = np.array(self._q_hand)
        (m.hand_velocity_peak, m.hand_acceleration_peak, m.hand_jerk_peak) = _peaks(t, q_hand)
        if self._closure:
            m.pinch_closure_mm_median = float(np.median(self._closure))
            m.pinch_closure_mm_p95 = float(np.percentile(self._closure, 95))
        if q_hand.ndim == 2 and q_hand.shape[1] and len(q_hand) > 2:
            m.hand_jitter_rad = float(np.sqrt(np.mean(np.diff(q_hand, n=2, axis=0) ** 2)))
            dt = np.diff(t)
            ok = dt > 0
            if self._v_max is not None and ok.any() and self._v_max.shape == (q_hand.shape[1],):
                v = np.abs(np.diff(q_hand, axis=0)[ok] / dt[ok, None])
                m.hand_over_velocity_limit_frac = float((v > self._v_max * (1 + 1e-6)).any(axis=1).mean())
        if self._timed:
            m.ms_per_frame = self._compute_ns / 1e6 / len(self._t)
        return m


def _holds(reasons: np.ndarray) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in reasons[reasons != pb.HOLD_NONE].astype(int):
        name = HOLD_NAMES.get(int(r), str(int(r)))
        out[name] = out.get(name, 0) + 1
    return dict(sorted(out.items()))


def _peaks(t_s: np.ndarray, q: np.ndarray) -> tuple[float, float, float]:
    """Max |velocity|, |acceleration|, |jerk| over joints and frames (backward differences)."""
    if q.ndim != 2 or q.shape[1] == 0:
        return 0.0, 0.0, 0.0  # no joints in the group (an arm without an end effector)
    keep = np.concatenate([[True], np.diff(t_s) > 0])  # equal log times carry no derivative
    t_s, q = t_s[keep], q[keep]
    out = []
    d, tt = q, t_s
    for _ in range(3):
        if len(tt) < 2:
            out.append(0.0)
            continue
        dt = np.diff(tt)[:, None]
        d = np.diff(d, axis=0) / dt
        tt = 0.5 * (tt[1:] + tt[:-1])
        out.append(float(np.abs(d).max()))
    return out[0], out[1], out[2]


def combine(metrics: list[SessionMetrics]) -> SessionMetrics:
    """Overall numbers: frame-weighted means, maxima of maxima, sums of counts."""
    total = SessionMetrics()
    total.frames = sum(m.frames for m in metrics)
    if not total.frames:
        return total
    w = np.array([m.frames for m in metrics], dtype=float)
    for name, value in asdict(total).items():
        vals = [getattr(m, name) for m in metrics]
        if name in ("frames",):
            continue
        if isinstance(value, dict):
            merged: dict[str, int] = {}
            for d in vals:
                for k, n in d.items():
                    merged[k] = merged.get(k, 0) + n
            setattr(total, name, dict(sorted(merged.items())))
        elif name == "ms_per_frame":
            setattr(total, name, None if any(v is None for v in vals) else float(np.average(vals, weights=w)))
        elif name.endswith(("_max", "_peak", "_p95")):
            setattr(total, name, float(max(vals)))
        elif name.endswith(("_mean", "_median", "_frac", "_rad")):  # medians: frame-weighted, approximate
            setattr(total, name, float(np.average(vals, weights=w)))
        else:
            setattr(total, name, type(value)(sum(vals)))
    return total
