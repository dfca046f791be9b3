"""`levr info`: what is in a log file — duration, topics, counts, rates, gaps, metadata."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

import numpy as np

from levr_log.log.reader import Damage, LogError, LogFile


@dataclass
class TopicInfo:
    topic: str
    schema: str
    count: int
    rate_hz: float
    first_s: float  # relative to the file's first message
    last_s: float
    median_interval_ms: float
    max_gap_s: float
    # Intervals longer than max(0.25 s, 5 × median): dropouts worth a look.
    gaps: int


@dataclass
class FileInfo:
    path: str
    size_bytes: int
    library: str
    start_ns: int
    end_ns: int
    duration_s: float
    message_count: int
    topics: list[TopicInfo] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[str] = field(default_factory=list)
    # What could not be read (damaged chunks, metadata or attachments): the rest is summarised above.
    damage: list[str] = field(default_factory=list)
    messages_unread: int = 0  # the summary's count minus the messages read

    @property
    def damage_sentence(self) -> str:
        """One sentence for a damaged file ('' when it is intact)."""
        if not self.damage:
            return ""
        lost = f", {self.messages_unread} of {self.message_count} messages unread" if self.messages_unread else ""
        return (f"{self.path}: {len(self.damage)} damaged part{'s' * (len(self.damage) > 1)} skipped "
                f"({self.damage[0]}{'; …' if len(self.damage) > 1 else ''}){lost}; "
                f"`levr recover {self.path} OUT.mcap` keeps every intact chunk")

    def as_dict(self) -> dict:
        return asdict(self)


def file_info(path: str | os.PathLike[str]) -> FileInfo:
    """The file's summary from every message that can be read; damaged parts are named in `damage`."""
    with LogFile(path) as lf:
        damage: list[Damage] = []
        times: dict[str, list[int]] = {}
        for m in lf.scan(damage):
            times.setdefault(m.topic, []).append(m.log_time_ns)
        schema_of = {c.topic: c.schema_name for c in lf.channels}
        start, end = lf.start_ns, lf.end_ns
        metadata, attachments = {}, []
        try:
            metadata = lf.metadata()
        except LogError as e:
            damage.append(Damage(-1, "metadata", str(e).split(": ", 1)[-1]))
        try:
            attachments = [a.name for a in lf.attachments()]
        except LogError as e:
            damage.append(Damage(-1, "attachments", str(e).split(": ", 1)[-1]))
        read = sum(len(t) for t in times.values())
        info = FileInfo(
            path=str(lf.path),
            size_bytes=lf.size,
            library=lf.header.library,
            start_ns=start,
            end_ns=end,
            duration_s=(end - start) / 1e9,
            message_count=lf.message_count,
            metadata=metadata,
            attachments=attachments,
            damage=[str(d) for d in damage],
            messages_unread=max(0, lf.message_count - read) if damage else 0,
        )
        for topic in sorted(schema_of):
            t = np.sort(np.asarray(times.get(topic, []), dtype=np.int64))
            info.topics.append(_topic_info(topic, schema_of[topic], t, start))
    return info


def _topic_info(topic: str, schema: str, t: np.ndarray, origin_ns: int) -> TopicInfo:
    n = len(t)
    if n == 0:
        return TopicInfo(topic, schema, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
    dt = np.diff(t) / 1e9
    span = (t[-1] - t[0]) / 1e9
    median = float(np.median(dt)) if len(dt) else 0.0
    threshold = max(0.25, 5 * median)
    return TopicInfo(
        topic=topic,
        schema=schema,
        count=n,
        rate_hz=(n - 1) / span if span > 0 else 0.0,
        first_s=(t[0] - origin_ns) / 1e9,
        last_s=(t[-1] - origin_ns) / 1e9,
        median_interval_ms=median * 1e3,
        max_gap_s=float(dt.max()) if len(dt) else 0.0,
        gaps=int((dt > threshold).sum()) if len(dt) else 0,
    )
