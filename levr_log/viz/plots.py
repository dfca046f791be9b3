"""Report figures as PNG bytes: matplotlib's Agg canvas, fixed size and dpi, no metadata.

Figures are built without pyplot (no global state, no backend selection), under matplotlib's
default style so a user's matplotlibrc cannot change the bytes.
"""

from __future__ import annotations

import io

import cv2
import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from levr_log.viz.data import SessionData
from levr_log.viz.metrics import LIMIT_MARGIN_FRAC, SessionMetrics

DPI = 100
THUMB_WIDTH_PX = 160
_HOLD_COLOR = "#d62728"
_JUMP_COLOR = "#9467bd"


def _figure(w_in: float, h_in: float) -> Figure:
    fig = Figure(figsize=(w_in, h_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def _rel_s(t_ns: np.ndarray, start_ns: int) -> np.ndarray:
    return (np.asarray(t_ns, np.int64) - start_ns) / 1e9


def render(d: SessionData, m: SessionMetrics) -> dict[str, bytes]:
    """All figures of one session, by a stable key (the order of the report)."""
    with matplotlib.rc_context(matplotlib.rcParamsDefault):
        out: dict[str, bytes] = {}
        if d.hands:
            out["tracking"] = tracking(d, m)
        if d.cameras:
            out["cameras"] = cameras(d, m)
        if m.latency:
            out["latency"] = latency(m)
        if d.retarget:
            out["retarget"] = retarget(d, m)
        if d.joints:
            out["limits"] = limits(d, m)
        return out


def tracking(d: SessionData, m: SessionMetrics) -> bytes:
    sides = sorted(d.hands)
    fig = _figure(10, 2.6 * len(sides))
    axes = fig.subplots(len(sides), 2, squeeze=False, width_ratios=[2, 1])
    for row, side in enumerate(sides):
        h, s = d.hands[side], m.hands[side]
        t = _rel_s(h.t_ns, d.start_ns)
        ax = axes[row, 0]
        edges = np.arange(0.0, max(d.duration_s, 1e-9) + 1.0, 1.0)
        counts, _ = np.histogram(t, bins=edges)
        ax.stairs(counts, edges, color="C0")
        for a, b in s.dropouts:
            ax.axvspan((a - d.start_ns) / 1e9, (b - d.start_ns) / 1e9, color=_HOLD_COLOR, alpha=0.25, lw=0)
        ax.set_title(f"{side} hand: packets per second ({len(s.dropouts)} dropouts shaded)", fontsize=10)
        ax.set_xlabel("session time (s)")
        ax.set_ylabel("Hz")
        ax.set_xlim(0, max(d.duration_s, 1e-9))
        ax = axes[row, 1]
        iv = np.diff(h.t_ns) / 1e6
        if iv.size:
            hi = float(np.percentile(iv, 99.5)) * 1.2 + 1e-3
            ax.hist(np.clip(iv, 0, hi), bins=40, range=(0, hi), color="C0")
        ax.set_title(f"inter-arrival (median {s.median_ms:.1f} ms, σ {s.jitter_ms:.2f} ms)", fontsize=10)
        ax.set_xlabel("ms")
        ax.set_yscale("log")
    return _png(fig)


def cameras(d: SessionData, m: SessionMetrics) -> bytes:
    names = sorted(d.cameras)
    fig = _figure(10, 2.4 * len(names))
    axes = fig.subplots(len(names), 1, squeeze=False)[:, 0]
    for ax, name in zip(axes, names, strict=True):
        c, s = d.cameras[name], m.cameras[name]
        if c.t_ns.size > 1:
            t = _rel_s(c.t_ns[1:], d.start_ns)
            iv = np.diff(c.t_ns) / 1e6
            ax.plot(t, iv, ".", ms=3, color="C2")
            ax.axhline(s.stream.median_ms, color="0.5", lw=0.8)
            ax.set_ylim(0, max(float(iv.max()) * 1.15, 2 * s.stream.median_ms))
        counter = "" if s.dropped_counter is None else f", recorder counted {s.dropped_counter}"
        ax.set_title(f"camera {name}: frame interval ({s.missing} missing by interval{counter})", fontsize=10)
        ax.set_xlabel("session time (s)")
        ax.set_ylabel("ms")
        ax.set_xlim(0, max(d.duration_s, 1e-9))
    return _png(fig)


def latency(m: SessionMetrics) -> bytes:
    fig = _figure(10, 0.5 * len(m.latency) + 1.4)
    ax = fig.subplots()
    y = np.arange(len(m.latency))
    p50 = np.array([lat.percentiles_ms[50] for lat in m.latency])
    p90 = np.array([lat.percentiles_ms[90] for lat in m.latency])
    p99 = np.array([lat.percentiles_ms[99] for lat in m.latency])
    ax.barh(y, p99, color="C1", alpha=0.35, label="p99")
    ax.barh(y, p90, color="C1", alpha=0.6, label="p90")
    ax.barh(y, p50, color="C1", label="p50")
    ax.set_yticks(y, [lat.stage for lat in m.latency])
    ax.invert_yaxis()
    ax.set_xlabel("ms")
    ax.set_title("latency per stage", fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    return _png(fig)


_RETARGET_PANELS = (
    ("hand", "fingertip_error_mm", "fingertip error (mm)"),
    ("hand", "pinch_error_mm/index", "thumb–index pinch error (mm)"),
    ("arm", "position_error_mm", "IK position error (mm)"),
    ("arm", "orientation_error_deg", "IK orientation error (deg)"),
    ("arm", "manipulability", "manipulability"),
    ("any", "compute_ms", "compute per frame (ms)"),
)


def retarget(d: SessionData, m: SessionMetrics) -> bytes:
    """Per-frame diagnostics of each retargeting run; holds shaded red, arm jumps (steps over the
    velocity limit, levr_log/retarget/jumps.py) as purple lines."""
    panels = []
    for branch, key, title in _RETARGET_PANELS:
        series = [r for r in d.retarget if (branch == "any" or r.topic.endswith(branch))
                  and key in r.metrics and np.any(np.nan_to_num(r.metrics[key]) != 0)]
        if series:
            panels.append((key, title, series))
    panels.append(("hold", "holds (reason code, 0 = none)", d.retarget))
    # session_metrics made one RetargetStats per series, in order, with its jumps already found
    jumps_of = {id(r): s.jumps for r, s in zip(d.retarget, m.retarget, strict=True)}
    fig = _figure(10, 1.9 * len(panels))
    axes = fig.subplots(len(panels), 1, squeeze=False, sharex=True)[:, 0]
    for ax, (key, title, series) in zip(axes, panels, strict=True):
        for i, r in enumerate(series):
            t = _rel_s(r.t_ns, d.start_ns)
            label = f"{r.file.name}:{r.topic.rsplit('/', 1)[-1]}"
            if key == "hold":
                held = r.hold != 0
                ax.plot(t[held], r.hold[held], "|", ms=8, color=f"C{i}", label=f"{label} ({int(held.sum())})")
            else:
                ax.plot(t, r.metrics[key], lw=0.9, color=f"C{i}", label=label)
            jumps = jumps_of.get(id(r))
            if jumps is not None:
                for jump_t in _rel_s(jumps.times_ns, d.start_ns)[:500]:  # actions the arm cannot follow
                    ax.axvline(jump_t, color=_JUMP_COLOR, alpha=0.5, lw=1)
            for hold_t in t[r.hold != 0][:2000]:
                if key != "hold":
                    ax.axvline(hold_t, color=_HOLD_COLOR, alpha=0.08, lw=1)
        ax.set_title(title, fontsize=10)
        if len(series) > 1 or key == "hold":
            ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("session time (s)")
    axes[-1].set_xlim(0, max(d.duration_s, 1e-9))
    return _png(fig)


def limits(d: SessionData, m: SessionMetrics) -> bytes:
    groups = sorted(d.joints)
    fig = _figure(10, sum(0.28 * len(d.joints[g].names) + 1.2 for g in groups) + 0.3)
    axes = fig.subplots(len(groups), 1, squeeze=False,
                        height_ratios=[len(d.joints[g].names) + 3 for g in groups])[:, 0]
    for ax, group in zip(axes, groups, strict=True):
        lp = m.limits[group]
        y = np.arange(len(lp.names))
        margin = np.nan_to_num(lp.min_margin_frac, nan=0.5) * 100
        colors = ["#d62728" if v < LIMIT_MARGIN_FRAC * 100 else "C0" for v in margin]
        ax.barh(y, margin, color=colors)
        ax.axvline(LIMIT_MARGIN_FRAC * 100, color="0.3", lw=0.8, ls="--")
        ax.set_yticks(y, [n.removeprefix("right_hand_") for n in lp.names], fontsize=8)
        ax.invert_yaxis()
        ax.set_xlim(min(0.0, float(margin.min()) - 2), 50)
        ax.set_xlabel("closest approach to a limit (% of range); dashed: near-limit margin")
        ax.set_title(f"{group} joint-limit proximity", fontsize=10)
    return _png(fig)


def thumbnail_strip(frames_rgb: list[np.ndarray]) -> bytes:
    """One PNG with the frames side by side, each scaled to THUMB_WIDTH_PX wide."""
    tiles = []
    for f in frames_rgb:
        h, w = f.shape[:2]
        size = (THUMB_WIDTH_PX, max(1, round(h * THUMB_WIDTH_PX / w)))
        tiles.append(cv2.resize(f, size, interpolation=cv2.INTER_AREA))
    height = max(t.shape[0] for t in tiles)
    tiles = [np.pad(t, ((0, height - t.shape[0]), (0, 2), (0, 0)), constant_values=255) for t in tiles]
    strip = np.concatenate(tiles, axis=1)
    ok, png = cv2.imencode(".png", cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
    assert ok
    return png.tobytes()
