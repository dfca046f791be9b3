"""B1 — capture: recorder CPU per recorded second, bytes per minute, drops.

The reference workload (BENCHMARKS.md): 2 hands at 70 Hz, 3 cameras 320×240 at 30 fps with
sensor-like noise, arm state at 1 kHz and hand state at 100 Hz, for 60 s.

- levr: `levr capture`'s composition (`Capture`) in a child process, fed in real time: the
  stand-in Quest streams both hands over loopback TCP from this process, a real
  `levr serve-robot` (sim, 1 kHz) streams state, and three camera "devices" hand over
  pre-generated noisy frames at 30 fps. The child's CPU (all threads) over the recording is
  the recorder's cost. Once per codec (RawImage + zstd, tuned PNG).
- baseline: LeRobot's default recording writer on the same frames in a child process —
  `LeRobotDataset.create` (defaults) + `add_frame` per 30 Hz frame + `save_episode` (PNG per
  frame, AV1 encode at save, lossy) — CPU of the process and its encoder processes.

Runs alternate (levr, baseline) per pair; the ratio printed last is the median over pairs of
baseline CPU per recorded second ÷ levr's. One JSON line per result on stdout.

    python benchmarks/b1_capture.py            # 60 s workload, 3 pairs
    python benchmarks/b1_capture.py --quick    # 3 s workload, 1 pair (CI smoke)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CAMERAS = ("overhead", "third_person", "wrist")
FPS = 30
H, W = 240, 320
POOL = 30  # distinct frames per camera, cycled
DRIVER_BUFFERS = 4  # frames a camera driver queues for a late reader (V4L2's usual count)


def noisy_frames(name: str, n: int = POOL, sigma: float = 3.0) -> list[np.ndarray]:
    """Frames with a moving square, a gradient and Gaussian sensor noise (σ = 3 grey levels)."""
    from tests.fixtures.sessions import noisy_frame

    return [noisy_frame(name, k, H, W, sigma, step=7) for k in range(n)]


def cpu_s() -> float:
    """CPU of this process (all threads) and of its finished children."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


