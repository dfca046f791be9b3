"""Running scans and shard writes in-process (one worker) or in a process pool.

Workers come from a forkserver that imported LeRobot once (≈3 s of CPU), so each starts in
milliseconds instead of re-importing torch; they ignore SIGINT (the parent decides what an interrupt
means and terminates them), report progress through a queue, and the forkserver is reaped at the
end so no process outlives the export and their CPU time is accounted to the parent.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.forkserver
import signal
import threading
import time

from levr_log.export.report import Reporter
from levr_log.export.writer import ShardJob, write_shard

_QUEUE = None


def _worker_init(queue) -> None:
    global _QUEUE
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what an interrupt means
    _QUEUE = queue


def _write_in_worker(job: ShardJob) -> dict:
    def progress(label: str, done: int, total: int) -> None:
        if _QUEUE is not None:
            _QUEUE.put((job.index, label, done, total))

    result = write_shard(job, progress)
    result["index"] = job.index
    return result


class Workers:
    """`map` (scans), `write` (shards, yielding results as they finish) and `call` (one task).

    The pool's start-up (≈3 s: its forkserver importing LeRobot and torch) runs in a background
    thread while the parent starts scanning sessions.
    """

    def __init__(self, workers: int, tasks: int) -> None:
        self.n = min(workers, tasks)
        self._pool = None
        self._queue = None
        self._warm: threading.Thread | None = None
        self._warm_error: BaseException | None = None

    def __enter__(self) -> Workers:
        if self.n > 1:  # (importing in a thread with one worker only fights the scan for the GIL)
            self._warm = threading.Thread(target=self._start, name="export-pool-start", daemon=True)
            self._warm.start()
        return self

    def _start(self) -> None:
        try:
            ctx = mp.get_context("forkserver")
            ctx.set_forkserver_preload(["levr_log.export.run", "levr_log.export.validate",
                                        "lerobot.datasets.lerobot_dataset", "lerobot.datasets.aggregate"])
            self._queue = ctx.Queue()
            self._pool = ctx.Pool(self.n, initializer=_worker_init, initargs=(self._queue,))
        except BaseException as e:  # noqa: BLE001 — re-raised in the parent's thread by _ready()
            self._warm_error = e

    def _ready(self) -> None:
        if self._warm is not None:
            self._warm.join()
            self._warm = None
        if self._warm_error is not None:
            raise self._warm_error

    @property
    def _warming(self) -> bool:
        return self._warm is not None and self._warm.is_alive()

    def __exit__(self, exc_type, *rest) -> None:
        if self._warm is not None:
            self._warm.join()
        if self._pool is None:
            return
        if exc_type is None:
            self._pool.close()
        else:
            self._pool.terminate()
        self._pool.join()
        server = getattr(mp.forkserver, "_forkserver", None)
        if server is not None and hasattr(server, "_stop"):
            server._stop()

    def map(self, fn, args: list, rep: Reporter) -> list:
        """fn over args in order: in this process while the pool starts, then in the pool."""
        out = []
        i = 0
        while i < len(args) and (self.n <= 1 or self._warming):
            out.append(fn(args[i]))
            rep.advance(1)
            i += 1
        self._ready()
        rest = args[i:]
        it = self._pool.imap(fn, rest) if self._pool and rest else (fn(a) for a in rest)
        for r in it:
            out.append(r)
            rep.advance(1)
        return out

    def call(self, fn, arg):
        self._ready()
        return self._pool.apply(fn, (arg,)) if self._pool else fn(arg)

    def write(self, jobs: list[ShardJob], rep: Reporter):
        self._ready()
        if not jobs:
            return
        if self._pool is None:
            for job in jobs:
                last = [0]

                def progress(label: str, done: int, total: int, _job=job, _last=last) -> None:
                    rep.episode(_job.index, label, done, total)
                    rep.advance(done - _last[0] if done >= _last[0] else done)
                    _last[0] = done

                result = write_shard(job, progress)
                result["index"] = job.index
                rep.episode_done(job.index)
                yield result
            return
        pending = {j.index: self._pool.apply_async(_write_in_worker, (j,)) for j in jobs}
        seen: dict[tuple[int, str], int] = {}
        while pending:
            _drain(self._queue, rep, seen)
            for idx in [i for i, r in pending.items() if r.ready()]:
                result = pending.pop(idx).get()
                rep.episode_done(idx)
                yield result
            time.sleep(0.05)
        _drain(self._queue, rep, seen)


def _drain(queue, rep: Reporter, seen: dict[tuple[int, str], int]) -> None:
    import queue as q

    while True:
        try:
            idx, label, done, total = queue.get_nowait()
        except q.Empty:
            return
        prev = seen.get((idx, label), 0)
        seen[(idx, label)] = done
        rep.episode(idx, label, done, total)
        rep.advance(done - prev)


# -- merge, publish -------------------------------------------------------------------------------


class EngineWorkers:
    """`Workers`' three calls on a batch engine (`--ray`): one task per scan, per shard, and the merge.

    A shard is written under a name of its own attempt and renamed into place when it is final, so a
    shard task run again after its worker died writes it afresh (LeRobot creates no dataset where one is).
    """

    def __init__(self, ray: str) -> None:
        from levr_log.batch import engine

        self._engine = engine(ray=ray)
        self.n = self._engine.slots

    def __enter__(self) -> EngineWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self._engine.close()

    def map(self, fn, args: list, rep: Reporter) -> list:
        from levr_log.batch import Task

        return self._engine.map([Task(_plain, (fn, a), f"task {i + 1}") for i, a in enumerate(args)], rep.advance)

    def call(self, fn, arg):
        from levr_log.batch import Task

        return self._engine.map([Task(_plain, (fn, arg), "merge")])[0]

    def write(self, jobs: list[ShardJob], rep: Reporter):
        from levr_log.batch import Task
        from levr_log.batch.engine import Tracker

        tasks = [Task(_shard_task, j, j.session.name, j.frames) for j in jobs]
        track = Tracker(tasks, rep.advance)
        for i in self._engine.run(tasks, track):
            if i not in track.refusals:
                rep.episode_done(jobs[i].index)
                yield track.results[i]
        track.outcome(tasks)  # a refused shard: said with its reason, after the others are kept


def _plain(fa, progress):
    fn, arg = fa
    return fn(arg)


def _shard_task(job: ShardJob, progress) -> dict:
    """Write one shard into `.NNNN.<pid>.partial` and rename it to NNNN once LeRobot finalized it."""
    import dataclasses
    import os
    import shutil

    tmp = job.root.with_name(f".{job.root.name}.{os.getpid()}.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    seen: dict[str, int] = {}

    def step(label: str, done: int, total: int) -> None:
        progress(done - seen.get(label, 0))
        seen[label] = done

    try:
        result = write_shard(dataclasses.replace(job, root=tmp), step)
        shutil.rmtree(job.root, ignore_errors=True)  # an earlier attempt that finished after all: same bytes
        tmp.rename(job.root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    result["index"] = job.index
    return result
