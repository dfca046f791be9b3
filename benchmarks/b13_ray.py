"""B13 (the issue's B7) — scale-out: sessions per hour on one local worker vs a Ray cluster on this
machine, Ray's per-task overhead, the export merge at 10/100/300 shards, and a projection for a
corpus of 10 000 sessions.

- Workload: N stand-in sim sessions (the test fixture's builder: hand at 70 Hz, 1 kHz arm, sim state
  every tick, retarget outputs) of S seconds. Each command runs as `levr …` in a child process, so
  start-up, Ray's connection and its workers' imports count: `retarget` (default parameters),
  `render` (one 160×120 view at 15 fps) and `export` (those camera files, 15 fps).
- local: `--workers 1`; ray: `--ray HOST:PORT` on a cluster started here (a head and one worker
  node with one CPU each: 2 CPUs, this machine's cores; tests/fixtures/ray_cluster.py).
- Per-task overhead: 200 no-op tasks through levr's Ray engine (with the progress actor) vs the
  same through the local engine in-process, per task; and a job's fixed cost (one tiny task, cold).
- Merge: a one-episode dataset from this run copied to 10, 100 and 300 shards, merged by what
  export runs (`levr_log.export.run._merge`: LeRobot's aggregate_datasets), then validated.
- Projection: hours for 10 000 sessions of this length at K worker slots, from the measured
  per-session cost on one worker and a line fitted to the merge times.

One JSON line per result on stdout.
    python benchmarks/b13_ray.py            # 8 sessions × 2 s
    python benchmarks/b13_ray.py --quick    # 2 sessions × 1 s, no merge study
    python benchmarks/b13_ray.py --sessions 8 --seconds 10 --shards ""   # sessions/h only, longer sessions
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ["RAY_USAGE_STATS_ENABLED"] = "0"

from benchmarks._common import emitter  # noqa: E402

emit = emitter("b13_ray")
CAMERA = "top=overhead@160x120:15"


RSS_MB: dict[str, float] = {}  # peak RSS of the last run of each command (the kernel's rusage of the child)


def _levr(*args: str) -> float:
    t = time.perf_counter()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        p = subprocess.Popen([sys.executable, "-m", "levr_log.cli", *args], stdout=out, stderr=err,
                             env={**os.environ, "PYTHONPATH": str(ROOT)})
        _, status, usage = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t
        if p.returncode != 0:
            err.seek(0)
            raise SystemExit(f"levr {' '.join(args[:2])} failed:\n{err.read().decode()[-3000:]}")
    RSS_MB[args[0]] = usage.ru_maxrss / 1024
    return wall


def _sessions(d: Path, n: int, seconds: float) -> list[Path]:
    from tests.fixtures.sessions import SessionSpec, build_session

    d.mkdir(parents=True, exist_ok=True)
    return [build_session(d / f"ep{i:03d}.mcap", SessionSpec(seconds=seconds, sim=True, retarget=True, seed=i))
            for i in range(n)]


def _commands(sessions: list[Path], out: Path, where: list[str]) -> dict[str, float]:
    s = list(map(str, sessions))
    walls = {"retarget": _levr("retarget", *s, "--out", str(out / "rt"), *where),
             "render": _levr("render", *s, "--camera", CAMERA, "--out", str(out / "cam"), *where)}
    cams = sorted(map(str, (out / "cam").glob("*.mcap")))
    walls["export"] = _levr("export", *s, *[a for c in cams for a in ("--cameras", c)], "--fps", "15",
                            "--repo-id", "bench/b13", "--root", str(out / "ds"), *where)
    return walls


def _task_overhead(address: str, n: int = 200) -> None:
    import ray

    from levr_log.batch import Task, engine

    tasks = [Task(_noop, i, str(i)) for i in range(n)]
    with engine(workers=1) as eng:
        t = time.perf_counter()
        eng.map(tasks, lambda k: None)
        local_ms = (time.perf_counter() - t) / n * 1e3
    t = time.perf_counter()
    with engine(ray=address) as eng:
        connect_s = time.perf_counter() - t
        t = time.perf_counter()
        eng.map([Task(_noop, 0, "cold")], lambda k: None)
        cold_s = time.perf_counter() - t
        t = time.perf_counter()
        eng.map(tasks, lambda k: None)
        ray_ms = (time.perf_counter() - t) / n * 1e3
    assert not ray.is_initialized()
    emit(metric="task_overhead", tasks=n, local_ms_per_task=round(local_ms, 3), ray_ms_per_task=round(ray_ms, 2),
         ray_connect_s=round(connect_s, 2), ray_first_task_s=round(cold_s, 2))


def _noop(x: int, progress) -> int:
    progress(1)
    return x


def _shard_copies(dataset: Path, n: int, d: Path) -> list[Path]:
    """`n` copies of a one-episode dataset under a fresh `d`: the shards a merge is timed on."""
    shutil.rmtree(d, ignore_errors=True)
    shards = [d / f"{i:04d}" for i in range(n)]
    for shard in shards:
        shutil.copytree(dataset, shard)
    return shards


def _merge_times(dataset: Path, counts: list[int], work: Path) -> dict[int, float]:
    from levr_log.export.run import _merge
    from levr_log.export.validate import validate_dataset

    out = {}
    for n in counts:
        d = work / f"merge{n}"
        shards = _shard_copies(dataset, n, d)
        t = time.perf_counter()
        _merge(shards, "bench/b13m", d / "merged")
        merge_s = time.perf_counter() - t
        frames = validate_frames(d / "merged")
        t = time.perf_counter()
        validate_dataset(d / "merged", "bench/b13m", frames)
        validate_s = time.perf_counter() - t
        out[n] = merge_s
        emit(metric="merge", shards=n, merge_s=round(merge_s, 2), validate_s=round(validate_s, 2),
             merge_ms_per_shard=round(merge_s / n * 1e3, 1), bytes=sum(f.stat().st_size for f in (d / "merged").rglob("*")
                                                                          if f.is_file()))
        shutil.rmtree(d, ignore_errors=True)
    return out


def _tree_merge(dataset: Path, n: int, group: int, work: Path) -> None:
    """What a tree of merges would cost: n shards merged in groups of `group` (each group a task a
    worker could run; timed one after the other here), then the groups merged into one."""
    from levr_log.export.run import _merge

    d = work / f"tree{n}"
    shards = _shard_copies(dataset, n, d)
    groups, times = [], []
    for g in range(0, n, group):
        groups.append(d / f"g{g // group:03d}")
        t = time.perf_counter()
        _merge(shards[g:g + group], f"bench/b13g{g // group:03d}", groups[-1])
        times.append(time.perf_counter() - t)
    t = time.perf_counter()
    _merge(groups, "bench/b13t", d / "merged")
    top_s = time.perf_counter() - t
    emit(metric="tree_merge", shards=n, group=group, groups=len(groups), group_max_s=round(max(times), 2),
         group_sum_s=round(sum(times), 2), top_s=round(top_s, 2),
         parallel_s=round(max(times) + top_s, 2),  # with a worker per group
         frames=sum(validate_frames(d / "merged")))
    shutil.rmtree(d, ignore_errors=True)


def validate_frames(root: Path) -> list[int]:
    import pyarrow.parquet as pq

    eps = pq.read_table(sorted((root / "meta" / "episodes").rglob("*.parquet"))).to_pylist()
    return [int(e["length"]) for e in sorted(eps, key=lambda e: e["episode_index"])]


def _fit(times: dict[int, float]) -> tuple[float, float]:
    xs, ys = list(times), list(times.values())
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / max(sum((x - mx) ** 2 for x in xs), 1e-9)
    return my - b * mx, b  # seconds = a + b · shards


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sessions", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--shards", default="10,100,300", help="merge sizes to measure (empty: no merge, no projection)")
    ap.add_argument("--tree", type=int, default=0, help="also time a tree of merges in groups of this size at the largest shard count")
    ap.add_argument("--merge-only", action="store_true", help="only the merge measurements (one session exported)")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    n, secs = (2, 1.0) if a.quick else (a.sessions, a.seconds)
    counts = [] if a.quick else [int(x) for x in a.shards.split(",") if x]
    from tests.fixtures.ray_cluster import RayCluster

    work = Path(tempfile.mkdtemp(prefix="b13_"))
    try:
        emit(metric="machine", cores=os.cpu_count(), load_avg_1m=round(os.getloadavg()[0], 2))
        sessions = _sessions(work / "sessions", n, secs)
        if a.merge_only:
            _commands(sessions[:1], work / "local1", [])
            _merge_times(work / "local1" / "ds", counts, work)
            if a.tree:
                _tree_merge(work / "local1" / "ds", max(counts), a.tree, work)
            return
        local = _commands(sessions, work / "local", [])
        rss_n = dict(RSS_MB)
        first = _commands(sessions[:1], work / "local1", [])  # a job's fixed cost: start-up, imports, merge
        for cmd in local:  # one worker does everything in its process: its peak is a worker's memory
            emit(metric="peak_rss_mb", command=cmd, sessions_1=round(RSS_MB[cmd]), **{f"sessions_{n}": round(rss_n[cmd])})
        t = time.perf_counter()
        with RayCluster(workers=1, cpus=1) as cluster:
            start_s = time.perf_counter() - t
            os.environ.update(cluster.client_env)  # its token, for the CLIs and this driver
            ray = _commands(sessions, work / "ray", ["--ray", cluster.address])
            _task_overhead(cluster.address)
        emit(metric="cluster_start", nodes=2, cpus=2, start_s=round(start_s, 1))
        for cmd in local:
            emit(metric="sessions_per_hour", command=cmd, sessions=n, session_s=secs,
                 local_wall_s=round(local[cmd], 1), ray_wall_s=round(ray[cmd], 1),
                 local_per_hour=round(n / local[cmd] * 3600), ray_per_hour=round(n / ray[cmd] * 3600),
                 ray_speedup=round(local[cmd] / ray[cmd], 2))
        for cmd in local:
            emit(metric="per_session_cost", command=cmd, fixed_s=round(first[cmd], 2),
                 marginal_s=round((local[cmd] - first[cmd]) / (n - 1), 2))
        if counts:
            merges = _merge_times(work / "local1" / "ds", counts, work)
            if a.tree:
                _tree_merge(work / "local1" / "ds", max(counts), a.tree, work)
            a0, b1 = _fit(merges)
            # one worker slot, the three commands: what each further session costs (the fixed costs are per job)
            per_session = sum(local[c] - first[c] for c in local) / (n - 1)
            for slots in (2, 16, 64, 256):
                compute_h = 10_000 * per_session / slots / 3600
                merge_h = (a0 + b1 * 10_000) / 3600
                emit(metric="projection_10k", worker_slots=slots, per_session_s=round(per_session, 2),
                     compute_h=round(compute_h, 2), serial_merge_h=round(merge_h, 2),
                     merge_share=round(merge_h / (compute_h + merge_h), 2))
            emit(metric="merge_fit", fixed_s=round(a0, 2), s_per_shard=round(b1, 4))
        emit(metric="machine_after", load_avg_1m=round(os.getloadavg()[0], 2))
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
