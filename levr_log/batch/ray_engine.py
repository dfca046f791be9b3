"""A Ray cluster: one Ray task per item, on any node; outputs go to a path every node sees.

- Address: `auto` (the cluster `ray start` made on this machine), `local` (an in-process cluster
  of this machine's cores) or HOST:PORT of a head node. Ray is imported only here. Ray authenticates
  by token (~/.ray/auth_token or RAY_AUTH_TOKEN_PATH); a missing one is said in one sentence.
- A task whose worker or node dies is run again (`MAX_RETRIES`); tasks publish by rename, so the
  retry leaves the bytes a single run leaves. A task that keeps dying is refused, with that reason.
- Progress: tasks send their counts to a small actor on the driver's node (no CPU reserved),
  polled by the driver, so the bar moves across the cluster, not only when tasks finish.
- Ctrl-C: every pending task is cancelled (a running one gets KeyboardInterrupt and removes its
  `.partial` file), then the interrupt goes on.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from collections.abc import Iterator, Sequence
from typing import Any

from levr_log.batch.engine import Engine, Task, Tracker, register
from levr_log.errors import UserError

MAX_RETRIES = 3
_POLL_S = 0.25
_CANCEL_WAIT_S = 30.0
# What tasks need from the driver's environment (headless MuJoCo, no Hub traffic).
_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "HF_HUB_OFFLINE", "HF_HUB_DISABLE_TELEMETRY", "HF_LEROBOT_HOME",
        "TOKENIZERS_PARALLELISM")
_INSTALL = "--ray needs Ray: install levr with its cluster extra (pip install -e '.[cluster]', as make test does)"


def _ray():
    try:
        import ray
    except ImportError:
        raise UserError(_INSTALL) from None
    return ray


@register("ray")
class RayEngine(Engine):
    def __init__(self, address: str) -> None:
        ray = _ray()
        self.address = address
        env = {k: os.environ[k] for k in _ENV if k in os.environ}
        kw: dict[str, Any] = dict(runtime_env={"env_vars": env}, log_to_driver=False, logging_level=logging.ERROR,
                                  configure_logging=True)
        self._owned = not ray.is_initialized()
        if self._owned:
            _check_reachable(address)
            try:
                if address == "local":
                    ray.init(include_dashboard=False, **kw)
                else:
                    ray.init(address=address, **kw)
            except ray.exceptions.AuthenticationError:
                raise UserError(f"the Ray cluster at {address!r} wants a token this machine does not have: copy the "
                                "output of `ray get-auth-token` on its head to ~/.ray/auth_token here, or point "
                                "RAY_AUTH_TOKEN_PATH at a file holding it") from None
            except (ConnectionError, ValueError, RuntimeError) as e:
                raise UserError(f"cannot reach a Ray cluster at {address!r} ({_first_line(e)}); start one with "
                                "`ray start --head`, or use --ray local") from None
        self.slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._tally = None
        self._calls = 0  # progress keys are (call, task): one actor serves every map of this engine

    def close(self) -> None:
        ray = _ray()
        if self._tally is not None:
            ray.kill(self._tally)
            self._tally = None
        if self._owned and ray.is_initialized():
            ray.shutdown()

    def _progress_actor(self):
        if self._tally is None:
            ray = _ray()
            from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

            here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=True)
            self._tally = ray.remote(num_cpus=0, scheduling_strategy=here)(_Tally).remote()
        return self._tally

    def run(self, tasks: Sequence[Task], track: Tracker) -> Iterator[int]:
        ray = _ray()
        if not tasks:
            return
        tally = self._progress_actor() if track.progress is not None else None
        remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_run_task)
        self._calls += 1
        call = self._calls
        pending = {remote.remote(t.fn, t.arg, (call, i), tally): i for i, t in enumerate(tasks)}
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=_POLL_S)
                for ref in ready:
                    i = pending.pop(ref)
                    try:
                        ok, value = ray.get(ref)
                    except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                            ray.exceptions.RaySystemError, ray.exceptions.ObjectLostError) as e:
                        ok, value = False, f"its worker died {MAX_RETRIES + 1} times ({_first_line(e)})"
                    except ray.exceptions.RayTaskError as e:
                        raise e.as_instanceof_cause() from None  # a bug in the task: say it as it was
                    (track.finished if ok else track.refused)(i, value)
                    yield i
                if tally is not None and pending:
                    try:
                        running = set(pending.values())
                        for (c, i), done in ray.get(tally.snapshot.remote(), timeout=5).items():
                            if c == call and i in running:
                                track.report(i, done)
                    except (ray.exceptions.RayError, TimeoutError):
                        tally = None  # the bar then moves as tasks finish
        except BaseException:
            _cancel(ray, list(pending))
            raise


def _cancel(ray, refs: list) -> None:
    """Interrupt every pending task and give the running ones time to remove their partial files."""
    for ref in refs:
        try:
            ray.cancel(ref, force=False)
        except Exception:  # noqa: BLE001 — already finished, or its node is gone: nothing to cancel
            pass
    if refs:
        ray.wait(refs, num_returns=len(refs), timeout=_CANCEL_WAIT_S)


class _Tally:
    """Progress by task: the latest count each task reported (a retry starts again from 0)."""

    def __init__(self) -> None:
        self.done: dict[tuple[int, int], int] = {}

    def set(self, key: tuple[int, int], n: int) -> None:
        self.done[key] = n

    def snapshot(self) -> dict[tuple[int, int], int]:
        return dict(self.done)


def _run_task(fn, arg, key: tuple[int, int], tally) -> tuple[bool, Any]:
    """In a Ray worker: run the task, send progress at most 4 times a second, refusals as results."""
    done = [0, 0.0]

    def step(n: int) -> None:
        done[0] += n
        now = time.monotonic()
        if tally is not None and now - done[1] >= _POLL_S:
            done[1] = now
            tally.set.remote(key, done[0])

    try:
        return True, fn(arg, step)
    except UserError as e:
        return False, str(e)


def _check_reachable(address: str) -> None:
    """HOST:PORT with nothing listening is said now: Ray itself retries a dead address for minutes."""
    if address in ("auto", "local") or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise UserError(f"--ray {address!r}: give auto, local or HOST:PORT of a Ray head node")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as e:
        raise UserError(f"cannot reach a Ray cluster at {address!r} ({e.strerror or e}); start one with "
                        "`ray start --head`, or use --ray local") from None


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__