# -- levr child -------------------------------------------------------------------------------------
def child_levr(args: argparse.Namespace) -> None:
    from levr_log.capture.cameras.camera import CameraConfig, CameraSource, Frame
    from levr_log.capture.quest import QuestServerConfig
    from levr_log.capture.session import CaptureConfig, run_capture

    class NoiseCamera(CameraSource):
        """A camera device that delivers pre-captured noisy frames at 30 fps. Like a V4L2
        driver it holds the last 4 frames, so a reader that is briefly late loses nothing."""

        def __init__(self, name: str) -> None:
            self.names = (name,)
            self.pool = noisy_frames(name)
            self._dropped = 0

        def dropped(self) -> dict[str, int]:
            return {self.names[0]: self._dropped}

        def frames(self, stop):
            period = 1e9 / FPS
            t0 = time.monotonic_ns()
            k = 0
            while not stop.is_set():
                due = t0 + k * period
                now = time.monotonic_ns()
                if now < due:
                    stop.wait((due - now) / 1e9)
                    continue
                overwritten = max(0, int((now - due) // period) - (DRIVER_BUFFERS - 1))
                self._dropped += overwritten
                k += overwritten
                yield Frame(self.names[0], self.pool[k % POOL], int(t0 + k * period), k)
                k += 1

    @CameraConfig.register("noise")
    @dataclass(kw_only=True)
    class NoiseCameraConfig(CameraConfig):
        def make_source(self, name: str) -> CameraSource:
            return NoiseCamera(name)

    cfg = CaptureConfig(out=Path(args.out), cameras=[(c, NoiseCameraConfig()) for c in CAMERAS], robot=args.robot,
                        duration_s=args.seconds + 1.0, quest=QuestServerConfig(tcp_port=0, udp_port=None),
                        image_codec=args.codec)
    marks = {}

    def ready(cap) -> None:
        marks["cpu0"], marks["wall0"] = cpu_s(), time.monotonic()
        print(f"ready {cap.quest.tcp_address[1]}", flush=True)

    summary = run_capture(cfg, on_ready=ready)
    cpu, wall = cpu_s() - marks["cpu0"], time.monotonic() - marks["wall0"]
    c = summary.counters
    source_drops = sum(v for k, v in c.items() if k.startswith("camera/") and k.endswith("/dropped"))
    print(json.dumps({
        "cpu_s": cpu, "wall_s": wall, "recorded_s": wall, "bytes": summary.recorder.size_bytes,
        "queue_drops": summary.recorder.total_dropped, "camera_source_drops": source_drops,
        "robot_missed": c.get("robot/missed_samples", 0), "written": summary.recorder.written,
    }), flush=True)


def run_levr(codec: str, seconds: float, robot: str, workdir: Path) -> dict:
    from levr_log.capture.sim_quest.motion import orange_cube
    from levr_log.capture.sim_quest.stream import SimQuestConfig, stream_motion

    out = workdir / f"levr-{codec}-{time.monotonic_ns()}.mcap"
    p = subprocess.Popen([sys.executable, __file__, "--child", "levr", "--codec", codec, "--seconds", str(seconds),
                          "--robot", robot, "--out", str(out)], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    line = p.stdout.readline()
    if not line.startswith("ready"):
        p.kill()
        raise RuntimeError(f"levr child did not start: {line!r}")
    port = int(line.split()[1])
    sent = stream_motion(SimQuestConfig(port=port, rate_hz=70.0), orange_cube(), seconds)
    result = json.loads(p.stdout.readline())
    p.wait()
    result["quest_lines_sent"] = sent.lines
    result["quest_lines_written"] = result["written"].get("/vr/raw", 0)
    out.unlink(missing_ok=True)
    return result


# -- LeRobot child ----------------------------------------------------------------------------------
def child_lerobot(args: argparse.Namespace) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    pools = {c: noisy_frames(c) for c in CAMERAS}
    n = int(args.seconds * FPS)
    features = {f"observation.images.{c}": {"dtype": "video", "shape": (H, W, 3), "names": ["height", "width", "channels"]}
                for c in CAMERAS}
    features["observation.state"] = {"dtype": "float32", "shape": (54,), "names": None}
    features["action"] = {"dtype": "float32", "shape": (19,), "names": None}
    rng = np.random.default_rng(0)
    states = rng.normal(size=(n, 54)).astype(np.float32)
    actions = rng.normal(size=(n, 19)).astype(np.float32)
    root = Path(args.out)
    cpu0, wall0 = cpu_s(), time.monotonic()
    ds = LeRobotDataset.create(repo_id="bench/b1", fps=FPS, features=features, root=root, robot_type="franka_fer_xhand")
    for k in range(n):
        frame = {f"observation.images.{c}": pools[c][k % POOL] for c in CAMERAS}
        frame.update({"observation.state": states[k], "action": actions[k], "task": "pick the orange cube"})
        ds.add_frame(frame)
    ds.save_episode()
    ds.finalize()
    cpu, wall = cpu_s() - cpu0, time.monotonic() - wall0
    size = sum(f.stat().st_size for f in root.rglob("*") if f.is_file())
    print(json.dumps({"cpu_s": cpu, "wall_s": wall, "recorded_s": args.seconds, "bytes": size, "frames": n,
                      "queue_drops": 0, "camera_source_drops": 0}), flush=True)


def run_lerobot(seconds: float, workdir: Path) -> dict:
    root = workdir / f"lerobot-{time.monotonic_ns()}"
    r = subprocess.run([sys.executable, __file__, "--child", "lerobot", "--seconds", str(seconds), "--out", str(root)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"LeRobot child failed: {r.stderr[-2000:]}")
    shutil.rmtree(root, ignore_errors=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


# -- parent -----------------------------------------------------------------------------------------
def start_robot_server() -> tuple[subprocess.Popen, str]:
    from tests.fixtures.net import free_port

    port = free_port()
    p = subprocess.Popen([sys.executable, "-m", "levr_log.cli", "serve-robot", "--port", str(port)],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert p.stdout is not None
    ready = threading.Event()

    def watch() -> None:
        for line in p.stdout:
            if "backend sim on" in line:
                ready.set()

    threading.Thread(target=watch, daemon=True).start()
    if not ready.wait(120):
        p.kill()
        raise RuntimeError("levr serve-robot did not start")
    return p, f"127.0.0.1:{port}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 s workload, 1 pair (CI smoke)")
    ap.add_argument("--seconds", type=float, default=None, help="recorded seconds per run (default 60)")
    ap.add_argument("--pairs", type=int, default=None, help="alternating (levr, baseline) pairs (default 3)")
    ap.add_argument("--codecs", default="raw,png", help="levr image codecs to run; the first is the ratio's")
    ap.add_argument("--child", choices=["levr", "lerobot"], help=argparse.SUPPRESS)
    ap.add_argument("--codec", default="raw", help=argparse.SUPPRESS)
    ap.add_argument("--robot", default="", help=argparse.SUPPRESS)
    ap.add_argument("--out", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        args.seconds = args.seconds or 60.0
        (child_levr if args.child == "levr" else child_lerobot)(args)
        return
    seconds = args.seconds or (3.0 if args.quick else 60.0)
    pairs = args.pairs or (1 if args.quick else 3)
    codecs = [c.strip() for c in args.codecs.split(",") if c.strip()]
    server, robot = start_robot_server()
    ratios: list[float] = []
    rows: list[dict] = []
    try:
        with tempfile.TemporaryDirectory(prefix="b1-") as tmp:
            for pair in range(pairs):
                levr_cpu = None
                for codec in codecs:
                    r = run_levr(codec, seconds, robot, Path(tmp))
                    rows.append(_emit("levr-" + codec, pair, r))
                    if levr_cpu is None:
                        levr_cpu = rows[-1]["cpu_cores"]
                base = _emit("lerobot-default", pair, run_lerobot(seconds, Path(tmp)))
                rows.append(base)
                ratios.append(base["cpu_cores"] / levr_cpu)
    finally:
        server.terminate()
        server.wait(timeout=10)
    ratio = statistics.median(ratios)
    print(json.dumps({"bench": "b1_capture", "result": "ratio", "metric": "baseline CPU per recorded s / levr's",
                      "levr_codec": codecs[0], "pairs": pairs, "seconds": seconds, "ratio": round(ratio, 2),
                      "ratios": [round(x, 2) for x in ratios]}), flush=True)
    for row in rows:
        print(f"# {row['impl']:16s} pair {row['pair']}: {row['cpu_cores']:.3f} cores (CPU {row['cpu_s']:.1f} s, "
              f"wall {row['wall_s']:.1f} s), {row['mb_per_min']:.0f} MB/min, drops {row['drops']}", file=sys.stderr)
    print(f"B1 capture: LeRobot default writer / levr ({codecs[0]}) CPU per recorded second = {ratio:.1f}x "
          f"(median of {pairs} pair{'s' if pairs > 1 else ''}, {seconds:g} s workload)")


def _emit(impl: str, pair: int, r: dict) -> dict:
    row = {
        "bench": "b1_capture", "impl": impl, "pair": pair, "seconds": r["recorded_s"],
        "cpu_s": round(r["cpu_s"], 3), "wall_s": round(r["wall_s"], 3),
        "cpu_cores": round(r["cpu_s"] / r["recorded_s"], 4),
        "bytes": r["bytes"], "mb_per_min": round(r["bytes"] / 1e6 / r["recorded_s"] * 60, 1),
        "drops": r["queue_drops"], "camera_source_drops": r["camera_source_drops"],
        "lossless": impl.startswith("levr"),
    }
    for k in ("quest_lines_sent", "quest_lines_written", "robot_missed", "frames"):
        if k in r:
            row[k] = r[k]
    print(json.dumps(row), flush=True)
    return row


if __name__ == "__main__":
    main()
