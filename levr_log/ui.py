"""Terminal presentation shared by the commands: tables, progress bars, summaries."""

from __future__ import annotations

import sys

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from levr_log.log.info import FileInfo

# Not a terminal (CI logs, pipes): rich would wrap at 80 columns and cut topic names.
_WIDTH = None if sys.stdout.isatty() else 160
console = Console(highlight=False, width=_WIDTH)
err_console = Console(stderr=True, highlight=False, width=_WIDTH)


def progress(**kwargs) -> Progress:
    """A progress bar that degrades to nothing when stdout is not a terminal (CI logs stay short)."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        disable=not sys.stdout.isatty(),
        **kwargs,
    )


def human_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if abs(n) < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"


def print_file_info(info: FileInfo) -> None:
    console.print(
        f"[bold]{info.path}[/bold]  {human_bytes(info.size_bytes)}, {info.duration_s:.2f} s, "
        f"{info.message_count} messages  ({info.library})"
    )
    table = Table(show_edge=False, pad_edge=False)
    for col, justify in (
        ("topic", "left"), ("schema", "left"), ("count", "right"), ("rate Hz", "right"),
        ("median ms", "right"), ("max gap s", "right"), ("gaps", "right"),
    ):
        table.add_column(col, justify=justify)
    for t in info.topics:
        table.add_row(
            t.topic, t.schema, str(t.count), f"{t.rate_hz:.1f}", f"{t.median_interval_ms:.2f}",
            f"{t.max_gap_s:.3f}", str(t.gaps),
        )
    console.print(table)
    for name, record in info.metadata.items():
        shown = ", ".join(f"{k}={v}" for k, v in record.items() if v != "")
        console.print(f"  metadata [cyan]{name}[/cyan]: {shown}")
    if info.attachments:
        console.print(f"  attachments: {', '.join(info.attachments)}")
    for d in info.damage:
        console.print(f"  [red]damaged[/red] {d}", soft_wrap=True)


def print_embodiments(robots) -> None:
    table = Table(show_edge=False, pad_edge=False)
    for col in ("name", "arm", "IK", "end effector", "backends", "description"):
        table.add_column(col)
    for r in robots:
        ee = f"{r.ee_kind} ({r.ee_dof})" if r.ee_dof else r.ee_kind
        table.add_row(r.name, f"{r.arm_dof} joints", r.spec.arm.ik.type, ee, ", ".join(r.spec.backends), r.spec.description)
    console.print(table)
    console.print("Use one with --embodiment NAME, or write your own YAML (docs/embodiments.md) and "
                  "`levr embodiments check FILE`.")


def print_check(report) -> None:
    for item in report.items:
        mark = "[green]ok  [/green]" if item.ok else "[red]FAIL[/red]"
        console.print(f"{mark} {item.name:<13} {item.detail}")
    n_bad = sum(not i.ok for i in report.items)
    console.print(f"{report.robot}: " + ("every check passed" if not n_bad else f"{n_bad} of {len(report.items)} checks failed"))
