"""The catalog of a corpus: what a lab filters on before it retargets, renders or exports.

One row per MCAP file under the given directories. Every row has the file's identity (absolute
path, sha256, size), its span and message counts; a session's row adds where it came from (task,
host, operator, dialect, embodiment), the report's keep/check/discard verdict with the reasons of
every check that is not ok (computed over the session and the derived files made from it, as
`levr report` does), and which derived files exist with which parameter hash; a derived file's row
names its kind, source hash and parameters. Rows are sorted by path and the file is written in
one go (a `.partial` name, then a rename): the same corpus gives the same catalog.

A file that cannot be read (damaged, or not a levr log) does not stop the catalog: it gets a row of
kind `unreadable`, verdict `discard` and the reader's sentence as its reason, so a corpus with one
bad file is still catalogued and `--where "verdict = 'keep'"` leaves the bad file out. The same goes
for a session whose judgement fails on a damaged chunk.

Both passes run one task per file on the batch engine (`--workers`, `--ray`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from levr_log.batch.engine import publish
from levr_log.errors import UserError
from levr_log.log import LogError, LogFile, topics
from levr_log.log.metadata import DERIVED_METADATA, EMBODIMENT_METADATA, SESSION_METADATA, file_sha256

SESSION = "session"
UNREADABLE = "unreadable"


def find_mcaps(inputs: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """Every *.mcap under the directories (and the files given), hidden `.partial` files left out."""
    found: set[Path] = set()
    for i in map(Path, inputs):
        if i.is_dir():
            found.update(p.resolve() for p in i.rglob("*.mcap") if not p.name.startswith("."))
        elif i.is_file():
            found.add(i.resolve())
        else:
            raise UserError(f"{i}: no such file or directory")
    if not found:
        raise UserError(f"no .mcap files under {', '.join(map(str, inputs))}")
    return sorted(found)


def describe_file(path: Path, progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """The file's own row (no verdict yet): identity, span, counts and its metadata's fields."""
    try:
        with LogFile(path) as lf:
            meta = lf.metadata()
            counts = {c.topic: c.count for c in lf.channels}
            start, end, n = lf.start_ns, lf.end_ns, lf.message_count
    except LogError as e:
        meta, counts, start, end, n = {}, {}, 0, 0, 0
        unreadable = str(e)
    else:
        unreadable = ""
    derived = meta.get(DERIVED_METADATA)
    session = meta.get(SESSION_METADATA, {})
    emb = meta.get(EMBODIMENT_METADATA, {})
    cameras = sum(v for t, v in counts.items() if t.startswith("/camera/") and t.endswith("/image"))
    row = {
        "path": str(path), "name": path.name,
        "kind": UNREADABLE if unreadable else derived.get("kind", "derived") if derived else SESSION,
        "sha256": file_sha256(path), "size_bytes": path.stat().st_size,
        "duration_s": (end - start) / 1e9 if n else 0.0, "messages": n,
        "hand_frames": counts.get(topics.VR_LEFT_HAND, 0) + counts.get(topics.VR_RIGHT_HAND, 0),
        "camera_frames": cameras, "sim_states": counts.get(topics.SIM_STATE, 0),
        "retarget_frames": counts.get(topics.RETARGET_ARM, 0),
        "topic_counts": json.dumps(counts, sort_keys=True),
        "task": session.get("task", ""), "host": session.get("host", ""), "operator": session.get("operator", ""),
        "dialect": session.get("dialect", ""), "session_kind": session.get("kind", ""),
        "start_time": session.get("start_time", ""), "levr_version": (derived or session).get("levr_version", ""),
        "embodiment": (derived or {}).get("embodiment") or emb.get("name", ""),
        "embodiment_hash": (derived or {}).get("embodiment_hash") or emb.get("hash", ""),
        "source_sha256": (derived or {}).get("source_sha256", ""),
        "params_name": (derived or {}).get("params_name", ""), "params_hash": (derived or {}).get("params_hash", ""),
    }
    if unreadable:
        row["unreadable"] = unreadable
    if progress is not None:
        progress(1)
    return row


def judge_session(files: list[Path], progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """The report's verdict of a session read with its derived files, and why (the checks not ok)."""
    from levr_log.viz.data import load_session
    from levr_log.viz.metrics import session_metrics

    try:
        d = load_session(files)
        m = session_metrics(d)
    except UserError as e:  # a damaged chunk, or a session levr cannot judge: said, not fatal
        if progress is not None:
            progress(1)
        return {"verdict": "discard", "reasons": [f"unreadable: {e}"], "outcome": "", "embodiment": "", "embodiment_hash": ""}
    reasons = [f"{c.name}: {c.value} ({c.rule})" for c in m.checks if c.status in ("warn", "bad")]
    if progress is not None:
        progress(1)
    # The robot as levr reads it (a session from before embodiments were recorded is the default one).
    return {"verdict": m.verdict, "reasons": reasons, "outcome": m.outcome[0] if m.outcome else "",
            "embodiment": d.robot.name, "embodiment_hash": d.robot.hash}


