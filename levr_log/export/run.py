"""`levr export`: sessions → one LeRobot v3.0 dataset, refusing bad episodes, interrupt-safe.

While it runs everything lives next to the destination ROOT, in ROOT.partial/:

    INCOMPLETE      what this directory is and how to finish it (`--resume`)
    state.json      fingerprint of inputs + parameters; `--resume` refuses a different one
    derived/        retargeting computed on the fly (`--params`)
    shards/NNNN/    one finalized LeRobot dataset per session; `NNNN.done` marks it complete
    tree/           past MERGE_GROUP shards: groups of shards merged in parallel tasks, level by level
    merged/         the shards (or groups) merged by LeRobot's aggregate (videos copied, never re-encoded)

ROOT.partial has no meta/info.json, so LeRobot cannot load it; only a merged dataset that passed
validation is renamed to ROOT, and an existing ROOT (`--overwrite`) is replaced only at that moment.
An interrupt (Ctrl-C, SIGTERM) leaves finished shards in place; `--resume` redoes only the rest.

Every session becomes its own shard whatever the worker count, and shards merge in input order,
so `--workers N` produces the same dataset as `--workers 1` by construction (tested).
Order of work: scan and plan every session first — a refused episode stops the export before
anything is written — then write shards, merge, record provenance, validate, publish.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import resource
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from levr_log.errors import UserError
from levr_log.export import provenance
from levr_log.export.episodes import windows
from levr_log.export.plan import EpisodePlan, EpisodeRefused, FeatureReport, Rules, plan_episode
from levr_log.export.presets import PRESET_NAMES, Preset
from levr_log.export.presets import preset as make_preset
from levr_log.export.report import Reporter
from levr_log.export.retarget_bridge import params_identity
from levr_log.export.streams import ACTION_SOURCES, derived_kind, derived_source_hash, load_session
from levr_log.export.workers import EngineWorkers, Workers
from levr_log.export.writer import CameraSource, Encoding, ShardJob, quiet_codecs
from levr_log.log import LogFile, graceful_signals, topics
from levr_log.log.metadata import DERIVED_METADATA, RENDER_METADATA, file_sha256

INCOMPLETE_NOTE = """This directory is an INCOMPLETE levr export, not a dataset.
Finish it by running the same `levr export` command again with --resume;
delete it to start over. Finished sessions are under shards/.
"""


# LeRobot's aggregate appends every shard's video to the current output file by rewriting that file,
# so one merge of n shards costs more than n times a shard: 300 merged in one go took 259 s, in groups
# of 30 then the 10 groups 61.6 s + 8.5 s (benchmarks/b13_ray.py) — and the groups are parallel tasks.
MERGE_GROUP = 32


class ExportInterrupted(UserError):
    exit_code = 130


@dataclass
class ExportRequest:
    sessions: Sequence[Path]
    repo_id: str
    root: Path
    preset: str = "levr"
    fps: int = 30
    task: str = ""
    workers: int = 1
    actions: str = "retarget"
    params: str | Path | None = None  # a YAML file or a shipped set name (levr_log.retarget)
    retargeted: Sequence[Path] = ()
    cameras: Sequence[Path] = ()  # `levr render` outputs; a sim session without one is rendered on the fly
    encoding: Encoding = field(default_factory=Encoding)
    rules: Rules | None = None
    overwrite: bool = False
    resume: bool = False
    skip_invalid: bool = False
    ray: str | None = None  # a Ray cluster's address (levr_log/batch): scans, shards and the merge run on it
    environment_state: bool = False  # + observation.environment_state: the sim cube's pose (sim sessions only)
    state_only: bool = False  # no camera features (sim sessions are not rendered): for state-based policies
    merge_group: int = MERGE_GROUP  # shards merged per task of the merge tree (see _merge_tree)

    @property
    def partial(self) -> Path:
        return self.root.with_name(self.root.name + ".partial")


@dataclass
class EpisodeInfo:
    session: str
    label: str
    task: str
    outcome: str
    frames: int
    window_s: tuple[float, float]
    trimmed_s: tuple[float, float]
    reports: list[FeatureReport]
    t0_ns: int = 0  # session time of row 0; row k is at t0_ns + round(k·1e9/fps)


@dataclass
class SessionScan:
    index: int
    session: Path
    derived: tuple[Path, ...]
    sha256: dict[str, str]
    derived_metadata: list[dict]
    effort_unit: str
    cameras: dict[str, CameraSource]
    sides: tuple[str, ...]
    episodes: list[tuple[EpisodePlan, str, str, str]]  # (plan, task, outcome, label)
    refused: list[str]
    preset: Preset  # made for the session's embodiment
    embodiment: tuple[str, str]  # (name, hash)


@dataclass
class ExportResult:
    root: Path
    repo_id: str
    episodes: list[EpisodeInfo]
    refused: list[str]
    frames: int
    wall_s: float
    cpu_s: float
    bytes: int
    videos_checked: int
    resumed_shards: int

    @property
    def fps(self) -> float:
        return self.frames / self.wall_s if self.wall_s else 0.0


def export(req: ExportRequest, reporter: Reporter | None = None) -> ExportResult:
    """Run a whole export (see the module docstring); raises UserError subclasses on bad input."""
    rep = reporter or Reporter()
    t0, c0 = time.perf_counter(), _cpu_s()
    req = _sort_inputs(req)
    _check_request(req)
    params = params_identity(req.params) if req.params is not None else None  # a bad file says so now
    rules = req.rules or Rules(fps=req.fps)
    partial = req.partial
    if partial.exists() and not req.resume:
        raise UserError(f"an interrupted export is at {partial}; add --resume to finish it, or delete it to start over")
    if req.root.exists() and not req.overwrite:
        raise UserError(f"{req.root} already exists; add --overwrite to replace it (it stays intact until the new dataset is complete)")
    if req.root.exists() and not (req.root / "meta" / "info.json").is_file():
        raise UserError(f"{req.root} exists and is not a LeRobot dataset; --overwrite only replaces datasets")
    if req.resume and not partial.exists():
        raise UserError(f"there is nothing to resume: {partial} does not exist")
    fresh = not partial.exists()
    partial.mkdir(parents=True, exist_ok=True)
    (partial / "INCOMPLETE").write_text(INCOMPLETE_NOTE)
    try:
        with graceful_signals():
            return _run(req, rules, partial, rep, t0, c0, params)
    except UserError:
        if fresh and not any((partial / "shards").glob("*.done")):
            shutil.rmtree(partial, ignore_errors=True)  # nothing worth resuming: leave no trace
        raise
    except KeyboardInterrupt:
        raise ExportInterrupted(
            f"interrupted: {_done(req, partial)} of {len(req.sessions)} session(s) are exported in {partial} "
            "(marked INCOMPLETE); run the same command with --resume to finish"
        ) from None
    except OSError as e:  # disk full, file too large: nothing is published, finished shards are kept
        kept = _done(req, partial)
        if fresh and not kept:
            shutil.rmtree(partial, ignore_errors=True)
        then = (f"{kept} of {len(req.sessions)} session(s) are exported in {partial} (marked INCOMPLETE); free some "
                "space and run the same command with --resume") if partial.exists() else "free some space and run it again"
        raise UserError(f"writing the dataset failed ({e.strerror or e}): nothing was published at {req.root}; {then}") \
            from None
    finally:
        rep.close()


def _run(req: ExportRequest, rules: Rules, partial: Path, rep: Reporter, t0: float, c0: float,
         params: dict[str, str] | None) -> ExportResult:
    derived, sha256 = _pair_derived(req.sessions, req.retargeted)
    if req.cameras:
        rendered, sha = _pair_by_hash(req.sessions, req.cameras, sha256)
        sha256.update(sha)
        for i, files in rendered.items():
            derived[i] = derived.get(i, ()) + files
    scan_args = [(i, Path(s), derived.get(i, ()), sha256, req, rules, partial) for i, s in enumerate(req.sessions)]
    with (Workers(req.workers, len(scan_args)) if req.ray is None else EngineWorkers(req.ray)) as pool:
        result = _run_with(req, rules, partial, rep, params, scan_args, pool)
    result.wall_s, result.cpu_s = time.perf_counter() - t0, _cpu_s() - c0  # workers reaped: their CPU counts
    return result


def _run_with(req, rules, partial, rep, params, scan_args, pool: Workers) -> ExportResult:
    rep.phase("scanning sessions", len(scan_args))
    scans = pool.map(_scan_one, scan_args, rep)
    preset = _common_preset(scans)
    refused = [r for s in scans for r in s.refused]
    if refused and not req.skip_invalid:
        more = f" ({len(refused) - 1} more; --skip-invalid exports the rest)" if len(refused) > 1 else " (--skip-invalid exports the rest)"
        raise EpisodeRefused(refused[0] + more)
    cameras, sides = _common_schema(scans)
    tracking_sides = preset.tracking_sides(sides)
    features = preset.features({c: s.shape for c, s in cameras.items()}, tracking_sides)
    jobs = [
        ShardJob(
            index=s.index, session=s.session, root=partial / "shards" / f"{s.index:04d}",
            repo_id=f"{req.repo_id}-shard{s.index:04d}", preset=preset, features=features,
            sides=tracking_sides, fps=rules.fps, episodes=[(p, task) for p, task, _, _ in s.episodes],
            cameras=s.cameras, encoding=req.encoding,
            decode_threads=max(1, (os.cpu_count() or 2) // max(1, min(req.workers, len(scans)))),
        )
        for s in scans
        if s.episodes
    ]
    if not jobs:
        raise UserError("no episode is left to export" + (f": {refused[0]}" if refused else ""))
    fingerprint = provenance.digest({
        "sessions": [s.sha256 for s in scans], "preset": preset.name, "embodiment": scans[0].embodiment,
        "rules": rules.as_dict(),
        "encoding": req.encoding.as_dict(), "actions": req.actions, "task": req.task, "repo_id": req.repo_id,
        "skip_invalid": req.skip_invalid, "params": params["hash"] if params else "",
        "environment_state": req.environment_state, "state_only": req.state_only,
        "features": features, "levr": _levr_version(),
    })
    _check_state(partial, fingerprint)

    resumed = _prepare_shards(partial, jobs)
    todo = [j for j in jobs if not _done_marker(partial, j).exists()]
    rep.phase("exporting frames", sum(j.frames for j in jobs))
    rep.advance(sum(j.frames for j in jobs) - sum(j.frames for j in todo))
    for result in pool.write(todo, rep):
        job = next(j for j in todo if j.index == result["index"])
        _done_marker(partial, job).write_text(json.dumps(result, sort_keys=True))

    episodes = [
        EpisodeInfo(s.session.name, label, task, outcome, p.n,
                    ((p.window.start_ns - p.origin_ns) / 1e9, (p.window.end_ns - p.origin_ns) / 1e9),
                    (p.trimmed_start_s, p.trimmed_end_s),
                    [r for r in p.reports if not r.feature.startswith("operator ") or r.feature[9:] in tracking_sides],
                    int(p.ticks_ns[0]))
        for s in scans for p, task, outcome, label in s.episodes
    ]
    shards = _merge_tree(pool, [j.root for j in jobs], req.repo_id, partial / "tree", max(2, req.merge_group), rep)
    rep.phase("merging and validating", 1)
    merged = partial / "merged"
    record = _provenance(req, rules, preset.name, scans, episodes, refused, fingerprint, params)
    report = pool.call(_finish, (shards, req.repo_id, merged, record, [e.frames for e in episodes]))
    rep.advance(1)
    _promote(merged, req.root, partial)
    return ExportResult(
        root=req.root, repo_id=req.repo_id, episodes=episodes, refused=refused, frames=sum(e.frames for e in episodes),
        wall_s=0.0, cpu_s=0.0, bytes=_size(req.root),  # the times are set by _run, once the workers are reaped
        videos_checked=report.videos_checked, resumed_shards=resumed,
    )


# -- scanning -------------------------------------------------------------------------------------
def _scan_one(args) -> SessionScan:
    index, session, derived, sha256, req, rules, partial = args
    from levr_log.embodiment.session import session_embodiment

    robot = session_embodiment(session)
    preset = dataclasses.replace(make_preset(req.preset, robot), environment_state=req.environment_state)
    with LogFile(session) as lf:
        has_retarget = topics.RETARGET_ARM in lf.topics
        renderable = topics.SIM_STATE in lf.topics and RENDER_METADATA in lf.metadata() and not any(
            t.startswith("/camera/") for t in lf.topics)
    kinds = [derived_kind(d) for d in derived]
    if req.state_only:  # its camera files are not read, and nothing is rendered
        derived = tuple(d for d, k in zip(derived, kinds, strict=True) if k != "cameras")
    if req.actions == "retarget" and "retarget" not in kinds and not has_retarget and req.params:
        from levr_log.export.retarget_bridge import retarget_to_file

        derived = (*derived, retarget_to_file(session, req.params,
                                              partial / "derived" / f"{index:04d}-{session.stem}.retarget.mcap"))
    if renderable and "cameras" not in kinds and not req.state_only:
        from levr_log.render.session import render_to_file

        derived = (*derived, render_to_file(session, partial / "derived" / f"{index:04d}-{session.stem}.cameras.mcap"))
    s = load_session(session, derived, action_source=req.actions, sha256=sha256, robot=robot,
                     environment_state=req.environment_state)
    if req.state_only:
        s.cameras = {}
    sides = tuple(sorted(s.tracking)) or ("right",)
    episodes, refused = [], []
    wins = windows(s.events, s.start_ns, s.end_ns)
    for n, w in enumerate(wins):
        label = f"episode {n + 1}/{len(wins)}"
        try:
            plan = plan_episode(s, w, rules, label=label, tracking_sides=preset.tracking_sides(("left", "right")))
        except EpisodeRefused as e:
            refused.append(str(e))
            continue
        episodes.append((plan, req.task or w.task or s.task or "teleoperation", w.outcome, label))
    cams = {c: CameraSource(ci.topic, (ci.height, ci.width), ci.file) for c, ci in s.cameras.items()}
    unit = s.hand_state.effort_unit if s.hand_state is not None else ""
    return SessionScan(index, session, tuple(derived), s.sha256, s.derived_metadata, unit, cams, sides, episodes, refused,
                       preset, (robot.name, robot.hash))


def _common_preset(scans: list[SessionScan]) -> Preset:
    """One dataset is one robot: every session must be of the same embodiment."""
    first = scans[0]
    for s in scans[1:]:
        if s.embodiment != first.embodiment:
            raise UserError(f"sessions are of different robots: {first.session.name} is {first.embodiment[0]}, "
                            f"{s.session.name} is {s.embodiment[0]}; one dataset needs one embodiment")
    return first.preset


def _common_schema(scans: list[SessionScan]) -> tuple[dict[str, CameraSource], tuple[str, ...]]:
    first = scans[0]
    for s in scans[1:]:
        a = {c: v.shape for c, v in first.cameras.items()}
        b = {c: v.shape for c, v in s.cameras.items()}
        if a != b:
            raise UserError(
                f"sessions disagree on cameras: {first.session.name} has {_cams(a)}, {s.session.name} has {_cams(b)}; "
                "one dataset needs one camera set"
            )
    return first.cameras, tuple(sorted({side for s in scans for side in s.sides}))


def _sort_inputs(req: ExportRequest) -> ExportRequest:
    """Derived files given among the sessions (`levr export demos/*.mcap` after `levr render demos/*.mcap`
    matches the cameras files too) join the sessions they were made from, as --cameras / --retargeted."""
    sessions, cams, retargeted = [], [], []
    for path in map(Path, req.sessions):
        if not path.is_file():
            sessions.append(path)  # _check_request says what is wrong with it
            continue
        with LogFile(path) as lf:
            derived = DERIVED_METADATA in lf.metadata()
        if not derived:
            sessions.append(path)
        elif derived_kind(path) == "cameras":
            cams.append(path)
        else:
            retargeted.append(path)
    if not cams and not retargeted:
        return req
    if not sessions:
        raise UserError(f"only derived files were given ({', '.join(p.name for p in cams + retargeted)}); "
                        "export needs the sessions they were made from")
    return dataclasses.replace(req, sessions=tuple(sessions), cameras=(*req.cameras, *cams),
                               retargeted=(*req.retargeted, *retargeted))


def _cams(c: dict[str, tuple[int, int]]) -> str:
    return ", ".join(f"{k} {w}×{h}" for k, (h, w) in sorted(c.items())) or "no cameras"


def _pair_by_hash(sessions: Sequence[Path], derived: Sequence[Path],
                  known: dict[str, str]) -> tuple[dict[int, tuple[Path, ...]], dict[str, str]]:
    """Derived files paired with the sessions they name by content hash (camera files always do)."""
    hashes = [known.get(str(Path(s))) or file_sha256(s) for s in sessions]
    by_hash = {h: i for i, h in enumerate(hashes)}
    out: dict[int, list[Path]] = {}
    for d in derived:
        with LogFile(d) as lf:
            h = derived_source_hash(lf.metadata())
        if h not in by_hash:
            raise UserError(f"{d} was derived from a session that is not among the inputs (source sha256 {h[:12]}…)")
        out.setdefault(by_hash[h], []).append(Path(d))
    return {i: tuple(v) for i, v in out.items()}, {str(Path(s)): h for s, h in zip(sessions, hashes, strict=True)}


def _pair_derived(
    sessions: Sequence[Path], derived: Sequence[Path]
) -> tuple[dict[int, tuple[Path, ...]], dict[str, str]]:
    """Derived file(s) for each session: by the source hash they record, else one per session in order.

    Also returns the session hashes pairing computed (`str(path)` → sha256), so no file is hashed twice."""
    if not derived:
        return {}, {}
    sources = {}
    for d in derived:
        with LogFile(d) as lf:  # a missing or broken file says so now, in one sentence
            sources[Path(d)] = derived_source_hash(lf.metadata())
    if all(sources.values()):
        return _pair_by_hash(sessions, derived, {})
    if len(derived) != len(sessions):
        raise UserError(
            f"{len(derived)} --retargeted file(s) for {len(sessions)} session(s): give one per session, in the same order"
        )
    return {i: (Path(d),) for i, d in enumerate(derived)}, {}


# -- shards ---------------------------------------------------------------------------------------
def _done_marker(partial: Path, job: ShardJob) -> Path:
    return partial / "shards" / f"{job.index:04d}.done"


def _prepare_shards(partial: Path, jobs: list[ShardJob]) -> int:
    """Delete shards an interrupt left half-written; return how many finished ones are reused."""
    (partial / "shards").mkdir(exist_ok=True)
    reused = 0
    for j in jobs:
        if _done_marker(partial, j).exists() and (j.root / "meta" / "info.json").exists():
            reused += 1
        else:
            _done_marker(partial, j).unlink(missing_ok=True)
            shutil.rmtree(j.root, ignore_errors=True)
    shutil.rmtree(partial / "merged", ignore_errors=True)
    return reused


def _check_state(partial: Path, fingerprint: str) -> None:
    state = partial / "state.json"
    if state.exists():
        old = json.loads(state.read_text()).get("fingerprint")
        if old != fingerprint:
            raise UserError(
                f"{partial} was started with other inputs or parameters; run the original command with --resume, "
                "or delete it to start over"
            )
    else:
        state.write_text(json.dumps({"fingerprint": fingerprint}, sort_keys=True))


def _finish(args):
    """Merge, provenance, validation — in a worker when there are workers, so that the parent never
    imports LeRobot (and torch) a second time."""
    shards, repo_id, merged, record, lengths = args
    from levr_log.export.validate import validate_dataset

    _merge(shards, repo_id, merged)
    _canonical_stats(merged)
    provenance.write_provenance(merged, record)
    return validate_dataset(merged, repo_id, lengths)


def _merge_tree(pool: Workers, shards: list[Path], repo_id: str, tree: Path, group: int, rep: Reporter) -> list[Path]:
    """Merge shards in order, `group` at a time, one task per group, level after level, until one
    merge of at most `group` datasets is left (for _finish). The grouping depends only on the shard
    count, so every engine and worker count gives the same dataset."""
    shutil.rmtree(tree, ignore_errors=True)
    level = 0
    while len(shards) > group:
        outs = [tree / f"L{level}-{g:04d}" for g in range(0, len(shards), group)]
        rep.phase(f"merging {len(shards)} shards in groups of {group}", len(outs))
        pool.map(_merge_one, [(shards[g * group:(g + 1) * group], f"{repo_id}-L{level}-{g:04d}", o)
                              for g, o in enumerate(outs)], rep)
        shards, level = outs, level + 1
    return shards


def _merge_one(args) -> Path:
    shards, repo_id, out = args
    _merge(shards, repo_id, out)
    return out


def _merge(shards: list[Path], repo_id: str, out: Path) -> None:
    from lerobot.datasets.aggregate import aggregate_datasets

    quiet_codecs()
    shutil.rmtree(out, ignore_errors=True)
    with contextlib.redirect_stderr(io.StringIO()):  # aggregate's tqdm bars
        aggregate_datasets(
            repo_ids=[f"{repo_id}-shard{i:04d}" for i in range(len(shards))], aggr_repo_id=repo_id,
            roots=list(shards), aggr_root=out,
        )


def _promote(merged: Path, root: Path, partial: Path) -> None:
    """Swap the validated dataset into place: the old ROOT survives until the new one is there."""
    old = partial / "previous"
    if root.exists():
        shutil.rmtree(old, ignore_errors=True)
        root.rename(old)
    merged.rename(root)
    shutil.rmtree(partial, ignore_errors=True)


def _canonical_stats(root: Path) -> None:
    """Rewrite meta/stats.json with sorted keys: LeRobot aggregates stats through a set, so its key
    order follows PYTHONHASHSEED and the same data would give different bytes run to run."""
    path = root / "meta" / "stats.json"
    path.write_text(json.dumps(json.loads(path.read_text()), indent=4, sort_keys=True))


def _provenance(req, rules, preset, scans, episodes, refused, fingerprint, params) -> dict:
    from levr_log.log.metadata import DERIVED_METADATA

    return {
        "levr_version": _levr_version(),
        "preset": preset,
        "embodiment": {"name": scans[0].embodiment[0], "hash": scans[0].embodiment[1]},
        "fps": rules.fps,
        "rules": rules.as_dict(),
        "encoding": req.encoding.as_dict(),
        "actions": {"source": req.actions, "topics": ["/retarget/arm", "/retarget/hand"] if req.actions == "retarget"
                    else ["/robot/arm/command", "/robot/hand/command"]},
        "retarget_params": None if not params else {"spec": Path(req.params).name, **params},
        "sessions": [
            {"file": s.session.name, "sha256": s.sha256.get(str(s.session), ""), "hand_effort_unit": s.effort_unit,
             "derived": [{"file": d.name, "sha256": s.sha256.get(str(d), ""), "metadata": m.get(DERIVED_METADATA, {})}
                         for d, m in zip(s.derived, s.derived_metadata, strict=False)]}
            for s in scans
        ],
        "episodes": [
            {"episode_index": i, "session": e.session, "label": e.label, "task": e.task, "outcome": e.outcome,
             "frames": e.frames, "t0_ns": e.t0_ns, "window_s": list(e.window_s), "trimmed_s": list(e.trimmed_s),
             "features": [{"feature": r.feature, "source": r.source, "rule": r.rule, "tolerance_ms": r.tolerance_ms,
                           "bad_ticks": r.bad_ticks, "worst_ms": r.worst_ms if r.worst_ms != float("inf") else None,
                           "required": r.required, "filled_ticks": r.filled_ticks} for r in e.reports]}
            for i, e in enumerate(episodes)
        ],
        "refused": refused,
        "fingerprint": fingerprint,
    }


# -- small helpers --------------------------------------------------------------------------------
def _check_request(req: ExportRequest) -> None:
    if not req.sessions:
        raise UserError("no session files were given")
    if req.preset not in PRESET_NAMES:
        raise UserError(f"unknown preset {req.preset!r}; choose one of {', '.join(PRESET_NAMES)}")
    if req.actions not in ACTION_SOURCES:
        raise UserError(f"--actions must be one of {', '.join(ACTION_SOURCES)}, not {req.actions!r}")
    if req.fps <= 0 or req.fps > 1000:
        raise UserError(f"--fps must be between 1 and 1000, not {req.fps}")
    if req.workers < 1:
        raise UserError(f"--workers must be at least 1, not {req.workers}")
    parts = req.repo_id.split("/")
    if len(parts) != 2 or not all(parts) or any(c in req.repo_id for c in " \\:"):
        raise UserError(f"--repo-id must look like USER/NAME, not {req.repo_id!r}")
    if len({Path(s).resolve() for s in req.sessions}) != len(req.sessions):
        raise UserError("the same session file is given twice")
    for s in req.sessions:
        LogFile(s).close()


def _done(req: ExportRequest, partial: Path) -> int:
    return len(list((partial / "shards").glob("*.done"))) if (partial / "shards").exists() else 0


def _cpu_s() -> float:
    own = time.process_time()
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own + kids.ru_utime + kids.ru_stime


def _size(root: Path) -> int:
    return sum(f.stat().st_size for f in root.rglob("*") if f.is_file())


def _levr_version() -> str:
    from levr_log import __version__

    return __version__
