"""B4 — export: MCAP sessions → LeRobot v3.0 dataset, frames/s, 3 cameras.

Workload (BENCHMARKS.md's reference, split in two sessions so two workers have something to
share): 2 sessions × 30 s, 2 hands at 70 Hz, 3 noisy 320×240 PNG cameras at 30 fps, arm state
1 kHz, hand state 100 Hz, retargeting outputs — 1800 dataset frames in all.

- levr: `levr.export.export` (what `levr export` runs) in a child process, with 1 and with 2
  workers: alignment, LeRobot's writer with streaming h264, merge, provenance, and the full
  validation (every video decoded and counted, the dataset reloaded).
- baseline: LeRobot's writer fed frame by frame with its default settings, on the same frames —
  the same sessions read and the same ticks chosen, each frame's PNG decoded and handed to
  `LeRobotDataset.create(…)` defaults (PNG per frame, AV1 encode at `save_episode`), `finalize`.

Every run is a fresh child process (so imports count for both) whose wall and CPU time (its own
and its children's, from the kernel's rusage) are measured here. Runs alternate baseline, levr ×1,
levr ×2 with the order rotated each round; the ratios printed last are medians over rounds of
baseline wall ÷ levr wall. One JSON line per result on stdout.

`--codecs` also measures the encoder choices (h264 presets/GOP, LeRobot's AV1 default) for
levr: throughput, size, PSNR against the lossless frames and random-access decode time.

    python benchmarks/b4_export.py            # 2 × 30 s, 3 rounds
    python benchmarks/b4_export.py --quick    # 2 × 2 s, 1 round (CI smoke: start-up dominates its ratio)
    python benchmarks/b4_export.py --codecs   # + the encoder study
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CAMERAS = ("overhead", "third_person", "wrist")
REPO = "bench/b4"


def build_sessions(n: int, seconds: float) -> list[Path]:
    """The workload's sessions, built once and cached (building is deterministic)."""
    from tests.fixtures.sessions import build_session

    cache = Path(tempfile.gettempdir()) / "levr-b4-sessions"
    cache.mkdir(exist_ok=True)
    out = []
    for i in range(n):
        p = cache / f"s{i}-{seconds:g}s.mcap"
        if not p.exists():
            tmp = p.with_suffix(".tmp")
            build_session(tmp, cameras=CAMERAS, hands=("right", "left"), retarget=True, seconds=seconds, seed=i,
                          camera_offset_ms=(0.0, 7.0, -11.0))
            tmp.replace(p)
        out.append(p)
    return out


# -- child processes ------------------------------------------------------------------------------
def child_levr(sessions: list[Path], root: Path, workers: int, enc: dict) -> int:
    from levr_log.export import Encoding, ExportRequest, export

    r = export(ExportRequest(sessions=sessions, repo_id=REPO, root=root, workers=workers, encoding=Encoding(**enc)))
    return r.frames


