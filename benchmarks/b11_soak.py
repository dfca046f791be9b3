"""B11 — long runs: a capture at the B1 workload and a `serve-robot` under a 70 Hz teleop-like client,
each for `--minutes` (default 30), sampling the process's RSS and CPU every 10 s.

- capture: B1's levr child (`Capture` with three 320×240 noisy cameras at 30 fps, both hands at
  70 Hz from the stand-in Quest over loopback TCP, a real `levr serve-robot` streaming 1 kHz state).
  Reports RSS at 1 min and at the end (growth, MB per hour), CPU share, queue and source drops,
  and Quest lines sent vs. written.
- serve-robot: sim, 1 kHz in real time, logging; a client sends SET_POSITION (a slow sine) and
  GET_STATE at 70 Hz. Reports tick-interval p50/p99/max and missed ticks (host stamps of every
  tick from a SIM subscription), overruns, watchdog trips, RSS growth.

    python benchmarks/b11_soak.py                  # 30 + 30 minutes
    python benchmarks/b11_soak.py --minutes 5
    python benchmarks/b11_soak.py --quick          # 0.1 minute each (make soak's smoke)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks._common import emitter  # noqa: E402

emit = emitter("b11_soak")
SAMPLE_S = 10.0
HZ = os.sysconf("SC_CLK_TCK")


def proc_sample(pid: int) -> tuple[float, float]:
    """(RSS MB, CPU seconds so far) of one process, from /proc."""
    with open(f"/proc/{pid}/status") as f:
        rss_kb = next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return rss_kb / 1024, (int(fields[11]) + int(fields[12])) / HZ


class Sampler:
    def __init__(self, pid: int) -> None:
        self.pid, self.rows = pid, []
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while True:
            try:
                rss, cpu = proc_sample(self.pid)
            except (OSError, StopIteration):
                return
            self.rows.append((time.monotonic() - self.t0, rss, cpu))
            if self._stop.wait(SAMPLE_S):
                return

    def stop(self) -> dict:
        self._stop.set()
        self._t.join()
        r = np.array(self.rows)
        if len(r) < 2:
            return {"samples": len(r)}
        warm = r[np.searchsorted(r[:, 0], min(60.0, r[-1, 0] / 2))]  # after imports and buffers settle
        hours = max((r[-1, 0] - warm[0]) / 3600, 1e-9)
        return {"samples": len(r), "rss_start_mb": round(float(r[0, 1]), 1), "rss_warm_mb": round(float(warm[1]), 1),
                "rss_end_mb": round(float(r[-1, 1]), 1), "rss_max_mb": round(float(r[:, 1].max()), 1),
                "rss_growth_mb_per_h": round(float(r[-1, 1] - warm[1]) / hours, 1),
                "cpu_share": round(float(r[-1, 2] - r[0, 2]) / max(float(r[-1, 0] - r[0, 0]), 1e-9), 3)}


def soak_capture(minutes: float, tmp: Path) -> dict:
    from benchmarks.b1_capture import start_robot_server
    from levr_log.capture.sim_quest.motion import orange_cube
    from levr_log.capture.sim_quest.stream import SimQuestConfig, stream_motion

    seconds = minutes * 60
    robot, addr = start_robot_server()
    out = tmp / "soak_capture.mcap"
    try:
        p = subprocess.Popen([sys.executable, str(ROOT / "benchmarks" / "b1_capture.py"), "--child", "levr",
                              "--codec", "raw", "--seconds", str(seconds), "--robot", addr, "--out", str(out)],
                             stdout=subprocess.PIPE, text=True)
        line = p.stdout.readline()
        if not line.startswith("ready"):
            p.kill()
            raise RuntimeError(f"the capture did not start: {line!r}")
        sampler = Sampler(p.pid)
        sent = stream_motion(SimQuestConfig(port=int(line.split()[1]), rate_hz=70.0), orange_cube(), seconds)
        result = json.loads(p.stdout.readline())
        mem = sampler.stop()
        p.wait()
    finally:
        robot.send_signal(signal.SIGTERM)
        robot.wait(timeout=60)
    size = out.stat().st_size if out.exists() else 0
    out.unlink(missing_ok=True)
    return {"target": "capture (B1 workload)", "minutes": minutes, **mem,
            "recorded_s": round(result["recorded_s"], 1), "bytes_per_min": round(size / (result["recorded_s"] / 60)),
            "queue_drops": result["queue_drops"], "camera_source_drops": result["camera_source_drops"],
            "robot_missed_samples": result["robot_missed"], "quest_lines_sent": sent.lines,
            "quest_lines_written": result["written"].get("/vr/raw", 0),
            "frames_written": {k: v for k, v in result["written"].items() if k.startswith("/camera")}}


def soak_robot(minutes: float, tmp: Path) -> dict:
    from levr_log.robot import RobotClient
    from tests.capture.helpers import Proc
    from tests.fixtures.hostile import TickWatch, log_figures
    from tests.fixtures.net import free_port

    port = free_port()
    log = tmp / "soak_robot.mcap"
    proc = Proc("serve-robot", "--port", str(port), "--log", str(log))
    proc.wait_for("levr serve-robot: backend")
    sampler = Sampler(proc.p.pid)
    watch = TickWatch(port)
    late = 0
    rtt_ms: list[float] = []
    with RobotClient(port=port) as c:
        home = c.get_state().q
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < minutes * 60:
            due = t0 + k / 70.0
            now = time.monotonic()
            if now < due:
                time.sleep(due - now)
            elif now - due > 0.5:
                late += 1  # this client itself was silent long enough to trip the watchdog
            a = time.monotonic()
            target = home + 0.2 * np.sin(2 * np.pi * 0.1 * (a - t0)) * np.array([1, 0.5, 0, -0.5, 0, 0.5, 0])
            c.set_arm(target)
            c.get_state()
            rtt_ms.append((time.monotonic() - a) * 1e3)
            k += 1
    watch.close()
    ticks = watch.figures()
    mem = sampler.stop()
    proc.p.send_signal(signal.SIGTERM)
    rc, out, err = proc.finish(timeout=300)
    m = re.search(r"(\d+) overruns", out)
    fig = log_figures(log)
    size = log.stat().st_size
    log.unlink(missing_ok=True)
    return {"target": "serve-robot (70 Hz client)", "minutes": minutes, **mem, **ticks,
            "overruns": int(m.group(1)) if m else None, "watchdog_trips": fig["watchdog_holds"],
            "client_late_over_0.5s": late, "updates": k, "set_and_get_p99_ms": round(float(np.percentile(rtt_ms, 99)), 2),
            "log_bytes_per_min": round(size / minutes), "exit_code": rc, "stderr": err.strip()[-300:] or None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="length of each soak (default 30)")
    ap.add_argument("--quick", action="store_true", help="0.1 minute each")
    ap.add_argument("--only", choices=["capture", "robot"], default=None)
    a = ap.parse_args()
    minutes = 0.1 if a.quick else a.minutes
    with tempfile.TemporaryDirectory(prefix="levr-b11-") as d:
        if a.only in (None, "capture"):
            emit(**soak_capture(minutes, Path(d)))
        if a.only in (None, "robot"):
            emit(**soak_robot(minutes, Path(d)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
