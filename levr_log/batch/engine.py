"""What every executor promises, whichever runs the tasks.

- One `Task` per item: a module-level function `fn(arg, progress)` (so it pickles to another
  process or node), the units of progress it will report, and a label that names it to the user.
- Refusals are results, not crashes: a task that raises a `UserError` (or whose worker died more
  often than it may be retried) is listed with its reason once every other task has finished —
  never dropped silently. Any other exception is a bug: the remaining tasks are cancelled.
- Ctrl-C cancels the tasks (each removes its own `.partial` output) and re-raises.
- Tasks publish their outputs themselves, atomically (a `.partial` name, then a rename), so a task
  run twice (a retry after a lost worker) leaves the same bytes as a task run once.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from levr_log.errors import UserError

ProgressFn = Callable[[int], None]
_ENGINES: dict[str, type[Engine]] = {}


@dataclass(frozen=True)
class Task:
    fn: Callable[[Any, ProgressFn], Any]
    arg: Any
    label: str
    units: int = 1  # what the task's progress calls add up to (advanced at once if it reports none)


class BatchRefused(UserError):
    """Some tasks were refused; the others finished and published their outputs (`results`)."""

    def __init__(self, refusals: list[tuple[str, str]], total: int, results: list[Any]) -> None:
        self.refusals, self.results = refusals, results
        first = "; ".join(why if label in why else f"{label}: {why}" for label, why in refusals[:3])
        more = f" ({len(refusals) - 3} more)" if len(refusals) > 3 else ""
        super().__init__(f"{len(refusals)} of {total} refused — {first}{more}; the other {total - len(refusals)} "
                         "finished")


class Engine:
    """Runs tasks; `map` returns their results in task order (see the module docstring)."""

    name = ""
    slots = 1  # tasks that run at once

    def run(self, tasks: Sequence[Task], track: Tracker) -> Iterator[int]:
        """Run every task, recording each result or refusal in `track`; yield its index as it finishes.
        Closing the iterator early (an exception, Ctrl-C) cancels the tasks still running."""
        raise NotImplementedError

    def map(self, tasks: Sequence[Task], progress: ProgressFn | None = None) -> list[Any]:
        track = Tracker(tasks, progress)
        for _ in self.run(tasks, track):
            pass
        return track.outcome(tasks)

    def close(self) -> None:
        pass

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def register(name: str):
    def add(cls: type[Engine]) -> type[Engine]:
        cls.name = name
        _ENGINES[name] = cls
        return cls

    return add


def engine(ray: str | None = None, workers: int = 1) -> Engine:
    """`ray`: None (a local pool of `workers` processes), `auto` (the running cluster `ray start`
    made), `local` (an in-process cluster) or HOST:PORT of a cluster's head."""
    if ray:
        from levr_log.batch import ray_engine  # noqa: F401 — registers "ray"

        return _ENGINES["ray"](ray)
    from levr_log.batch import local  # noqa: F401 — registers "local"

    return _ENGINES["local"](workers)


def map_on(eng: Engine | None, tasks: Sequence[Task], progress: ProgressFn | None = None, workers: int = 1) -> list[Any]:
    """`eng.map(tasks, progress)`; with no engine, on one of this machine's `workers` made for the call."""
    if eng is not None:
        return eng.map(tasks, progress)
    with engine(workers=workers) as local:
        return local.map(tasks, progress)


class Tracker:
    """Turns per-task progress (which a retried task restarts from 0) into one monotonic bar."""

    def __init__(self, tasks: Sequence[Task], progress: ProgressFn | None) -> None:
        self.units = [max(t.units, 0) for t in tasks]
        self.done = [0] * len(tasks)
        self.shown = 0
        self.progress = progress
        self.results: list[Any] = [None] * len(tasks)
        self.refusals: dict[int, str] = {}
        self.errors: dict[int, UserError] = {}

    def report(self, i: int, done: int) -> None:
        self.done[i] = min(done, self.units[i])
        self._show()

    def finished(self, i: int, result: Any) -> None:
        self.results[i] = result
        self.done[i] = self.units[i]
        self._show()

    def refused(self, i: int, why: str | UserError) -> None:
        if isinstance(why, UserError):
            self.errors[i] = why
        self.refusals[i] = str(why)
        self.done[i] = self.units[i]
        self._show()

    def _show(self) -> None:
        total = sum(self.done)
        if self.progress is not None and total > self.shown:
            self.progress(total - self.shown)
            self.shown = total

    def outcome(self, tasks: Sequence[Task]) -> list[Any]:
        if len(tasks) == 1 and 0 in self.errors:
            raise self.errors[0]  # one task: its own error, as it would say it alone
        if self.refusals:
            raise BatchRefused([(tasks[i].label, why) for i, why in sorted(self.refusals.items())], len(tasks),
                               self.results)
        return self.results


def publish(tmp: Path, out: Path) -> None:
    """Rename a task's `.OUT.PID.partial` to `out`, then remove the partial files of earlier attempts
    at the same output whose worker died before it could (a retried task writes under its own PID)."""
    os.replace(tmp, out)
    for stale in out.parent.glob(f".{out.name}.*.partial"):
        stale.unlink(missing_ok=True)
