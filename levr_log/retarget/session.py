"""Offline retargeting of recorded sessions into derived MCAP files.

A derived file holds `/retarget/arm` and `/retarget/hand` at the log times of the tracking
frames they came from (so `SessionReader([session, derived])` merges them on one timeline), the
parameters as an attachment, and a `levr.derived` metadata record naming the source by content
hash. Same source + same parameters → same bytes: the writer runs in deterministic mode and the
only non-deterministic output field (`compute_ns`) is written as 0 — timing goes to the summary.
Outputs are written to a temporary name and renamed, so a failure never leaves half a file and
never touches the source.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from levr_log import __version__
from levr_log.batch.engine import publish
from levr_log.embodiment import Robot
from levr_log.embodiment.session import record, session_embodiment
from levr_log.errors import UserError
from levr_log.log import LogFile, SessionWriter, topics
from levr_log.log.metadata import DERIVED_METADATA, EMBODIMENT_METADATA, file_sha256
from levr_log.retarget.metrics import MetricsAccumulator, SessionMetrics
from levr_log.retarget.params import RetargetParams
from levr_log.retarget.pipeline import RetargetPipeline

if TYPE_CHECKING:
    from levr_log.batch import Engine

PARAMS_ATTACHMENT = "retarget_params.yaml"
METRICS_METADATA = "levr.retarget_metrics"
_INPUT_TOPICS = (topics.VR_LEFT_HAND, topics.VR_RIGHT_HAND, topics.SESSION_EVENTS)


class RetargetInputError(UserError):
    """A session that cannot be retargeted (e.g. it has no hand tracking)."""


@dataclass(frozen=True)
class Job:
    source: Path
    params: RetargetParams
    output: Path
    robot: Robot | None = None  # None: the session's own embodiment
    frames: int = 0  # tracking frames to retarget (the progress units)


@dataclass
class RetargetResult:
    source: Path
    output: Path
    params_name: str
    params_hash: str
    embodiment: str
    metrics: SessionMetrics
    wall_s: float
    cpu_s: float


def hand_frame_count(source: str | os.PathLike[str], params: RetargetParams) -> int:
    """Check that `source` can be retargeted with `params`; return its number of tracking frames."""
    topic = topics.HAND_TOPICS[params.side]
    with LogFile(source) as f:
        counts = {c.topic: c.count for c in f.channels}
        derived = DERIVED_METADATA in f.metadata()
    if counts.get(topic, 0) == 0:
        others = [t for t in (topics.VR_LEFT_HAND, topics.VR_RIGHT_HAND) if counts.get(t, 0)]
        if others:
            side = "left" if others[0] == topics.VR_LEFT_HAND else "right"
            hint = f"; it has {others[0]}, so set `side: {side}` in the parameters"
        elif derived:
            hint = "; it is a derived file — retarget the session it was made from"
        else:
            hint = " (it holds no hand tracking at all)"
        raise RetargetInputError(f"{source}: has no {topic} messages to retarget{hint}")
    return counts[topic]


def output_path(source: Path, out_dir: Path | None, params: RetargetParams, tagged: bool,
                embodiment: str | None = None) -> Path:
    """`<stem>.retarget.mcap` next to the source (or in out_dir); `tagged` adds the params name, and
    another embodiment than the session's adds its name — so one session holds several outputs."""
    parts = [source.stem, "retarget"] + ([embodiment] if embodiment else []) + ([params.name] if tagged else [])
    return (out_dir or source.parent) / (".".join(parts) + ".mcap")


def plan(sessions: Sequence[str | os.PathLike[str]], param_sets: Sequence[RetargetParams] | None,
         out_dir: str | os.PathLike[str] | None = None, robot: Robot | None = None) -> tuple[list[Job], int]:
    """Jobs for every (session, parameter set), checked up front; and the total frame count.

    `robot`: the embodiment to retarget onto (default: each session's own); `param_sets=None`: the
    parameters that embodiment names as its default.

    Checking everything before writing anything means a bad session in a batch fails the run
    before any output exists, not after an hour of work.
    """
    if not sessions:
        raise RetargetInputError("no session files were given")
    names = [p.name for p in param_sets or ()]
    if len(set(names)) != len(names):
        raise RetargetInputError(f"both parameter sets are named {names[0]!r}; give them different `name`s")
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        if out.exists() and not out.is_dir():
            raise RetargetInputError(f"{out}: --out must be a directory")
        out.mkdir(parents=True, exist_ok=True)
    jobs, total = [], 0
    for source in map(Path, sessions):
        own = session_embodiment(source)
        other = robot is not None and robot.hash != own.hash
        from levr_log.retarget.params import load_params

        default = (robot or own).spec.params
        for params in param_sets or [load_params(default)]:
            frames = hand_frame_count(source, params)
            total += frames
            # Another parameter set than the robot's own is named in the file, so outputs never overwrite.
            tagged = len(param_sets or ()) > 1 or params.name != default
            jobs.append(Job(source, params, output_path(source, out, params, tagged=tagged,
                                                        embodiment=robot.name if other else None),
                            robot if other else None, frames))
    return jobs, total


