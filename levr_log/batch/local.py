"""This machine: the tasks in order in this process (one worker: per-unit progress), or over a pool
of spawned processes (not forked: the parent runs a progress-bar thread, and EGL and forked threads
do not mix); a pooled task's progress arrives when it finishes."""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from levr_log.batch.engine import Engine, Task, Tracker, register
from levr_log.errors import UserError


@register("local")
class LocalEngine(Engine):
    def __init__(self, workers: int = 1) -> None:
        self.slots = max(1, workers)

    def run(self, tasks: Sequence[Task], track: Tracker) -> Iterator[int]:
        if self.slots <= 1 or len(tasks) <= 1:
            for i, t in enumerate(tasks):
                done = [0]

                def step(n: int, _i=i, _done=done) -> None:
                    _done[0] += n
                    track.report(_i, _done[0])

                try:
                    track.finished(i, t.fn(t.arg, step))
                except UserError as e:
                    track.refused(i, e)
                yield i
            return
        pool = ProcessPoolExecutor(max_workers=min(self.slots, len(tasks)),
                                   mp_context=multiprocessing.get_context("spawn"))
        try:
            futures = {pool.submit(_call, t.fn, t.arg): i for i, t in enumerate(tasks)}
            pending = set(futures)
            while pending:
                ready, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in ready:
                    ok, value = f.result()
                    (track.finished if ok else track.refused)(futures[f], value)
                    yield futures[f]
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)  # running tasks see the same Ctrl-C and clean up
            raise
        pool.shutdown(wait=True)


def _call(fn, arg) -> tuple[bool, Any]:
    try:
        return True, fn(arg, _ignore)
    except UserError as e:
        return False, str(e)


def _ignore(n: int) -> None:
    pass
