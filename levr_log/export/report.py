"""Progress of an export: one overall bar per phase and one bar per episode being written."""

from __future__ import annotations


class Reporter:
    """What the export tells its user while it runs. The default says nothing."""

    def phase(self, name: str, total: int) -> None: ...

    def advance(self, n: int = 1) -> None: ...

    def episode(self, key: int, label: str, done: int, total: int) -> None: ...

    def episode_done(self, key: int) -> None: ...

    def close(self) -> None: ...


class RichReporter(Reporter):
    """Bars on the terminal (levr_log.ui.progress: silent when stdout is not a terminal)."""

    def __init__(self) -> None:
        from levr_log.ui import progress

        self._p = progress(transient=False)
        self._p.start()
        self._overall = None
        self._overall_total = 1
        self._episodes: dict[int, tuple[str, int]] = {}

    def phase(self, name: str, total: int) -> None:
        if self._overall is not None:
            self._p.update(self._overall, completed=self._overall_total)
        self._overall_total = max(total, 1)
        self._overall = self._p.add_task(name, total=self._overall_total)

    def advance(self, n: int = 1) -> None:
        if self._overall is not None and n:
            self._p.advance(self._overall, n)

    def episode(self, key: int, label: str, done: int, total: int) -> None:
        cur = self._episodes.get(key)
        if cur is None or cur[0] != label:
            if cur is not None:
                self._p.remove_task(cur[1])
            self._episodes[key] = (label, self._p.add_task(f"  {label}", total=total))
        self._p.update(self._episodes[key][1], completed=done)

    def episode_done(self, key: int) -> None:
        cur = self._episodes.pop(key, None)
        if cur is not None:
            self._p.remove_task(cur[1])

    def close(self) -> None:
        self._p.stop()


def print_summary(result) -> None:
    """One screen: what was exported, how well it is aligned, how long it took, where it is."""
    from rich.table import Table

    from levr_log.ui import console, human_bytes

    table = Table(show_edge=False, pad_edge=False)
    for col, justify in (("#", "right"), ("session", "left"), ("episode", "left"), ("frames", "right"),
                         ("outcome", "left"), ("camera Δ ms", "right"), ("state age ms", "right"),
                         ("action age ms", "right"), ("no tracking", "right")):
        table.add_column(col, justify=justify)
    for i, e in enumerate(result.episodes):
        def worst(prefix: str, reports=e.reports) -> str:
            vals = [r.worst_ms for r in reports if r.feature.startswith(prefix)]
            return f"{max(vals):.1f}" if vals else "-"

        lost = sum(r.bad_ticks for r in e.reports if not r.required)
        table.add_row(str(i), e.session, e.label.removeprefix("episode "), str(e.frames), e.outcome or "-", worst("camera"), worst("arm state"),
                      worst("arm action"), str(lost))
    console.print(table)
    for t in sorted({e.task for e in result.episodes}):
        console.print(f"  task: {t}")
    console.print(
        f"[bold]{result.repo_id}[/bold] → {result.root}: {len(result.episodes)} episodes, {result.frames} frames, "
        f"{human_bytes(result.bytes)}; {result.wall_s:.1f} s wall ({result.fps:.0f} frames/s), "
        f"{result.cpu_s:.1f} s CPU; validated {result.videos_checked} video file(s)"
        + (f"; reused {result.resumed_shards} finished session(s)" if result.resumed_shards else "")
    )
    for e in result.episodes:
        for r in e.reports:
            if r.filled_ticks:
                console.print(f"  {e.session} {e.label}: {r.feature} missed {r.filled_ticks} isolated frame(s); "
                              "those ticks show the neighbouring frame (allowed up to 5 %, see meta/levr_provenance.json)")
    for r in result.refused:
        console.print(f"  [yellow]skipped[/yellow] {r}")
    console.print(f"load it with: LeRobotDataset({result.repo_id!r}, root={str(result.root)!r}, video_backend='pyav')")
