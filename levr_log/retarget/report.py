"""One-screen summaries of retargeting runs (rich tables; the CLI prints them)."""

from __future__ import annotations

from collections.abc import Sequence

from rich.table import Table

from levr_log.retarget.metrics import SessionMetrics, combine
from levr_log.retarget.session import RetargetResult

# (label, attribute, format, better) — better: "low", "high" or "" (no preference)
ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("frames", "frames", "{:d}", ""),
    ("fingertip error mean (mm)", "fingertip_error_mm_mean", "{:.2f}", "low"),
    ("fingertip error p95 (mm)", "fingertip_error_mm_p95", "{:.2f}", "low"),
    ("pinch error mean (mm)", "pinch_error_mm_mean", "{:.2f}", "low"),
    ("pinch error p95 (mm)", "pinch_error_mm_p95", "{:.2f}", "low"),
    ("frames with a pinch", "pinched_frames", "{:d}", ""),
    ("pinch closure median (mm)", "pinch_closure_mm_median", "{:.2f}", "low"),
    ("pinch closure p95 (mm)", "pinch_closure_mm_p95", "{:.2f}", "low"),
    ("hand frames over the velocity limit", "hand_over_velocity_limit_frac", "{:.1%}", "low"),
    ("hand jitter (rad, 2nd difference RMS)", "hand_jitter_rad", "{:.4f}", "low"),
    ("IK position error max (mm)", "ik_position_error_mm_max", "{:.2g}", "low"),
    ("IK orientation error max (deg)", "ik_orientation_error_deg_max", "{:.2g}", "low"),
    ("arm holds", "arm_hold_count", "{:d}", "low"),
    ("hand holds", "hand_hold_count", "{:d}", "low"),
    ("arm limit-hit frames", "arm_limit_hit_frames", "{:d}", "low"),
    ("hand limit-hit frames", "hand_limit_hit_frames", "{:d}", "low"),
    ("q7 branch switches", "branch_switches", "{:d}", "low"),
    ("q7 grid searches", "grid_searches", "{:d}", "low"),
    ("workspace-clamped frames", "clamped_frames", "{:d}", "low"),
    ("manipulability mean", "manipulability_mean", "{:.4f}", "high"),
    ("arm jumps over the velocity limit (frames)", "arm_jump_frames", "{:d}", "low"),
    ("largest arm step (rad)", "arm_step_rad_max", "{:.3f}", "low"),
    ("arm velocity peak (rad/s)", "arm_velocity_peak", "{:.3f}", "low"),
    ("arm acceleration peak (rad/s²)", "arm_acceleration_peak", "{:.2f}", "low"),
    ("arm jerk peak (rad/s³)", "arm_jerk_peak", "{:.1f}", "low"),
    ("hand velocity peak (rad/s)", "hand_velocity_peak", "{:.3f}", "low"),
    ("hand acceleration peak (rad/s²)", "hand_acceleration_peak", "{:.2f}", "low"),
    ("hand jerk peak (rad/s³)", "hand_jerk_peak", "{:.1f}", "low"),
    ("hand solver evaluations / frame", "hand_evaluations_mean", "{:.1f}", "low"),
    ("compute ms / frame", "ms_per_frame", "{:.3f}", "low"),
)


def _fmt(m: SessionMetrics, attr: str, fmt: str) -> str:
    v = getattr(m, attr)
    return "–" if v is None else fmt.format(v)


def _holds(m: SessionMetrics) -> str:
    parts = [f"arm {k} {n}" for k, n in m.arm_holds.items()] + [f"hand {k} {n}" for k, n in m.hand_holds.items()]
    return ", ".join(parts) or "none"


def summary_table(results: Sequence[RetargetResult]) -> Table:
    """Per-session columns and an overall column, one row per metric."""
    title = f"retargeting with {results[0].params_name} ({results[0].params_hash[:12]})" if results else ""
    t = Table(title=title, show_edge=False, pad_edge=False)
    t.add_column("metric")
    columns = [r.metrics for r in results]
    for r in results:
        t.add_column(r.source.name, justify="right")
    if len(results) > 1:
        columns.append(combine(columns))
        t.add_column("overall", justify="right", style="bold")
    for label, attr, fmt, _ in ROWS:
        t.add_row(label, *(_fmt(m, attr, fmt) for m in columns))
    t.add_row("holds by reason", *(_holds(m) for m in columns))
    return t


def compare_table(a: Sequence[RetargetResult], b: Sequence[RetargetResult]) -> Table:
    """Overall metrics of two parameter sets on the same sessions, side by side, with B − A."""
    ma, mb = combine([r.metrics for r in a]), combine([r.metrics for r in b])
    name_a, name_b = a[0].params_name, b[0].params_name
    t = Table(title=f"{len(a)} session(s): A = {name_a} ({a[0].params_hash[:12]}), "
                    f"B = {name_b} ({b[0].params_hash[:12]})", show_edge=False, pad_edge=False)
    for col, just in (("metric", "left"), (f"A {name_a}", "right"), (f"B {name_b}", "right"), ("B − A", "right"),
                      ("", "left")):
        t.add_column(col, justify=just)
    for label, attr, fmt, better in ROWS:
        va, vb = getattr(ma, attr), getattr(mb, attr)
        if va is None or vb is None:
            t.add_row(label, _fmt(ma, attr, fmt), _fmt(mb, attr, fmt), "–", "")
            continue
        d = vb - va
        verdict = ""
        # Differences under 1 % (or at rounding level) are noise, not a verdict.
        if better and abs(d) > 0.01 * max(abs(va), abs(vb)) and abs(d) > 1e-9:
            verdict = "B better" if (d < 0) == (better == "low") else "A better"
        diff = fmt.replace("{:", "{:+").format(d) if isinstance(d, int) else f"{d:+.3g}"
        t.add_row(label, fmt.format(va), fmt.format(vb), diff, verdict)
    t.add_row("holds by reason", _holds(ma), _holds(mb), "", "")
    return t


def paths_line(results: Sequence[RetargetResult]) -> str:
    return "wrote " + ", ".join(str(r.output) for r in results)


def jump_lines(results: Sequence[RetargetResult]) -> list[str]:
    """A warning per output whose arm targets a robot cannot follow (levr_log/retarget/jumps.py)."""
    return [f"warning: {r.output.name} ({r.params_name}): {r.metrics.arm_jump_frames} of {r.metrics.frames} arm "
            f"frames jump over the velocity limit (largest step {r.metrics.arm_step_rad_max:.3f} rad); "
            f"`levr report` shows when (a set with `arm.within_limits`, e.g. xhand_franka_v3, keeps the arm within them)"
            for r in results if r.metrics.arm_jump_frames]
