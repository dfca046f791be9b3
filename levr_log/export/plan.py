"""Planning one episode: the tick grid, which sample each feature takes at each tick, or a refusal.

Rules and default tolerances (export at `fps`, default 30 Hz; `T = 1/fps`):

| feature group | source topic | rule | tolerance (default) | when violated |
|---|---|---|---|---|
| camera images | `/camera/<name>/image` | nearest frame (acquisition time) | \\|Δt\\| ≤ 0.6·T (20 ms); an isolated missed frame (≤ 5 % of ticks, never two in a row) shows its neighbour, ≤ 1.5·T away, counted as `filled` | refuse |
| arm state: q, dq, effort, O_T_EE | `/robot/arm/joint_state` (1 kHz) | latest at or before the tick | age ≤ 10 ms | refuse |
| hand state: q, effort | `/robot/hand/joint_state` (100 Hz) | linear interpolation between the bracketing samples | bracket ≤ 50 ms | refuse |
| action (default) | `/retarget/arm` + `/retarget/hand` | the path through the targets at the tick (linear between the bracketing targets; after the last, held) | latest target's age ≤ 250 ms | refuse |
| action (`--actions commands`) | `/robot/arm/command` + `/robot/hand/command` | latest at or before the tick: the command in force | age ≤ 250 ms | refuse |
| environment state (`--environment-state`, sim only) | `/sim/state` (1 kHz): the cube's free-joint pose | latest at or before the tick, on simulated time | age ≤ 10 ms | refuse |
| operator wrist + landmarks (levr preset) | `/vr/<side>_hand` | latest at or before the tick | age ≤ 100 ms | `tracking_valid = 0`, last value held |

The grid starts at the first frame of the first camera (by name) at which every source can be
sampled — so that camera's frames land exactly on ticks — and runs while every source can, to the
last action at the latest. A sim
session's grid is instead one tick per 1/fps of *simulated* time (levr_log/render/timeline.py),
placed at the host times the sim reached those instants: its rendered frames sit exactly there,
and robot state and actions are sampled at the same host times, however late the sim ran. If the
sources begin later or end earlier than the episode window by more than `max_trim_s` (1 s) the
session is truncated and the episode is refused, not shortened in silence. Every tick of every
required feature must be within tolerance, and no camera frame may serve two ticks: bad ticks are
counted per feature and any bad tick refuses the episode. The one exception is explicit and
reported: cameras drop or delay a frame now and then (USB bandwidth, a software renderer that
missed its deadline on a busy machine), and refusing a whole demonstration for one lost frame out
of dozens helps nobody, so isolated misses — up to `camera_max_filled_frac` of the ticks (at least
one), never two in a row — show the neighbouring frame and are counted per camera (`filled_ticks`,
in the summary and provenance). A miss shows up either as a tick with no frame within 0.6·T or as
a frame that would serve two ticks, depending on its phase to the grid; both count the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from levr_log.errors import UserError
from levr_log.export import align
from levr_log.export.episodes import Window
from levr_log.export.streams import JointSeries, SessionStreams, TrackingSeries
from levr_log.log import topics

NS = align.NS


class EpisodeRefused(UserError):
    """An episode that cannot be exported without padding; the message says why in one sentence."""


@dataclass(frozen=True)
class Rules:
    fps: int = 30
    camera_tol_frames: float = 0.6
    camera_fill_tol_frames: float = 1.5
    camera_max_filled_frac: float = 0.05
    arm_state_max_age_s: float = 0.010
    hand_state_max_gap_s: float = 0.050
    action_max_age_s: float = 0.250
    tracking_max_age_s: float = 0.100
    max_trim_s: float = 1.0

    @property
    def camera_tol_ns(self) -> int:
        return int(round(self.camera_tol_frames * NS / self.fps))

    def as_dict(self) -> dict[str, float]:
        return {
            "fps": self.fps,
            "camera_tolerance_ms": self.camera_tol_ns / 1e6,
            "camera_fill_tolerance_ms": self.camera_fill_tol_frames * 1e3 / self.fps,
            "camera_max_filled_frac": self.camera_max_filled_frac,
            "arm_state_max_age_ms": self.arm_state_max_age_s * 1e3,
            "hand_state_max_gap_ms": self.hand_state_max_gap_s * 1e3,
            "action_max_age_ms": self.action_max_age_s * 1e3,
            "tracking_max_age_ms": self.tracking_max_age_s * 1e3,
            "max_trim_s": self.max_trim_s,
        }


@dataclass
class FeatureReport:
    feature: str
    source: str
    rule: str
    tolerance_ms: float
    bad_ticks: int
    worst_ms: float  # largest error over the ticks (age, |Δt| or bracket)
    first_bad_s: float | None  # relative to the session start
    required: bool = True
    repeated_ticks: int = 0  # cameras: ticks that would show the previous tick's frame again
    first_repeat_s: float | None = None
    filled_ticks: int = 0  # cameras: isolated dropped frames shown as their neighbour (allowed, counted)


@dataclass
class EpisodePlan:
    session: Path
    window: Window
    ticks_ns: np.ndarray
    values: dict[str, np.ndarray]  # group → [ticks, d] float64 (see `_sample_*`)
    camera_log_ns: dict[str, np.ndarray]  # camera → [ticks] log time of the chosen frame (its identity)
    reports: list[FeatureReport] = field(default_factory=list)
    trimmed_start_s: float = 0.0
    trimmed_end_s: float = 0.0
    origin_ns: int = 0  # the session's start, for times shown to people
    calibration: tuple[np.ndarray, np.ndarray] | None = None  # VR→base (R_cal, t), see operator.py

    @property
    def n(self) -> int:
        return int(self.ticks_ns.size)


@dataclass(frozen=True)
class _Source:
    feature: str
    topic: str
    rule: str  # "nearest" | "latest" | "interpolate"
    t_ns: np.ndarray
    tol_ns: int


def plan_episode(s: SessionStreams, w: Window, rules: Rules, *, label: str, tracking_sides: tuple[str, ...] = ()) -> EpisodePlan:
    """Sample every feature of `s` on the grid inside window `w`, or raise EpisodeRefused."""
    origin = s.start_ns
    where = f"{s.path.name} {label} ({(w.start_ns - origin) / NS:.2f}–{(w.end_ns - origin) / NS:.2f} s)"
    sources = _required_sources(s, rules, where)
    lo, hi, lo_src, hi_src = w.start_ns, w.end_ns, "", ""
    for src in sources:
        first, last = _valid_span(src, s.sim)
        if first > lo:
            lo, lo_src = first, src.feature
        if last < hi:
            hi, hi_src = last, src.feature
    trim_start, trim_end = (lo - w.start_ns) / NS, (w.end_ns - hi) / NS
    if trim_start > rules.max_trim_s:
        raise EpisodeRefused(
            f"{where}: {lo_src} starts {trim_start:.2f} s after the episode starts (limit {rules.max_trim_s:g} s) — refused"
        )
    if trim_end > rules.max_trim_s:
        raise EpisodeRefused(
            f"{where}: {hi_src} ends {trim_end:.2f} s before the episode ends (limit {rules.max_trim_s:g} s; "
            "truncated session?) — refused"
        )
    if s.sim is not None:
        # A sim session's grid is on simulated time: the instants its rendered frames are of.
        ticks = s.sim.frames(rules.fps, lo, hi)[1]
    else:
        g0 = lo
        if s.cameras:
            ref = s.cameras[sorted(s.cameras)[0]].t_ns
            at = int(np.searchsorted(ref, lo, side="left"))
            if at < ref.size:
                g0 = int(ref[at])
        ticks = align.tick_times_ns(g0, hi, rules.fps)
    if ticks.size < 2:
        raise EpisodeRefused(f"{where}: only {ticks.size} tick(s) at {rules.fps} Hz where every source has data — refused")

    reports: list[FeatureReport] = []
    values: dict[str, np.ndarray] = {}
    frames: dict[str, np.ndarray] = {}
    # Ages and gaps are judged on the session's own clock: simulated time for a sim session, so a
    # sim that ran late (a busy machine) is not refused for its 10 ms of simulated time between
    # hand-state samples taking 60 ms of the host's.
    clock = s.sim.sim_of_host if s.sim is not None else (lambda t: t)
    at = clock(ticks)

    def check(src: _Source, sampled: align.Sampled) -> None:
        bad = ~sampled.ok
        finite = sampled.error_ns[sampled.error_ns < np.iinfo(np.int64).max]
        reports.append(FeatureReport(
            feature=src.feature, source=src.topic, rule=src.rule, tolerance_ms=src.tol_ns / 1e6,
            bad_ticks=int(bad.sum()), worst_ms=float(finite.max() / 1e6) if finite.size else float("inf"),
            first_bad_s=float((ticks[bad][0] - origin) / NS) if bad.any() else None,
        ))

    for src in sources:
        if src.rule == "nearest":
            cam = s.cameras[src.feature.removeprefix("camera ")]
            sm = align.nearest(clock(cam.t_ns), at, src.tol_ns)
            filled = _isolated_substitutes(clock(cam.t_ns), at, sm, rules)
            if filled.any():
                sm = align.Sampled(sm.index, sm.error_ns, sm.ok | filled)
            check(src, sm)
            reports[-1].filled_ticks = int(filled.sum())
            # A frame shown on two ticks is a made-up frame (a camera slower than the grid, or drops);
            # the only allowed ones are the counted isolated substitutes.
            rep = np.zeros(ticks.size, bool)
            rep[1:] = (sm.index[1:] == sm.index[:-1]) & sm.ok[1:] & ~filled[1:] & ~filled[:-1]
            if rep.any():
                reports[-1].repeated_ticks = int(rep.sum())
                reports[-1].first_repeat_s = float((ticks[rep][0] - origin) / NS)
            frames[cam.name] = cam.log_t_ns[np.clip(sm.index, 0, None)]
    _sample_joints(values, "arm", s.arm_state, at, clock, rules, check, sources, interpolate=False)
    _sample_joints(values, "hand", s.hand_state, at, clock, rules, check, sources, interpolate=True)
    on_path = s.action_source == "retarget"  # retargeting's targets: their path; commands: as sent
    _sample_action(values, "action.arm", s.arm_action, at, clock, check, sources, on_path)
    _sample_action(values, "action.hand", s.hand_action, at, clock, check, sources, on_path)
    if s.cube is not None:
        # The cube's pose on simulated time, as the frame's robot state is (latest sample at or before).
        t_sim, pose = s.cube
        src = _Source("environment state", topics.SIM_STATE, "latest", t_sim, int(round(rules.arm_state_max_age_s * NS)))
        sm = align.latest_before(t_sim, at, src.tol_ns)
        check(src, sm)
        values["env.cube_pose"] = pose[np.clip(sm.index, 0, None)]
    for side in tracking_sides:
        _sample_tracking(values, side, s.tracking.get(side), at, clock, rules, reports, (ticks[0] - origin) / NS, ticks)

    bad = [r for r in reports if r.required and r.bad_ticks]
    if bad:
        r = bad[0]
        what = {"nearest": "no frame within", "latest": "no sample younger than", "interpolate": "no samples bracketing it closer than"}[r.rule]
        raise EpisodeRefused(
            f"{where}: {r.feature} has {what} {r.tolerance_ms:g} ms{' of simulated time' if s.sim is not None else ''} "
            f"at {r.bad_ticks} of {ticks.size} ticks "
            f"(first at {r.first_bad_s:.2f} s, worst {r.worst_ms:.0f} ms) — refused, not padded"
        )
    rep = [r for r in reports if r.repeated_ticks]
    if rep:
        r = rep[0]
        raise EpisodeRefused(
            f"{where}: {r.feature} would repeat a frame at {r.repeated_ticks} of {ticks.size} ticks (first at "
            f"{r.first_repeat_s:.2f} s): it runs slower than {rules.fps} Hz or dropped frames — refused, not padded"
        )
    for key, arr in values.items():
        if key.startswith(("arm.", "hand.", "action.")) and not np.isfinite(arr).all():
            raise EpisodeRefused(f"{where}: {_describe(key)} holds no values (NaN) in this session — refused")
    return EpisodePlan(s.path, w, ticks, values, frames, reports, trim_start, trim_end, origin, s.calibration)


def _isolated_substitutes(t_src_ns: np.ndarray, ticks: np.ndarray, sm: align.Sampled, rules: Rules) -> np.ndarray:
    """Ticks that must show a neighbouring frame — the frame nearest the tick is too far (dropped or
    late), or it already served the previous tick — when such ticks are isolated and rare enough to
    allow (else none: the strict rules then refuse the episode). Both are one missed frame of a
    free-running camera; which of the two a miss becomes depends only on its phase to the grid."""
    wide = align.nearest(t_src_ns, ticks, int(round(rules.camera_fill_tol_frames * NS / rules.fps)))
    sub = ~sm.ok & wide.ok
    sub[1:] |= sm.ok[1:] & sm.ok[:-1] & (sm.index[1:] == sm.index[:-1])
    if not sub.any():
        return sub
    if (sub[1:] & sub[:-1]).any() or sub.sum() > max(1.0, rules.camera_max_filled_frac * ticks.size):
        return np.zeros_like(sub)
    return sub


def _describe(key: str) -> str:
    return {
        "arm.vel": "arm joint_state velocity", "arm.effort": "arm joint_state effort",
        "arm.ee_pose": "arm joint_state ee_pose (O_T_EE)", "hand.effort": "hand joint_state effort",
    }.get(key, key)


def _required_sources(s: SessionStreams, rules: Rules, where: str) -> list[_Source]:
    act_arm = topics.RETARGET_ARM if s.action_source == "retarget" else topics.ROBOT_ARM_COMMAND
    act_hand = topics.RETARGET_HAND if s.action_source == "retarget" else topics.ROBOT_HAND_COMMAND
    need: list[tuple[str, str, JointSeries | None, str, float]] = [
        ("arm state", topics.ROBOT_ARM_STATE, s.arm_state, "latest", rules.arm_state_max_age_s),
        ("hand state", topics.ROBOT_HAND_STATE, s.hand_state, "interpolate", rules.hand_state_max_gap_s),
        ("arm action", act_arm, s.arm_action, "latest", rules.action_max_age_s),
        ("hand action", act_hand, s.hand_action, "latest", rules.action_max_age_s),
    ]
    out = [
        _Source(f"camera {c.name}", c.topic, "nearest", c.t_ns, rules.camera_tol_ns)
        for c in (s.cameras[n] for n in sorted(s.cameras))
    ]
    for feature, topic, series, rule, tol_s in need:
        if series is None:
            hint = " (pass --params or --retargeted, or use --actions commands)" if "action" in feature else ""
            raise EpisodeRefused(f"{where}: the session has no {topic}, which the {feature} needs{hint}")
        out.append(_Source(feature, topic, rule, series.t_ns, int(round(tol_s * NS))))
    return out


def _valid_span(src: _Source, sim=None) -> tuple[int, int]:
    """First and last tick time (log time) at which `src` can be sampled within its tolerance —
    the tolerance counted on the session's own clock: simulated time for a sim session (`sim`, its
    SimTimeline), as the samples' ages are judged, so a sim catching up after running late does
    not put ticks beyond the span that the age check then refuses."""
    t = src.t_ns
    if sim is None:
        before = lambda x: int(x - src.tol_ns)  # noqa: E731
        after = lambda x: int(x + src.tol_ns)  # noqa: E731
    else:
        before = lambda x: int(sim.host_of_sim(sim.sim_of_host(np.array([x])) - src.tol_ns)[0])  # noqa: E731
        after = lambda x: int(sim.host_of_sim(sim.sim_of_host(np.array([x])) + src.tol_ns)[0])  # noqa: E731
    if src.rule == "nearest":
        return before(t[0]), after(t[-1])
    if src.rule == "latest":
        # An action track ends the episode at its last sample: past it the robot goes on to where that
        # command was heading (a followed path's goal, a plan's target), and repeating the command
        # there for up to its tolerance gave frames whose action the robot no longer did.
        return int(t[0]), int(t[-1]) if src.feature.endswith(" action") else after(t[-1])
    return int(t[0]), int(t[-1])


def _source(sources: list[_Source], feature: str) -> _Source:
    return next(s for s in sources if s.feature == feature)


def _sample_joints(values, group, series: JointSeries, ticks, clock, rules, check, sources, *, interpolate: bool) -> None:
    src = _source(sources, f"{group} state")
    cols = {"pos": series.position, "vel": series.velocity, "effort": series.effort, "ee_pose": series.ee_pose}
    cols = {k: v for k, v in cols.items() if v is not None}
    if interpolate:
        stacked = np.concatenate(list(cols.values()), axis=1)
        out, sm = align.interpolate(clock(series.t_ns), stacked, ticks, src.tol_ns)
        check(src, sm)
        at = 0
        for k, v in cols.items():
            values[f"{group}.{k}"] = out[:, at : at + v.shape[1]]
            at += v.shape[1]
    else:
        sm = align.latest_before(clock(series.t_ns), ticks, src.tol_ns)
        check(src, sm)
        idx = np.clip(sm.index, 0, None)
        for k, v in cols.items():
            values[f"{group}.{k}"] = v[idx]


def _sample_action(values, key, series: JointSeries, ticks, clock, check, sources, on_path: bool = True) -> None:
    src = _source(sources, key.replace("action.", "") + " action")
    t = clock(series.t_ns)
    sm = align.latest_before(t, ticks, src.tol_ns)
    check(src, sm)
    # Retargeting's targets: the path they describe, at the tick (between two targets within the age
    # rule, interpolated; after the last one, held) — 30 fps samples of a 70 Hz stream, no staircase.
    held = series.position[np.clip(sm.index, 0, None)]
    if not on_path:
        values[key] = held  # the commands a session recorded, each in force until the next
        return
    path, between = align.interpolate(t, series.position, ticks, src.tol_ns)
    values[key] = np.where(between.ok[:, None], path, held)


def _sample_tracking(values, side, tr: TrackingSeries | None, ticks, clock, rules: Rules, reports, first_s: float,
                     host_ticks: np.ndarray) -> None:
    """Operator features: held latest value plus a validity flag — never a refusal."""
    n = ticks.size
    pre = f"tracking.{side}"
    if tr is None:
        values[f"{pre}.p_unity"] = np.zeros((n, 3))
        values[f"{pre}.q_unity"] = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        values[f"{pre}.landmarks"] = np.zeros((n, 63))
        values[f"{pre}.valid"] = np.zeros((n, 1))
        reports.append(FeatureReport(f"operator {side}", topics.HAND_TOPICS[side], "latest",
                                     rules.tracking_max_age_s * 1e3, n, float("inf"), first_s, False))
        return
    max_age = int(round(rules.tracking_max_age_s * NS))
    has_w = np.isfinite(tr.p_wrist_unity).all(axis=1) & np.isfinite(tr.q_wrist_unity).all(axis=1)
    has_l = np.isfinite(tr.landmarks_unity.reshape(len(tr.t_ns), -1)).all(axis=1)
    ok = np.ones(n, bool)
    worst = 0.0
    for name, rows, arrays in (("wrist", has_w, (tr.p_wrist_unity, tr.q_wrist_unity)), ("landmarks", has_l, (tr.landmarks_unity,))):
        t = clock(tr.t_ns[rows])
        sm = align.latest_before(t, ticks, max_age)
        ok &= sm.ok
        finite = sm.error_ns[sm.ok]
        worst = max(worst, float(finite.max() / 1e6) if finite.size else float("inf"))
        if t.size:
            idx = np.where(sm.index >= 0, sm.index, 0)  # before the first packet: hold the first, flagged invalid
            picked = [a[rows][idx] for a in arrays]
        else:
            picked = [np.zeros((n, *a.shape[1:])) for a in arrays]
            if name == "wrist":
                picked[1] = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        if name == "wrist":
            values[f"{pre}.p_unity"], values[f"{pre}.q_unity"] = picked
        else:
            values[f"{pre}.landmarks"] = picked[0].reshape(n, 63)
    values[f"{pre}.valid"] = ok.astype(np.float64)[:, None]
    bad = ~ok
    reports.append(FeatureReport(f"operator {side}", topics.HAND_TOPICS[side], "latest", rules.tracking_max_age_s * 1e3,
                                 int(bad.sum()), worst, float((host_ticks[bad][0] - host_ticks[0]) / NS) + first_s if bad.any() else None, False))