def _describe_task(path: Path, progress) -> dict[str, Any]:
    return describe_file(path, progress)


def _judge_task(files: list[Path], progress) -> dict[str, Any]:
    return judge_session(files, progress)


def build_catalog(inputs: Sequence[str | os.PathLike[str]], out: Path, engine, progress=None) -> list[dict[str, Any]]:
    """Describe every file, judge every session, join sessions with their derived files, write `out`."""
    from levr_log.batch import Task

    if out.suffix.lower() != ".parquet":
        raise UserError(f"{out}: the catalog is a Parquet file; name it *.parquet")
    paths = find_mcaps(inputs)
    rows = engine.map([Task(_describe_task, p, str(p)) for p in paths], progress)
    sessions = [r for r in rows if r["kind"] == SESSION]
    derived_of: dict[str, list[dict[str, Any]]] = {r["sha256"]: [] for r in sessions}
    for r in rows:
        if r["kind"] != SESSION and r["source_sha256"] in derived_of:
            derived_of[r["source_sha256"]].append(r)
    verdicts = engine.map([Task(_judge_task, [Path(s["path"])] + [Path(d["path"]) for d in derived_of[s["sha256"]]],
                                s["path"]) for s in sessions], progress)
    for r in rows:
        why = r.pop("unreadable", "")
        r.update(verdict="discard" if why else "", reasons=[f"unreadable: {why}"] if why else [], outcome="", derived=[])
    for s, v in zip(sessions, verdicts, strict=True):
        s.update(v)
        s["derived"] = [{"kind": d["kind"], "path": d["path"], "params_hash": d["params_hash"]}
                        for d in derived_of[s["sha256"]]]
    for s in sessions:  # a session's own fields on its derived files' rows, so one WHERE selects both
        for d in derived_of[s["sha256"]]:
            for k in ("task", "host", "operator", "dialect", "verdict", "embodiment", "embodiment_hash"):
                d[k] = d[k] or s[k]
    _write(rows, out)
    return rows


def _write(rows: list[dict[str, Any]], out: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    derived = pa.list_(pa.struct([("kind", pa.string()), ("path", pa.string()), ("params_hash", pa.string())]))
    types = {"size_bytes": pa.int64(), "duration_s": pa.float64(), "messages": pa.int64(), "hand_frames": pa.int64(),
             "camera_frames": pa.int64(), "sim_states": pa.int64(), "retarget_frames": pa.int64(),
             "reasons": pa.list_(pa.string()), "derived": derived}
    names = list(rows[0])
    schema = pa.schema([(k, types.get(k, pa.string())) for k in names])
    table = pa.Table.from_pylist(sorted(rows, key=lambda r: r["path"]), schema=schema)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")
    try:
        pq.write_table(table, tmp)
        publish(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
