"""What a lab reads to decide whether a demonstration is worth keeping: numbers from SessionData.

Pure functions over arrays; the thresholds of the verdict are named constants here so a lab can
see (and argue with) them in one place.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget.jumps import Jumps, find_jumps
from levr_log.viz.data import STAGES, SessionData, joint_limits
from levr_log.viz.timeseries import gaps, intervals_ms, missing_frames, nominal_period_ns

DROPOUT_MIN_S = 0.1  # silence on a stream longer than this (or 3 nominal periods) is a dropout
LIMIT_MARGIN_FRAC = 0.05  # "near a limit" = within 5 % of the joint's range
PERCENTILES = (50, 90, 99)

# Verdict thresholds: (ok if ≥/≤ first, warn if ≥/≤ second, else bad).
HAND_RATE_HZ = (25.0, 15.0)
TRACKING_LOST_FRAC = (0.02, 0.10)
CAMERA_DROP_FRAC = (0.01, 0.05)
HOLD_FRAC = (0.02, 0.10)
STATE_MISSING_FRAC = (0.001, 0.01)
# The arm's measured state one 30 fps frame after each command, against it (p95, rad): a dataset's
# `action` is then what the robot did (docs/export.md). A server that reaches every target at rest
# trails a stream by the braking distance, p95 ~0.5 rad.
FOLLOW_P95_RAD = 0.05
FOLLOW_FPS = 30


@dataclass
class StreamStats:
    name: str
    count: int
    rate_hz: float
    median_ms: float
    p99_ms: float
    max_ms: float
    jitter_ms: float  # standard deviation of the inter-arrival interval
    dropouts: list[tuple[int, int]]  # (start, end) ns of silences

    @property
    def dropout_s(self) -> float:
        return sum(b - a for a, b in self.dropouts) / 1e9


@dataclass
class CameraStats:
    stream: StreamStats
    missing: int  # inferred from intervals
    dropped_counter: int | None  # from /capture/stats, when the recorder counted
    expected: int

    @property
    def drop_frac(self) -> float:
        lost = max(self.missing, self.dropped_counter or 0)
        return lost / self.expected if self.expected else 0.0


@dataclass
class Latency:
    stage: str  # e.g. "recv→parsed"
    count: int
    percentiles_ms: dict[int, float]
    max_ms: float


@dataclass
class RetargetStats:
    label: str  # "arm", "hand", or "<file>:arm"
    frames: int
    holds: dict[str, int]
    metrics: dict[str, tuple[float, float]]  # name → (median, p95)
    branch_switches: int | None = None
    jumps: Jumps | None = None  # arm steps over the velocity limit (None: not an arm, or no limits known)
    jump_text: str = ""  # ... as a sentence: how many, how far, when (session time)

    @property
    def hold_frac(self) -> float:
        return sum(self.holds.values()) / self.frames if self.frames else 0.0


@dataclass
class LimitProximity:
    names: tuple[str, ...]
    min_margin_frac: np.ndarray  # closest approach to either limit, fraction of range (<0: beyond)
    near_frac: np.ndarray  # fraction of samples within LIMIT_MARGIN_FRAC


@dataclass
class Check:
    name: str
    value: str
    status: str  # "ok", "warn", "bad", "info"
    rule: str


@dataclass
class SessionMetrics:
    duration_s: float
    tracked_s: float = 0.0  # the teleoperated window (see teleoperated_window)
    hands: dict[str, StreamStats] = field(default_factory=dict)
    cameras: dict[str, CameraStats] = field(default_factory=dict)
    state: dict[str, StreamStats] = field(default_factory=dict)
    state_missing: dict[str, int] = field(default_factory=dict)  # tick gaps
    latency: list[Latency] = field(default_factory=list)
    retarget: list[RetargetStats] = field(default_factory=list)
    limits: dict[str, LimitProximity] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=dict)  # final /capture/stats values
    events: dict[str, int] = field(default_factory=dict)
    outcome: tuple[str, str, str] | None = None  # (SUCCESS | FAILURE, why, who said so) of the last verdict
    checks: list[Check] = field(default_factory=list)
    following: dict[str, tuple[float, float]] = field(default_factory=dict)  # group → (p95, max) rad

    @property
    def verdict(self) -> str:
        statuses = {c.status for c in self.checks}
        return "discard" if "bad" in statuses else "check" if "warn" in statuses else "keep"


def stream_stats(name: str, t_ns: np.ndarray, start_ns: int, end_ns: int) -> StreamStats:
    t = np.asarray(t_ns, np.int64)
    d = intervals_ms(t)
    duration_s = max(end_ns - start_ns, 1) / 1e9
    period = nominal_period_ns(t)
    threshold = int(max(DROPOUT_MIN_S * 1e9, 3 * period))
    return StreamStats(
        name=name, count=int(t.size), rate_hz=t.size / duration_s,
        median_ms=float(np.median(d)) if d.size else float("nan"),
        p99_ms=float(np.percentile(d, 99)) if d.size else float("nan"),
        max_ms=float(d.max()) if d.size else float("nan"),
        jitter_ms=float(np.std(d)) if d.size else float("nan"),
        dropouts=gaps(t, threshold, start_ns, end_ns),
    )


def latencies(stage_mono_ns: np.ndarray) -> list[Latency]:
    """Per-stage latency of commands: each consecutive pair of stamps, then end to end."""
    s = np.asarray(stage_mono_ns, np.int64).reshape(-1, len(STAGES))
    pairs = [(i, i + 1) for i in range(len(STAGES) - 1)] + [(0, len(STAGES) - 1)]
    out = []
    for a, b in pairs:
        ok = (s[:, a] > 0) & (s[:, b] > 0)
        if not ok.any():
            continue
        d = (s[ok, b] - s[ok, a]) / 1e6
        out.append(Latency(f"{STAGES[a]}→{STAGES[b]}", int(ok.sum()),
                           {p: float(np.percentile(d, p)) for p in PERCENTILES}, float(d.max())))
    return out


def limit_proximity(names: tuple[str, ...], q: np.ndarray, robot=None) -> LimitProximity:
    lo, hi, _ = joint_limits(names, robot)
    span = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        margin = np.minimum(q - lo, hi - q) / span  # (N, J)
        min_margin = np.nanmin(np.where(np.isfinite(margin), margin, np.nan), axis=0) if len(q) else np.full(len(names), np.nan)
        near = np.nanmean(margin < LIMIT_MARGIN_FRAC, axis=0) if len(q) else np.zeros(len(names))
    return LimitProximity(names, min_margin, near)


def _grade(value: float, ok: float, warn: float, higher_is_better: bool) -> str:
    if not np.isfinite(value):
        return "info"
    if higher_is_better:
        return "ok" if value >= ok else "warn" if value >= warn else "bad"
    return "ok" if value <= ok else "warn" if value <= warn else "bad"


def teleoperated_window(d: SessionData) -> tuple[int, int]:
    """The part of the session an operator drove: from the first to the last hand frame, inside
    EPISODE_START … EPISODE_END when the session has them (else the whole session)."""
    a, b = d.start_ns, d.end_ns
    starts = [e.t_ns for e in d.events if e.kind == "EPISODE_START"]
    ends = [e.t_ns for e in d.events if e.kind == "EPISODE_END"]
    if starts:
        a = min(starts)
        b = max(ends) if ends and max(ends) > a else b
    t = [h.t_ns[(h.t_ns >= a) & (h.t_ns <= b)] for h in d.hands.values()]
    t = [x for x in t if len(x)]
    if t:
        a, b = int(min(x[0] for x in t)), int(max(x[-1] for x in t))
    return a, b


def missed_ticks(ticks: np.ndarray) -> int:
    """Samples missing from a control-tick counter, in units of the stream's own step (the hand
    state carries the 1 kHz tick but is published every 10th)."""
    return missing_frames(ticks, max(int(nominal_period_ns(ticks)), 1))


def command_vs_state(t_cmd: np.ndarray, q_cmd: np.ndarray, t_state: np.ndarray, q_state: np.ndarray,
                     fps: int = FOLLOW_FPS) -> tuple[float, float] | None:
    """(p95, max) over a `fps` grid of |latest command − measured state one frame later| (rad,
    worst joint); the same joints in the same order. None when they do not overlap."""
    frame = round(1e9 / fps)
    if not len(t_cmd) or not len(t_state):
        return None
    lo, hi = max(t_cmd[0], t_state[0]), min(t_cmd[-1], t_state[-1]) - frame
    if hi <= lo:
        return None
    grid = np.arange(lo, hi, frame)
    cmd = q_cmd[np.searchsorted(t_cmd, grid, side="right") - 1]
    state = q_state[np.searchsorted(t_state, grid + frame, side="right") - 1]
    err = np.abs(cmd - state).max(axis=1)
    return float(np.percentile(err, 95)), float(err.max())


def session_metrics(d: SessionData) -> SessionMetrics:
    m = SessionMetrics(duration_s=d.duration_s)
    a, b = teleoperated_window(d)
    m.tracked_s = max(b - a, 0) / 1e9
    for side, h in sorted(d.hands.items()):
        # Only silence *inside* the teleoperated part is a dropout: the seconds before the operator's
        # first frame and after the stop are how every session starts and ends.
        m.hands[side] = stream_stats(side, h.t_ns, a, b)
    if d.stats:
        m.counters = {k: int(v[-1]) for k, v in d.stats.items() if k != "recorder/queue_depth"}
    for name, c in sorted(d.cameras.items()):
        s = stream_stats(name, c.t_ns, d.start_ns, d.end_ns)
        period = nominal_period_ns(c.t_ns)
        missing = missing_frames(c.t_ns, period)
        counter = m.counters.get(f"camera/{name}/dropped")
        m.cameras[name] = CameraStats(s, missing, counter, s.count + max(missing, counter or 0))
    for group, js in sorted(d.joints.items()):
        m.state[group] = stream_stats(group, js.t_ns, d.start_ns, d.end_ns)
        m.state_missing[group] = missed_ticks(js.tick[js.tick > 0])
        m.limits[group] = limit_proximity(js.names, js.position, d.robot)
    for group, c in sorted(d.commands.items()):
        js = d.joints.get(group)
        if group == "arm" and js is not None and len(c.t_ns) and set(c.names) <= set(js.names):
            idx = [js.names.index(n) for n in c.names]
            f = command_vs_state(c.t_ns, c.position, js.t_ns, js.position[:, idx])
            if f is not None:
                m.following[group] = f
        for lat in latencies(c.stage_mono_ns):
            lat.stage = f"{group} {lat.stage}"
            m.latency.append(lat)
    for side, h in sorted(d.hands.items()):
        ok = (h.recv_mono_ns > 0) & (h.parsed_mono_ns > 0)
        if ok.any():
            x = (h.parsed_mono_ns[ok] - h.recv_mono_ns[ok]) / 1e6
            m.latency.insert(0, Latency(f"{side} hand recv→parsed", int(ok.sum()),
                                        {p: float(np.percentile(x, p)) for p in PERCENTILES}, float(x.max())))
    for r in d.retarget:
        branch = "arm" if r.topic.endswith("arm") else "hand"
        label = branch if r.file == d.paths[0] else f"{r.file.name}:{branch}"
        holds = {pb.HoldReason.Name(int(k)) if int(k) in pb.HoldReason.values() else str(k): int(n)
                 for k, n in zip(*np.unique(r.hold[r.hold != 0], return_counts=True), strict=True)}
        stats = {}
        for name, v in r.metrics.items():
            v = v[np.isfinite(v)]
            if v.size and np.any(v != 0):
                stats[name] = (float(np.median(v)), float(np.percentile(v, 95)))
        switches = None
        if branch == "arm" and np.any(r.metrics.get("branch", np.zeros(0)) != 0):
            b = r.metrics["branch"]
            switches = int(np.count_nonzero(np.diff(b) != 0))
        jumps = None
        if branch == "arm" and d.robot is not None and r.position.ndim == 2 \
                and r.position.shape[1] == d.robot.arm_dof and np.isfinite(r.position).all():
            jumps = find_jumps(r.t_ns, r.position, d.robot.arm_limits.v_max)
        text = jumps.sentence(r.names, d.start_ns) if jumps is not None else ""
        m.retarget.append(RetargetStats(label, int(r.t_ns.size), holds, stats, switches, jumps, text))
    for e in d.events:
        m.events[e.kind] = m.events.get(e.kind, 0) + 1
        if e.kind in ("SUCCESS", "FAILURE"):
            m.outcome = (e.kind, e.text, e.source)
    m.checks = _checks(m)
    return m


def _checks(m: SessionMetrics) -> list[Check]:
    out: list[Check] = []
    if not m.hands:
        out.append(Check("hand tracking", "none recorded", "bad", "a demonstration needs the operator's hand"))
    for side, s in m.hands.items():
        out.append(Check(f"{side} hand rate", f"{s.rate_hz:.1f} Hz",
                         _grade(s.rate_hz, *HAND_RATE_HZ, higher_is_better=True),
                         f"≥ {HAND_RATE_HZ[0]:g} Hz ok, ≥ {HAND_RATE_HZ[1]:g} Hz check"))
        frac = s.dropout_s / m.tracked_s if m.tracked_s else 0.0
        out.append(Check(f"{side} hand dropouts", f"{len(s.dropouts)} ({s.dropout_s:.2f} s, {100 * frac:.1f} %)",
                         _grade(frac, *TRACKING_LOST_FRAC, higher_is_better=False),
                         f"≤ {100 * TRACKING_LOST_FRAC[0]:g} % of the teleoperated time ok, "
                         f"≤ {100 * TRACKING_LOST_FRAC[1]:g} % check"))
    for name, c in m.cameras.items():
        lost = max(c.missing, c.dropped_counter or 0)
        out.append(Check(f"camera {name} drops", f"{lost} of {c.expected} ({100 * c.drop_frac:.1f} %)",
                         _grade(c.drop_frac, *CAMERA_DROP_FRAC, higher_is_better=False),
                         f"≤ {100 * CAMERA_DROP_FRAC[0]:g} % ok, ≤ {100 * CAMERA_DROP_FRAC[1]:g} % check"))
    for group, s in m.state.items():
        missing = m.state_missing.get(group, 0)
        frac = missing / (s.count + missing) if s.count + missing else 0.0
        out.append(Check(f"robot {group} state gaps", f"{missing} missed ticks ({100 * frac:.2f} %)",
                         _grade(frac, *STATE_MISSING_FRAC, higher_is_better=False),
                         f"≤ {100 * STATE_MISSING_FRAC[0]:g} % ok, ≤ {100 * STATE_MISSING_FRAC[1]:g} % check"))
    for r in m.retarget:
        if r.jumps is not None:
            out.append(Check(f"retarget {r.label} jumps", r.jump_text,
                             "warn" if r.jumps.frames else "ok",
                             "no arm step faster than the joint's velocity limit (×1.1) allows: an action the robot can follow"))
        out.append(Check(f"retarget {r.label} holds", f"{sum(r.holds.values())} of {r.frames} ({100 * r.hold_frac:.1f} %)",
                         _grade(r.hold_frac, *HOLD_FRAC, higher_is_better=False),
                         f"≤ {100 * HOLD_FRAC[0]:g} % ok, ≤ {100 * HOLD_FRAC[1]:g} % check"))
    for group, (p95, worst) in m.following.items():
        out.append(Check(f"robot {group} follows its commands", f"p95 {p95:.3f} rad, max {worst:.3f} rad a frame later",
                         "ok" if p95 <= FOLLOW_P95_RAD else "warn",
                         f"the measured {group} one 1/{FOLLOW_FPS} s frame after each command: p95 ≤ {FOLLOW_P95_RAD:g} rad "
                         "ok (the dataset's action is then what the robot did)"))
    queue = m.counters.get("recorder/queue_dropped", 0)
    if queue:
        out.append(Check("recorder queue drops", str(queue), "bad", "any message the recorder dropped is lost data"))
    errors = m.events.get("ERROR", 0)
    if errors:
        out.append(Check("error events", str(errors), "warn", "read the events below"))
    if m.outcome is None:
        out.append(Check("outcome", "not marked", "info", "no SUCCESS/FAILURE event"))
    else:
        kind, why, source = m.outcome
        who = "the simulation" if source == "sim" else "the operator"
        out.append(Check("outcome", kind, "ok" if kind == "SUCCESS" else "warn",
                         f"{who} judged it: {why}" if why else f"{who} marked the attempt {kind.lower()}"))
    return out
