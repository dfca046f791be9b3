"""B3 — live latency: Quest line received → command on the robot socket, with recording on, at 70 Hz.

Three processes on loopback, as in the lab: `levr serve-robot` (sim, real time), `levr teleop`
(recording raw lines, hands, retarget outputs, commands, 1 kHz robot state) and the stand-in Quest
(`levr sim-quest`, both hands at 70 Hz, HTS over TCP). Latency comes from the stage timestamps
teleop logs with every command (recv → parsed → retargeted → sent, host monotonic clock), so it is
levr's processing time, not the benchmark's. Absolute (BENCHMARKS.md has no baseline for B3); the
run is repeated `--runs` times and the median of each percentile is reported. Targets: p50 ≤ 3 ms,
p99 ≤ 6 ms, no frame skipped, for every embodiment (`--embodiments`: the server runs that robot and
teleop retargets for it, numerical IK included). `--inline` retargets on the receiver's thread
instead of teleop's retargeting process, for comparison.

Prints one JSON line per run and per stage, then the result line last.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks._common import emitter  # noqa: E402
from levr_log.embodiment import builtin_names  # noqa: E402
from levr_log.log import SessionReader, topics  # noqa: E402
from tests.fixtures.net import free_port  # noqa: E402

LEVR = [sys.executable, "-m", "levr_log.cli"]


def proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


emit = emitter("b3_latency")


def one_run(d: Path, seconds: float, k: int, embodiment: str, inline: bool) -> dict:
    robot_port, quest_port = free_port(), free_port()
    session = d / f"live_{embodiment}_{k}.mcap"
    server = subprocess.Popen([*LEVR, "serve-robot", "--port", str(robot_port), "--embodiment", embodiment],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    teleop = None
    try:
        server.stdout.readline()
        teleop = subprocess.Popen([*LEVR, "teleop", "--out", str(session), "--robot", f"127.0.0.1:{robot_port}",
                                   "--tcp-port", str(quest_port), "--udp-port", "-1", "--no-key-clutch",
                                   "--duration", str(seconds + 4), *(["--inline-retarget"] if inline else [])],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        teleop.stdout.readline()
        cpu0, wall0 = proc_cpu_s(teleop.pid), time.perf_counter()
        quest = subprocess.run([*LEVR, "sim-quest", "--port", str(quest_port), "--duration", str(seconds),
                                "--rate", "70", "--json"], capture_output=True, text=True, timeout=seconds + 60)
        teleop_cpu_s, teleop_wall_s = proc_cpu_s(teleop.pid) - cpu0, time.perf_counter() - wall0
        sent = json.loads(quest.stdout)
        out, err = teleop.communicate(timeout=120)
        if teleop.returncode:
            raise SystemExit(f"teleop failed: {err}")
    finally:
        for p in (teleop, server):
            if p is not None and p.poll() is None:
                p.terminate()
                p.communicate(timeout=30)
    with SessionReader([session]) as r:
        cmds = [m.msg for m in r.messages([topics.ROBOT_ARM_COMMAND])]
        frames = sum(1 for _ in r.messages([topics.VR_RIGHT_HAND]))
        raw = sum(1 for _ in r.messages([topics.VR_RAW]))
        stats = [m.msg for m in r.messages([topics.CAPTURE_STATS])]
    drops = 0
    if stats:
        drops = sum(c.value for c in stats[-1].counters if c.name == "recorder/queue_dropped")
    lat = np.array([c.sent_mono_ns - c.recv_mono_ns for c in cmds], dtype=float) / 1e6
    stages = {
        "recv_to_parsed": np.array([c.parsed_mono_ns - c.recv_mono_ns for c in cmds], float) / 1e6,
        "parsed_to_retargeted": np.array([c.retargeted_mono_ns - c.parsed_mono_ns for c in cmds], float) / 1e6,
        "retargeted_to_sent": np.array([c.sent_mono_ns - c.retargeted_mono_ns for c in cmds], float) / 1e6,
    }
    right_sent = sent["packets"].get("right", 0)
    superseded = next((int(w) for line in out.splitlines() if "superseded" in line
                       for w, nxt in zip(line.split(), line.split()[1:], strict=False) if nxt == "superseded"), 0)
    row = {"embodiment": embodiment, "inline": inline, "run": k, "seconds": seconds, "commands": len(cmds), "right_frames_sent_by_quest": right_sent,
           "right_frames_recorded": frames, "raw_lines_recorded": raw, "raw_lines_sent": sent["lines"],
           "recorder_dropped": drops, "skipped": right_sent - len(cmds), "superseded": superseded,
           "teleop_cpu_s": teleop_cpu_s, "teleop_wall_s": teleop_wall_s,
           "teleop_cores": teleop_cpu_s / teleop_wall_s,
           "p50_ms": float(np.percentile(lat, 50)), "p99_ms": float(np.percentile(lat, 99)),
           "max_ms": float(lat.max()), "max_after_first_ms": float(lat[1:].max()) if lat.size > 1 else 0.0}
    emit(**row)
    for name, v in stages.items():
        emit(embodiment=embodiment, run=k, stage=name, p50_ms=float(np.percentile(v, 50)), p99_ms=float(np.percentile(v, 99)),
             max_ms=float(v.max()))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 s of tracking, 1 run (CI smoke)")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--runs", type=int, default=None)
    ap.add_argument("--embodiments", nargs="*", default=None, metavar="NAME",
                    help="these embodiments (none given: every built-in; default franka_xhand)")
    ap.add_argument("--inline", action="store_true", help="retarget on the receiver's thread (no retargeting process)")
    args = ap.parse_args()
    seconds = args.seconds or (8.0 if args.quick else 60.0)
    runs = args.runs or (1 if args.quick else 3)
    names = ["franka_xhand"] if args.embodiments is None else (args.embodiments or builtin_names())
    lines = []
    with tempfile.TemporaryDirectory() as d:
        for name in names:
            rows = [one_run(Path(d), seconds, k, name, args.inline) for k in range(runs)]
            med = {k: statistics.median(r[k] for r in rows) for k in ("p50_ms", "p99_ms", "max_ms", "max_after_first_ms")}
            skipped = sum(r["skipped"] for r in rows)
            emit(result="latency", embodiment=name, inline=args.inline, runs=runs, seconds=seconds,
                 skipped_total=skipped, **med, target_p50_ms=3.0, target_p99_ms=6.0)
            lines.append(f"B3 {name}{' (inline)' if args.inline else ''}: line received → command on the robot socket "
                         f"at 70 Hz with recording on: p50 {med['p50_ms']:.2f} ms (target ≤ 3), p99 {med['p99_ms']:.2f} ms "
                         f"(target ≤ 6), max {med['max_ms']:.2f} ms ({med['max_after_first_ms']:.2f} ms after the first "
                         f"frame); {skipped} frames skipped (median of {runs} runs of {seconds:g} s)")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