def retarget_session(source: str | os.PathLike[str], params: RetargetParams, out_path: str | os.PathLike[str],
                     progress: Callable[[int], None] | None = None, robot: Robot | None = None) -> RetargetResult:
    """Run the pipeline over one session (onto `robot`, default: the session's own embodiment) and
    write the derived file. `progress(n)` gets frame counts."""
    src, out = Path(source), Path(out_path)
    if out.resolve() == src.resolve():
        raise RetargetInputError(f"{out}: refusing to overwrite the source session with its retargeting output")
    hand_frame_count(src, params)
    robot = robot if robot is not None else session_embodiment(src)
    emb_meta, emb_files = record(robot)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    meta = {
        DERIVED_METADATA: {
            "kind": "retarget",
            "levr_version": __version__,
            "source_file": src.name,
            "source_sha256": file_sha256(src),
            "params_name": params.name,
            "params_hash": params.hash,
            "params_version": str(params.version),
            "side": params.side,
            "embodiment": robot.name,
            "embodiment_hash": robot.hash,
            "embodiment_action_hash": robot.action_hash,
        },
        EMBODIMENT_METADATA: emb_meta,
    }
    pipeline = RetargetPipeline(params, robot)
    acc = MetricsAccumulator(robot.ee_limits.v_max, robot.arm_limits.v_max)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")  # per process: a retried task never shares it
    try:
        attachments = {PARAMS_ATTACHMENT: params.to_yaml().encode(), **emb_files}
        with LogFile(src) as f, SessionWriter(tmp, metadata=meta, live=False, attachments=attachments) as w:
            wanted = [t for t in _INPUT_TOPICS if t in f.topics]
            pending = 0
            for m in f.messages(wanted):
                outputs = pipeline.step(m.topic, m.msg, m.log_time_ns)
                if not outputs:
                    continue
                (_, arm), (_, hand) = outputs
                acc.add(arm, hand, arm.compute_ns + hand.compute_ns)
                arm.compute_ns = hand.compute_ns = 0  # timing stays out of the file: same bytes every run
                for topic, msg in outputs:
                    w.write(topic, msg, m.log_time_ns)
                pending += 1
                if progress is not None and pending >= 64:
                    progress(pending)
                    pending = 0
            metrics = acc.finish()
            w.add_metadata(METRICS_METADATA, metrics.as_record())
        if progress is not None and pending:
            progress(pending)
        publish(tmp, out)
    except OSError as e:  # the disk is full, the file too large, the folder gone: nothing is published
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write {out}: {e.strerror or e}; nothing was written under that name") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return RetargetResult(src, out, params.name, params.hash, robot.name, metrics,
                          time.perf_counter() - wall0, time.process_time() - cpu0)


def retarget_many(jobs: Sequence[Job], workers: int = 1, progress: Callable[[int], None] | None = None,
                  engine: Engine | None = None) -> list[RetargetResult]:
    """Run jobs on `engine` (default: this machine, `workers` processes; one: in order, per-frame progress)."""
    from levr_log.batch import Task, map_on

    outs = [j.output.resolve() for j in jobs]
    if len(set(outs)) != len(outs):
        raise RetargetInputError("two jobs would write the same output file; give the sessions distinct names")
    tasks = [Task(_job_task, (j.source, j.params, j.output, (j.robot.to_yaml(), j.robot.name) if j.robot else None),
                  str(j.source), j.frames) for j in jobs]
    return map_on(engine, tasks, progress, workers)


def _job_task(job: tuple[Path, RetargetParams, Path, tuple[str, str] | None],
              progress: Callable[[int], None]) -> RetargetResult:
    """One job wherever it runs: the embodiment travels as its YAML (kinematic models do not pickle)."""
    from levr_log.embodiment import parse_embodiment

    source, params, output, embodiment = job
    robot = parse_embodiment(embodiment[0], label=embodiment[1]) if embodiment else None
    return retarget_session(source, params, output, progress, robot)


def read_derived(path: str | os.PathLike[str]) -> tuple[dict[str, str], SessionMetrics]:
    """The `levr.derived` record of a derived file and its metrics recomputed from its messages."""
    arm: dict[int, object] = {}
    hand: dict[int, object] = {}
    with LogFile(path) as f:
        meta = f.metadata().get(DERIVED_METADATA, {})
        for m in f.messages([topics.RETARGET_ARM, topics.RETARGET_HAND]):
            (arm if m.topic == topics.RETARGET_ARM else hand)[m.msg.source_log_time_ns] = m.msg
    try:
        robot = session_embodiment(path)
        v_max, arm_v_max = robot.ee_limits.v_max, robot.arm_limits.v_max
    except UserError:
        v_max = arm_v_max = None  # a derived file whose embodiment cannot be rebuilt: no velocity-limit figures
    acc = MetricsAccumulator(v_max, arm_v_max)
    for t in sorted(arm.keys() & hand.keys()):
        acc.add(arm[t], hand[t])
    return meta, acc.finish()
