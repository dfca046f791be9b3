"""B10 — hostile input at volume: seeded mutation of both Quest dialects at a real `Capture` (TCP and
UDP on loopback, recording to MCAP), and of robot-protocol requests plus random bytes at a real
`levr serve-robot` (sim, 1 kHz in real time, logging), with 32 clients at once.

Per target it prints one JSON line: lines sent, the count by reason (capture's counters beside the
parser's verdict on the same bytes; the server's ERROR replies), crashes (a dead receiver thread,
a traceback on stderr, a reply missing), motion from refused lines (the arm's largest excursion in
the log; the campaign never sends a valid target), and the control loop's rate under attack (ticks
per second, missed ticks, tick-interval p99, overruns) beside a same-run baseline: the same server
with nobody talking to it.

    python benchmarks/b10_fuzz.py              # 100 000 Quest lines per dialect, 100 000 robot lines
    python benchmarks/b10_fuzz.py --quick      # 5 000 of each (CI smoke)
    python benchmarks/b10_fuzz.py --lines N --seed S
    python benchmarks/b10_fuzz.py --targets robot   # the robot server only (its loop rate on a quiet machine)
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks._common import emitter  # noqa: E402
from levr_log.capture.quest.protocol import HTS, LEGACY  # noqa: E402
from tests.capture.helpers import Proc  # noqa: E402
from tests.fixtures.hostile import (  # noqa: E402
    RobotCampaign,
    TickWatch,
    fire_robot,
    log_figures,
    quest_campaign,
    robot_lines,
    robot_oracle,
)
from tests.fixtures.net import free_port  # noqa: E402

emit = emitter("b10_fuzz")


def quest(n: int, seed: int, tmp: Path) -> bool:
    ok = True
    for dialect in (HTS, LEGACY):
        t0 = time.monotonic()
        r = quest_campaign(tmp / f"quest_{dialect}.mcap", n, seed, dialect)
        survived = (not r["crashed"] and r["receiver_alive"] and r["server_errors"] == 0
                    and r["counted"] == r["expected"] and not r["recorder_error"])
        ok &= survived
        emit(target="capture", dialect=dialect, sent=r["sent"], counted_by_reason=r["counted"],
             parser_verdict=r["expected"], counts_match=r["counted"] == r["expected"], stored=r["stored"],
             recorder_dropped=r["recorder_dropped"], crashed=r["crashed"] or None,
             receiver_alive=r["receiver_alive"], survived=survived, seconds=round(time.monotonic() - t0, 1))
    return ok


def _serve(log: Path) -> tuple[Proc, int]:
    port = free_port()
    proc = Proc("serve-robot", "--port", str(port), "--log", str(log))
    proc.wait_for("levr serve-robot: backend")
    return proc, port


def _finish(proc: Proc) -> tuple[int, str, int]:
    proc.p.send_signal(signal.SIGTERM)
    try:
        rc, out, err = proc.finish(timeout=120)
    except BaseException:
        proc.kill()
        raise
    m = re.search(r"(\d+) overruns", out)
    return rc, err, int(m.group(1)) if m else -1


def robot(n: int, seed: int, tmp: Path, baseline_s: float) -> bool:
    # Baseline: the same server, idle, for as long as the attack will roughly take.
    proc, port = _serve(tmp / "idle.mcap")
    watch = TickWatch(port)
    time.sleep(baseline_s)
    watch.close()
    idle = watch.figures()
    rc, err, overruns = _finish(proc)
    emit(target="serve-robot", phase="baseline (idle)", overruns=overruns, **idle)

    proc, port = _serve(tmp / "fuzz.mcap")
    watch = TickWatch(port)
    t0 = time.monotonic()
    errors: list[str] = []
    campaign = RobotCampaign()
    try:
        oracle, q_arm, q_hand = robot_oracle(port)
        lines = list(robot_lines(seed, n, oracle, q_arm, q_hand))
        share = len(lines) // 32

        def client(i: int) -> None:
            try:
                part = lines[i * share:(i + 1) * share if i < 31 else len(lines)]
                for k in range(0, len(part), 500):  # a new connection every 500 lines: churn too
                    fire_robot(port, part[k:k + 500], campaign)
            except Exception as e:  # noqa: BLE001 — a missing reply is a finding, reported below
                errors.append(f"{type(e).__name__}: {e}")

        threads = [threading.Thread(target=client, args=(i,)) for i in range(32)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        watch.close()
        rc, err, overruns = _finish(proc)
    fig, ticks = log_figures(tmp / "fuzz.mcap"), watch.figures()
    reasons = Counter(campaign.by_reason)
    survived = (rc == 0 and not err.strip() and not errors and campaign.replies == campaign.sent == len(lines)
                and not campaign.mismatches and fig["commands_accepted"] == 0 and fig["arm_excursion_rad"] < 1e-6)
    emit(target="serve-robot", phase="attack (32 clients)", sent=campaign.sent, replies=campaign.replies,
         by_reason=dict(reasons.most_common()), verdict_mismatches=len(campaign.mismatches),
         client_errors=errors[:3], stderr=err.strip()[-500:] or None, exit_code=rc,
         arm_excursion_rad=fig["arm_excursion_rad"], hand_excursion=fig["hand_excursion"],
         commands_accepted=fig["commands_accepted"], overruns=overruns,
         lines_per_s=round(campaign.sent / (time.monotonic() - t0)), survived=survived,
         **ticks, p99_ratio_attack_over_idle=round(ticks.get("tick_interval_p99_ms", 0)
                                                   / max(idle.get("tick_interval_p99_ms", 0), 1e-9), 2))
    return survived


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="5 000 lines per target (CI smoke)")
    ap.add_argument("--lines", type=int, default=None, help="lines per target (default 100 000)")
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--targets", default="quest,robot", help="comma-separated subset of quest,robot")
    a = ap.parse_args()
    n = a.lines or (5000 if a.quick else 100_000)
    targets = set(a.targets.split(","))
    if not targets <= {"quest", "robot"}:
        ap.error(f"--targets: choose from quest, robot (not {', '.join(sorted(targets - {'quest', 'robot'}))})")
    ok = True
    with tempfile.TemporaryDirectory(prefix="levr-b10-") as d:
        if "quest" in targets:
            ok &= quest(n, a.seed, Path(d))
        if "robot" in targets:
            ok &= robot(n, a.seed, Path(d), baseline_s=5.0 if a.quick else 20.0)
    emit(summary=True, survived=ok)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
