"""What `levr capture` shows: a one-line live status and the final one-screen summary."""

from __future__ import annotations

import sys

from rich.live import Live
from rich.table import Table

from levr_log.capture.session import Capture, CaptureStatus, CaptureSummary
from levr_log.log import topics
from levr_log.ui import console, human_bytes

_SHORT = {
    topics.VR_RAW: "lines",
    topics.VR_RIGHT_HAND: "right",
    topics.VR_LEFT_HAND: "left",
    topics.VR_HEAD: "head",
    topics.ROBOT_ARM_STATE: "arm",
    topics.ROBOT_HAND_STATE: "hand",
}


def status_line(s: CaptureStatus) -> str:
    parts = [f"{s.elapsed_s:6.1f} s"]
    for topic in sorted(s.written):
        name = _SHORT.get(topic) or topics.camera_name(topic)
        if name is None or topic.endswith("/calibration"):
            continue
        parts.append(f"{name} {s.rates_hz.get(topic, 0.0):.0f}/s")
    parts.append(f"drops {s.dropped}")
    if s.source_dropped:
        parts.append(f"source drops {s.source_dropped}")
    if s.rejected:
        parts.append(f"rejected {s.rejected}")
    parts.append(human_bytes(s.size_bytes))
    return "  ".join(parts)


def print_ready(cap: Capture) -> None:
    """What is listening, where it records — the first thing an operator (or a script) reads."""
    q = cap.quest
    listen = []
    if q and q.tcp_address:
        listen.append(f"tcp {q.tcp_address[0]}:{q.tcp_address[1]}")
    if q and q.udp_address:
        listen.append(f"udp {q.udp_address[0]}:{q.udp_address[1]}")
    cams = ", ".join(n for r in cap.cameras for n in r.source.names) or "none"
    console.print(f"recording to {cap.config.out}; Quest on {', '.join(listen)}; cameras: {cams}; "
                  f"robot: {cap.config.robot or 'none'}; Ctrl-C to stop", soft_wrap=True)


class LiveStatus:
    """The status line: redrawn in place on a terminal, one line every 10 s in a log."""

    def __init__(self, log_every: int = 10) -> None:
        self._live = Live(console=console, refresh_per_second=4, transient=True) if sys.stdout.isatty() else None
        self._n = 0
        self._every = log_every

    def __enter__(self) -> LiveStatus:
        if self._live:
            self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live:
            self._live.__exit__(*exc)

    def update(self, s: CaptureStatus) -> None:
        if self._live:
            self._live.update(status_line(s))
        elif self._n % self._every == 0:
            console.print(status_line(s), soft_wrap=True)
        self._n += 1


def print_summary(summary: CaptureSummary) -> None:
    rec = summary.recorder
    rate = rec.size_bytes / rec.duration_s * 60 if rec.duration_s > 0 else 0.0
    console.print(
        f"[bold]{rec.path}[/bold]: {rec.duration_s:.1f} s, {human_bytes(rec.size_bytes)} "
        f"({human_bytes(rate)}/min) — {summary.stopped_because}"
    )
    table = Table(show_edge=False, pad_edge=False)
    for col, justify in (("topic", "left"), ("written", "right"), ("rate Hz", "right"), ("dropped", "right")):
        table.add_column(col, justify=justify)
    for topic in sorted(set(rec.written) | set(rec.dropped)):
        n = rec.written.get(topic, 0)
        table.add_row(topic, str(n), f"{n / rec.duration_s:.1f}" if rec.duration_s > 0 else "-",
                      str(rec.dropped.get(topic, 0)))
    console.print(table)
    c = summary.counters
    console.print(
        f"Quest: {c.get('vr/lines', 0)} lines, {c.get('vr/connections', 0)} TCP connections "
        f"({c.get('vr/probes', 0)} probes), {c.get('vr/datagrams', 0)} datagrams, "
        f"dialect {summary.dialect or 'not seen'}, pinky_shifted={summary.pinky_shifted}"
    )
    if summary.rejected:
        console.print("rejected lines: " + ", ".join(f"{k} {v}" for k, v in sorted(summary.rejected.items())))
    drops = rec.total_dropped
    console.print(f"recorder drops: {drops}" + ("" if drops == 0 else "  [red](the disk or the writer fell behind)[/red]"))
    if summary.source_dropped:
        console.print("source drops: " + ", ".join(f"{k} {v}" for k, v in sorted(summary.source_dropped.items())))
    if c.get("robot/missed_samples"):
        console.print(f"robot state samples the server skipped: {c['robot/missed_samples']}")
    if rec.error:
        console.print(f"[red]error: {rec.error}[/red]")