def child_baseline(sessions: list[Path], root: Path) -> int:
    """LeRobot's writer, default settings, fed frame by frame (decode → add_frame)."""
    import cv2
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from levr_log.export.episodes import windows
    from levr_log.export.plan import Rules, plan_episode
    from levr_log.export.presets import preset as make_preset
    from levr_log.export.streams import load_session
    from levr_log.log import LogFile

    rules = Rules()
    ds = None
    frames = 0
    for path in sessions:
        s = load_session(path)
        preset = make_preset("levr", s.robot)
        sides = preset.tracking_sides(tuple(sorted(s.tracking)))
        if ds is None:
            feats = preset.features({c: (ci.height, ci.width) for c, ci in s.cameras.items()}, sides)
            ds = LeRobotDataset.create(repo_id=REPO, fps=rules.fps, features=feats, root=root,
                                       robot_type=preset.robot_type, use_videos=True)
        for w in windows(s.events, s.start_ns, s.end_ns):
            plan = plan_episode(s, w, rules, label="episode", tracking_sides=sides)
            cols = preset.columns(plan, sides)
            # The chosen frames, fetched in file order and decoded one by one, as a naive loop would.
            wanted = {c: set(plan.camera_log_ns[c].tolist()) for c in s.cameras}
            raw: dict[tuple[str, int], bytes] = {}
            with LogFile(path) as lf:
                for m in lf.messages([ci.topic for ci in s.cameras.values()]):
                    c = m.topic.split("/")[2]
                    if m.log_time_ns in wanted[c]:
                        raw[(c, m.log_time_ns)] = m.msg.data
            for k in range(plan.n):
                frame = {name: col[k] for name, col in cols.items()}
                for c in s.cameras:
                    png = np.frombuffer(raw[(c, int(plan.camera_log_ns[c][k]))], np.uint8)
                    frame[preset.camera_key(c)] = cv2.cvtColor(cv2.imdecode(png, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
                frame["task"] = w.task or "teleoperation"
                ds.add_frame(frame)
                frames += 1
            ds.save_episode()
    ds.finalize()
    return frames


def run_child(kind: str, sessions: list[Path], workers: int = 1, enc: dict | None = None) -> dict:
    work = Path(tempfile.mkdtemp(prefix="levr-b4-"))
    root = work / "ds"
    cmd = [sys.executable, __file__, "--child", kind, "--root", str(root), "--workers", str(workers),
           "--enc", json.dumps(enc or {}), *map(str, sessions)]
    with open(work / "out", "w+") as fo, open(work / "err", "w+") as fe:  # files, not pipes: no stall on chatter
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=fo, stderr=fe, text=True)
        _, status, usage = os.wait4(proc.pid, 0)  # rusage of the child and everything it reaped
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        fo.seek(0)
        fe.seek(0)
        out, err = fo.read(), fe.read()
    if proc.returncode != 0:
        raise SystemExit(f"{kind} run failed:\n{err[-3000:]}")
    frames = json.loads(out.strip().splitlines()[-1])["frames"]
    videos = sum(p.stat().st_size for p in root.rglob("*.mp4"))
    result = {"kind": kind, "workers": workers, "frames": frames, "wall_s": round(wall, 3),
              "cpu_s": round(usage.ru_utime + usage.ru_stime, 3), "fps": round(frames / wall, 2),
              "frames_per_cpu_s": round(frames / (usage.ru_utime + usage.ru_stime), 2), "video_MB": round(videos / 1e6, 3)}
    if enc:
        result["encoding"] = enc
    result["_root"] = str(root)
    result["_work"] = str(work)
    return result


# -- the encoder study ----------------------------------------------------------------------------
def quality(root: Path, sessions: list[Path], n: int = 24) -> dict:
    """PSNR of decoded frames against the lossless PNGs, and random-access decode time per item."""
    import cv2
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from levr_log.export.provenance import read_provenance
    from levr_log.log import LogFile

    ds = LeRobotDataset(REPO, root=root, video_backend="pyav")
    prov = read_provenance(root)
    rng = np.random.default_rng(0)
    idx = sorted(rng.choice(len(ds), size=min(n, len(ds)), replace=False).tolist())
    t0 = time.perf_counter()
    items = {i: ds[i] for i in idx}
    decode_ms = (time.perf_counter() - t0) / len(idx) * 1e3
    starts = np.cumsum([0] + [e["frames"] for e in prov["episodes"]])
    psnr = []
    for i in idx:
        ep = int(np.searchsorted(starts, i, side="right") - 1)
        e, k = prov["episodes"][ep], i - starts[ep]
        t = e["t0_ns"] + round(k * 1e9 / prov["fps"])
        with LogFile(sessions[ep]) as lf:
            topic = "/camera/wrist/image"
            best = min(lf.messages([topic], start_ns=t - 30_000_000, end_ns=t + 30_000_000),
                       key=lambda m: abs(m.publish_time_ns - t))
            ref = cv2.cvtColor(cv2.imdecode(np.frombuffer(best.msg.data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        got = (items[i]["observation.images.wrist"].numpy().transpose(1, 2, 0) * 255).round()
        mse = np.mean((got - ref.astype(np.float64)) ** 2)
        psnr.append(10 * np.log10(255**2 / mse))
    return {"psnr_db_min": round(float(min(psnr)), 2), "psnr_db_median": round(float(np.median(psnr)), 2),
            "random_item_decode_ms": round(decode_ms, 1)}


CODECS = [
    {"vcodec": "h264", "preset": "ultrafast", "gop": 2},
    {"vcodec": "h264", "preset": "ultrafast", "gop": 4},
    {"vcodec": "h264", "preset": "ultrafast", "gop": 10},
    {"vcodec": "h264", "preset": "ultrafast", "gop": 30},
    {"vcodec": "h264", "preset": "veryfast", "gop": 2},
    {"vcodec": "libsvtav1", "crf": 30, "gop": 2},  # LeRobot's default encoder, streamed
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="CI smoke: 2 × 2 s, one round")
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--seconds", type=float, default=None, help="length of each session")
    ap.add_argument("--codecs", action="store_true", help="also measure encoder choices for levr")
    ap.add_argument("--child", choices=["levr", "baseline"], help=argparse.SUPPRESS)
    ap.add_argument("--root", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--workers", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--enc", default="{}", help=argparse.SUPPRESS)
    ap.add_argument("sessions", nargs="*", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        frames = child_levr(a.sessions, a.root, a.workers, json.loads(a.enc)) if a.child == "levr" \
            else child_baseline(a.sessions, a.root)
        print(json.dumps({"frames": frames}))
        return

    seconds = a.seconds or (2.0 if a.quick else 30.0)
    rounds = a.rounds or (1 if a.quick else 3)
    t = time.perf_counter()
    sessions = build_sessions(2, seconds)
    print(f"# workload: 2 sessions × {seconds:g} s (built/cached in {time.perf_counter() - t:.1f} s)", file=sys.stderr)
    kinds = [("baseline", 1), ("levr", 1), ("levr", 2)]
    results: dict[tuple[str, int], list[dict]] = {k: [] for k in kinds}
    for r in range(rounds):
        order = kinds[r % 3:] + kinds[: r % 3]
        for kind, workers in order:
            res = run_child(kind, sessions, workers)
            shutil.rmtree(res.pop("_work"), ignore_errors=True)
            res.pop("_root")
            res["round"] = r
            results[(kind, workers)].append(res)
            print(json.dumps({"bench": "b4_export", **res}), flush=True)
    if a.codecs:
        for enc in CODECS:
            res = run_child("levr", sessions, 1, enc)
            res.update(quality(Path(res.pop("_root")), sessions))
            shutil.rmtree(res.pop("_work"), ignore_errors=True)
            print(json.dumps({"bench": "b4_export_codec", **res}), flush=True)

    base = results[("baseline", 1)]
    summary = {}
    for workers in (1, 2):
        lv = results[("levr", workers)]
        ratio = statistics.median(b["wall_s"] / x["wall_s"] for b, x in zip(base, lv, strict=True))
        cpu_ratio = statistics.median(b["cpu_s"] / x["cpu_s"] for b, x in zip(base, lv, strict=True))
        summary[workers] = (ratio, cpu_ratio, statistics.median(x["fps"] for x in lv))
        print(json.dumps({"bench": "b4_export", "ratio": f"levr_{workers}w/baseline", "wall_ratio": round(ratio, 2),
                          "cpu_ratio": round(cpu_ratio, 2), "levr_fps": summary[workers][2],
                          "baseline_fps": statistics.median(b["fps"] for b in base)}), flush=True)
    b_fps = statistics.median(b["fps"] for b in base)
    r1, r2 = summary[1], summary[2]
    print(f"B4 export: baseline {b_fps:.1f} frames/s; levr 1 worker {r1[2]:.1f} frames/s ({r1[0]:.2f}× wall, "
          f"{r1[1]:.2f}× CPU); levr 2 workers {r2[2]:.1f} frames/s — ratio {r2[0]:.2f}× (target ≥ 4×)")


if __name__ == "__main__":
    main()
