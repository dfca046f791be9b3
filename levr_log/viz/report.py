"""`levr report`: sessions → one self-contained HTML page a lab reads to keep or discard them."""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levr_log import ui
from levr_log.errors import UserError
from levr_log.log import LoggedMessage, SessionReader
from levr_log.log.metadata import DERIVED_METADATA, SESSION_METADATA, file_sha256
from levr_log.viz import html, plots
from levr_log.viz.data import load_session
from levr_log.viz.images import decode_rgb
from levr_log.viz.metrics import session_metrics

THUMBNAILS_PER_CAMERA = 8
_SHOWN_METADATA = ("task", "start_time", "kind", "dialect", "pinky_shifted", "host", "levr_version")


@dataclass
class ReportSummary:
    out: Path
    sessions: list[tuple[str, str, float, list[str]]]  # (file, verdict, duration s, figure keys)


def report(paths: Iterable[str | os.PathLike[str]], out: Path, engine=None) -> ReportSummary:
    """One section per session; derived files among `paths` (e.g. `levr render`'s cameras) join the
    session they were made from (by its content hash). Sections are computed on `engine`
    (levr_log/batch; default: in this process), one task per session."""
    from levr_log.batch import Task
    from levr_log.batch import engine as local

    paths = [Path(p) for p in paths]
    if not paths:
        raise UserError("give at least one session file")
    if out.suffix.lower() not in (".html", ".htm"):
        raise UserError(f"{out}: the report is an HTML file; name it *.html")
    groups = _group(paths)  # validates every input before the slow part
    tasks = [Task(_section_task, (files, f"s{i}-{re.sub(r'[^A-Za-z0-9_-]', '_', files[0].stem)}"), str(files[0]))
             for i, files in enumerate(groups)]
    with ui.progress() as bar, (contextlib.nullcontext(engine) if engine else local()) as eng:
        task = bar.add_task("reporting", total=len(groups))
        sections = eng.map(tasks, lambda n: bar.advance(task, n))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(html.page(sections), encoding="utf-8")
    return ReportSummary(out, [(s.title, s.metrics.verdict, s.metrics.duration_s, list(s.figures)) for s in sections])


def _group(paths: list[Path]) -> list[list[Path]]:
    """[session, its derived files...] per session, in the order the sessions were given."""
    sessions: list[list[Path]] = []
    derived: list[tuple[Path, str]] = []
    for p in paths:
        with SessionReader([p]) as r:
            record = r.files[0].metadata().get(DERIVED_METADATA)
        if record is None:
            sessions.append([p])
        else:
            derived.append((p, record.get("source_sha256", "")))
    if not sessions:
        raise UserError("give at least one session file (the others are derived files of a session)")
    if derived:
        by_hash = {file_sha256(g[0]): g for g in sessions}
        for p, h in derived:
            if h not in by_hash:
                raise UserError(f"{p} was derived from a session that is not among the inputs")
            by_hash[h].append(p)
    return sessions


def _section_task(job: tuple[list[Path], str], progress) -> html.SessionSection:
    files, anchor = job
    with SessionReader(files) as r:
        counts = {c.topic: c.count for f in r.files for c in f.channels}
    return _section(files, counts, anchor)


def _section(files: list[Path], counts: dict[str, int], anchor: str) -> html.SessionSection:
    wanted = {t: set(np.linspace(0, n - 1, min(n, THUMBNAILS_PER_CAMERA)).round().astype(int).tolist())
              for t, n in counts.items() if t.endswith("/image") and n}
    seen: dict[str, int] = {}
    frames: dict[str, list[np.ndarray]] = {}

    def keep(camera: str, m: LoggedMessage) -> None:
        k = seen.get(m.topic, 0)
        seen[m.topic] = k + 1
        if k in wanted.get(m.topic, ()):
            rgb = decode_rgb(m.schema_name, m.msg)
            if rgb is not None:
                frames.setdefault(camera, []).append(rgb)

    path = files[0]
    d = load_session(files, on_image=keep)
    m = session_metrics(d)
    meta = d.metadata.get(SESSION_METADATA, {})
    return html.SessionSection(
        title=path.name, anchor=anchor,
        metadata={k: meta.get(k, "") for k in _SHOWN_METADATA},
        metrics=m, figures=plots.render(d, m),
        thumbnails={cam: plots.thumbnail_strip(f) for cam, f in sorted(frames.items())},
        events=[((e.t_ns - d.start_ns) / 1e9, e.kind, e.text or e.source) for e in d.events],
    )
