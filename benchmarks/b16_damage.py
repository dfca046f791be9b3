"""B16 — damaged files through every reader: `levr info`, `recover`, `catalog`, `retarget` and `export`.

Inputs are real: 3 s of the `levr demo` teleoperation (`levr collect`) with its rendered `.cameras.mcap`, and a `levr capture` of a
stand-in Quest's two tracked hands (no robot state). Each damaged copy (tests/reliability/mutate.py:
flips, cuts, zeroed and duplicated ranges, splices of the two sessions, a chunk's length or header
rewritten, a summary section that lies) goes through the CLI's own entry point (`levr_log.cli.main`,
argv as typed) in a process forked from a warm parent, so that 10 000 runs cost no interpreter
start-ups; a sample also runs as real `python -m levr_log.cli` processes. Per command it counts:
    ok        exit 0 (recover: with how many of the intact chunks' messages it kept)
    refused   a non-zero exit with one `levr: …` sentence on stderr and no traceback
    crash     a traceback, a signal, or a non-zero exit without that sentence
    hang      over 3× the undamaged input's wall time, still over on two more tries each against
              the undamaged input timed just before it, and again on three tries at the end of
              the run (a busy moment is not a hang); killed at 10× (at least 20 s)

    python benchmarks/b16_damage.py            # 10 000 per cheap reader, 500 each through retarget/export
    python benchmarks/b16_damage.py --quick    # 20 and 2 (make bench, make test)
    python benchmarks/b16_damage.py --files 2000 --heavy 100 --seed 7 --commands info,recover
    python benchmarks/b16_damage.py --commands recover --files 8213 --skip 1787   # go on after a stopped run
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
# The parent forks thousands of children: keep its math libraries single-threaded, so that no pool
# thread holds a lock at the moment of a fork (a child would wait on it for ever and read as a hang).
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

from benchmarks._common import emitter  # noqa: E402
from tests.reliability.damage import chunk_map  # noqa: E402
from tests.reliability.mutate import Layout, damage, layout  # noqa: E402

emit = emitter("b16_damage")
LEVR = [sys.executable, "-m", "levr_log.cli"]
CHEAP, HEAVY = ("info", "recover", "catalog"), ("retarget", "export")


# -- inputs ----------------------------------------------------------------------------------------
def make_inputs(work: Path) -> dict[str, Path]:
    """A short `levr demo` session (its `levr collect` teleoperation) and its cameras file, and a capture of
    two hands from `levr sim-quest`."""
    import socket

    from tests.fixtures.net import free_port

    demo, hands = work / "demo", work / "hands.mcap"
    made = {"session": demo / "session.mcap", "cameras": demo / "session.cameras.mcap", "hands": hands}
    if all(p.exists() for p in made.values()):  # --work kept them from an earlier run
        return made
    # 3 s of the demo's teleoperation (levr collect, a failure at its time limit) and its three cameras.
    subprocess.run([*LEVR, "collect", "--out", str(demo), "--episodes", "1", "--time-limit", "3"], check=True,
                   capture_output=True)
    (demo / "episode_00000.mcap").rename(made["session"])
    subprocess.run([*LEVR, "render", str(made["session"])], check=True, capture_output=True)
    port = free_port()
    cap = subprocess.Popen([*LEVR, "capture", "--out", str(hands), "--tcp-port", str(port), "--udp-port", "0",
                            "--duration", "6", "--task", "two hands"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while True:  # the stand-in connects once the capture listens
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            if time.monotonic() > deadline or cap.poll() is not None:
                raise SystemExit("levr capture did not start listening") from None
            time.sleep(0.1)
    subprocess.run([*LEVR, "sim-quest", "--motion", "pinch_cycle", "--duration", "3", "--port", str(port),
                    "--hands", "right,left"], check=True, capture_output=True, timeout=60)
    if cap.wait(timeout=60) != 0:
        raise SystemExit(f"levr capture failed: {cap.stderr.read().decode()[-400:]}")
    return made


# -- one run of the CLI in a forked child -----------------------------------------------------------
@dataclass
class Run:
    code: int  # exit status, or -signal
    wall_s: float
    stderr: str
    killed: bool = False
    cpu_s: float = 0.0  # the child's user + system time


def run_forked(argv: list[str], out_dir: Path, limit_s: float) -> Run:
    err, out = out_dir / "stderr", out_dir / "stdout"
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child: exactly what `levr ARGS` does after its imports
        code = 1
        try:
            fd_out, fd_err = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(fd_out, 1)
            os.dup2(fd_err, 2)
            sys.argv = ["levr", *argv]
            from levr_log.cli import main

            try:
                main()
                code = 0
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            except BaseException:  # noqa: BLE001 — what the interpreter would print for an uncaught exception
                traceback.print_exc()
                code = 1
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)
    killed = False
    deadline = t0 + limit_s
    cpu = 0.0
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            cpu = usage.ru_utime + usage.ru_stime
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            killed, status = True, -signal.SIGKILL
            break
        time.sleep(0.002)
    wall = time.monotonic() - t0
    code = status if killed else (os.waitstatus_to_exitcode(status))
    return Run(code, wall, err.read_text(errors="replace") if err.exists() else "", killed, cpu)


def warm(argv: list[str]) -> None:
    """Run `levr ARGV` once in this process (output discarded), so that every lazy import and first-call
    cache is paid before the forks: their wall times are then the command's own work."""
    from levr_log.cli import main

    saved = os.dup(1), os.dup(2)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)
    sys.argv = ["levr", *argv]
    try:
        main()
    except SystemExit:
        pass
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(null)


def recheck(argv: list[str], undamaged: list[str], run_dir: Path, limit: float, base_s: float) -> str:
    """A run over 3x the undamaged wall time: a busy moment, or the damage? Twice more, each against the
    undamaged input timed just before it (so both see the same load): a hang only if it stays over."""
    v = "hang"
    for _ in range(2):
        fresh = run_forked(undamaged, run_dir, limit).wall_s
        r = run_forked(argv, run_dir, limit)
        if not r.killed and r.wall_s <= 3 * max(fresh, base_s):
            return verdict(r)
    return v


def verdict(r: Run) -> str:
    if r.killed:
        return "hang"
    if r.code == 0:
        return "ok"
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    if r.code > 0 and "Traceback" not in r.stderr and len(lines) == 1 and lines[0].startswith("levr: "):
        return "refused"
    return "crash"


# -- the commands, each on one damaged input ---------------------------------------------------------
def argv_for(command: str, target: str, damaged: Path, inputs: dict[str, Path], work: Path) -> list[str]:
    session = damaged if target != "cameras" else inputs["session"]
    if command == "info":
        return ["info", str(damaged)]
    if command == "recover":
        return ["recover", str(damaged), str(work / "recovered.mcap")]
    if command == "catalog":
        return ["catalog", str(damaged), "--out", str(work / "catalog.parquet")]
    if command == "retarget":
        return ["retarget", str(session), "--out", str(work / "retargeted")]
    if command == "export":
        cams = damaged if target == "cameras" else inputs["cameras"]
        extra = ["--cameras", str(cams)] if target != "hands" else []
        return ["export", str(session), *extra, "--repo-id", "b16/damaged", "--root", str(work / "dataset"), "--overwrite"]
    raise ValueError(command)


def targets_for(command: str) -> list[str]:
    # retarget reads a session (the demo's or the capture of two hands); export also its cameras file.
    return {"retarget": ["session", "hands"], "export": ["session", "cameras", "hands"]}.get(
        command, ["session", "cameras", "hands"])


STOP = False


def _stop(*_: object) -> None:
    global STOP
    STOP = True


@dataclass
class Tally:
    counts: Counter = field(default_factory=Counter)
    by_kind: dict = field(default_factory=dict)
    examples: dict = field(default_factory=dict)  # verdict -> first few (kind, note, stderr tail)
    kept: int = 0
    intact: int = 0
    recover_short: list = field(default_factory=list)
    retimed: list = field(default_factory=list)  # slow runs timed again at the end, and their verdicts
    walls: list = field(default_factory=list)


def campaign(command: str, n: int, seed: int, inputs: dict[str, Path], work: Path, skip: int = 0) -> tuple[Tally, dict]:
    rng = random.Random(f"{seed}:{command}")
    data = {t: inputs[t].read_bytes() for t in targets_for(command)}
    lays: dict[str, Layout] = {t: layout(data[t], chunk_map(inputs[t])) for t in data}
    other = {"session": inputs["hands"].read_bytes(), "hands": inputs["session"].read_bytes(),
             "cameras": inputs["session"].read_bytes()}
    run_dir = work / command
    run_dir.mkdir(parents=True, exist_ok=True)
    if command != "export":  # (export starts LeRobot's threads: a forked child must not inherit them)
        for t in data:
            warm(argv_for(command, t, inputs[t], inputs, run_dir))
    # The undamaged inputs' wall times, measured the same way: the hang threshold.
    base = {}
    for t in data:
        walls = []
        for _ in range(3):
            r = run_forked(argv_for(command, t, inputs[t], inputs, run_dir), run_dir, 600)
            if r.code != 0 and not (command == "export" and t == "hands"):
                raise SystemExit(f"levr {command} fails on the undamaged {t}: {r.stderr.strip()[-300:]}")
            walls.append(r.wall_s)
        base[t] = statistics.median(walls)
    tally = Tally()
    candidates: list = []
    ext = {"session": ".mcap", "cameras": ".cameras.mcap", "hands": ".mcap"}
    for i in range(skip + n):
        t = targets_for(command)[i % len(targets_for(command))]
        d = damage(data[t], lays[t], rng, other[t])
        if i < skip:  # drawn, not run: the seed's sequence goes on where a stopped run ended
            continue
        damaged = run_dir / f"damaged{ext[t]}"
        damaged.write_bytes(d.data)
        argv = argv_for(command, t, damaged, inputs, run_dir)
        limit = max(10 * base[t], 20.0)
        r = run_forked(argv, run_dir, limit)
        v = verdict(r)
        if v != "crash" and r.wall_s > 3 * base[t]:
            v = recheck(argv, argv_for(command, t, inputs[t], inputs, run_dir), run_dir, limit, base[t])
            if v == "hang":  # a candidate: timed again at the end, when the machine may be quieter
                keep = run_dir / f"hang{i}{ext[t]}"
                keep.write_bytes(d.data)
                candidates.append((t, d, keep))
                print(f"  {command}: slow on {t} {d.kind} ({d.note}); kept as {keep}", file=sys.stderr, flush=True)
                v = "slow"
        tally.counts[v] += 1
        tally.by_kind.setdefault(d.kind, Counter())[v] += 1
        tally.walls.append(r.wall_s / base[t])
        if v not in ("ok", "refused") or len(tally.examples.get(v, [])) < 2:
            tally.examples.setdefault(v, []).append((t, d.kind, d.note, r.stderr.strip()[-300:]))
        if command == "recover" and v == "ok":
            from levr_log.log.info import file_info

            kept = sum(x.count for x in file_info(run_dir / "recovered.mcap").topics)
            intact = d.intact_messages(lays[t])
            tally.kept += min(kept, intact)
            tally.intact += intact
            if kept < intact and len(tally.recover_short) < 5:
                tally.recover_short.append(f"{t} {d.kind} ({d.note}): kept {kept} of {intact}")
        if (i + 1) % 500 == 0 or STOP:
            kept = f", kept {tally.kept} of {tally.intact}" if command == "recover" else ""
            print(f"  {command}: {i + 1}/{skip + n} {dict(tally.counts)}{kept}", file=sys.stderr, flush=True)
        if STOP:  # SIGTERM: report what was tried so far, as a row like any other
            break
    # A candidate hangs only if it is still over 3x the undamaged input, timed just before it, three times
    # running now; otherwise it takes the verdict of its last run.
    for t, d, keep in candidates:
        v = "hang"
        for _ in range(3):
            r = run_forked(argv_for(command, t, keep, inputs, run_dir), run_dir, max(10 * base[t], 20.0))
            fresh = run_forked(argv_for(command, t, inputs[t], inputs, run_dir), run_dir, max(10 * base[t], 20.0))
            if not r.killed and r.wall_s <= 3 * fresh.wall_s:
                v = verdict(r)
                break
        tally.counts["slow"] -= 1
        tally.counts[v] += 1
        tally.by_kind[d.kind]["slow"] -= 1
        tally.by_kind[d.kind][v] += 1
        tally.retimed.append(f"{t} {d.kind} ({d.note}): {v}")
        if v == "hang":
            tally.examples.setdefault("hang", []).append((t, d.kind, d.note, str(keep)))
    tally.counts = +tally.counts
    tally.by_kind = {k: +c for k, c in tally.by_kind.items()}
    return tally, base


def cli_sample(inputs: dict[str, Path], work: Path, n: int, seed: int) -> Counter:
    """The same verdicts from real `python -m levr_log.cli` processes, on a few damaged files."""
    rng = random.Random(f"{seed}:cli")
    out = Counter()
    data = inputs["session"].read_bytes()
    lay = layout(data, chunk_map(inputs["session"]))
    other = inputs["hands"].read_bytes()
    for i in range(n):
        d = damage(data, lay, rng, other)
        p = work / f"cli{i}.mcap"
        p.write_bytes(d.data)
        for argv in (["info", str(p)], ["recover", str(p), str(work / f"cli{i}.fixed.mcap")]):
            r = subprocess.run([*LEVR, *argv], capture_output=True, text=True, timeout=120)
            out[verdict(Run(r.returncode, 0.0, r.stderr))] += 1
        p.unlink()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 files per cheap reader, 2 per heavy one")
    ap.add_argument("--files", type=int, default=None, help="damaged files per info/recover/catalog (default 10 000)")
    ap.add_argument("--heavy", type=int, default=None, help="damaged files per retarget/export (default 500)")
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--skip", type=int, default=0,
                    help="continue a stopped run: draw and skip the seed's first N damaged files per command")
    ap.add_argument("--commands", default=",".join(CHEAP + HEAVY))
    ap.add_argument("--work", type=Path, default=None, help="keep inputs and the last damaged files here")
    ap.add_argument("--cli-sample", type=int, default=None, help="damaged files also run as real processes (default 50)")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, _stop)
    files = args.files or (20 if args.quick else 10_000)
    heavy = args.heavy or (2 if args.quick else 500)
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="b16_") as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        inputs = make_inputs(work)
        sizes = {k: p.stat().st_size for k, p in inputs.items()}
        print(f"inputs: {json.dumps(sizes)}", file=sys.stderr)
        # Import what every command needs once, before forking (the children share it).
        import importlib

        wanted = args.commands.split(",")
        for m in ("levr_log.cli", "levr_log.ui", "levr_log.log.info", "levr_log.log.recover", "levr_log.batch.local",
                  "levr_log.catalog.build", "levr_log.viz.data", "levr_log.viz.metrics", "levr_log.embodiment",
                  "pyarrow.parquet", *(["levr_log.retarget", "levr_log.retarget.session"] if "retarget" in wanted else []),
                  *(["levr_log.export"] if "export" in wanted else [])):
            importlib.import_module(m)

        failed = False
        rows = []
        for command in args.commands.split(","):
            t0 = time.monotonic()
            n = heavy if command in HEAVY else files
            tally, base = campaign(command, n, args.seed, inputs, work, args.skip)
            bad = tally.counts["crash"] + tally.counts["hang"]
            failed |= bad > 0
            row = dict(command=command, files=sum(tally.counts.values()), **{k: tally.counts.get(k, 0) for k in ("ok", "refused", "crash", "hang")},
                       by_kind={k: dict(v) for k, v in sorted(tally.by_kind.items())},
                       undamaged_wall_s={k: round(v, 3) for k, v in base.items()},
                       wall_ratio_p99=round(sorted(tally.walls)[int(0.99 * (len(tally.walls) - 1))], 2),
                       failures=[e for v in ("crash", "hang") for e in tally.examples.get(v, [])][:5],
                       retimed=tally.retimed[:10], retimed_n=len(tally.retimed),
                       wall_s=round(time.monotonic() - t0, 1))
            if command == "recover":
                row.update(kept=tally.kept, intact=tally.intact, short=tally.recover_short)
            emit(**row)
            rows.append(row)
            if STOP:
                break
        n_cli = 0 if STOP else args.cli_sample if args.cli_sample is not None else (3 if args.quick else 50)
        sample = cli_sample(inputs, work, n_cli, args.seed)
        emit(command="python -m levr_log.cli (info, recover)", verdicts=dict(sample))
        failed |= sample["crash"] + sample["hang"] > 0
    print(f"\nB16, seed {args.seed}, {time.monotonic() - t_start:.0f} s wall; inputs {sizes}")
    print(f"{'command':<10} {'files':>6} {'ok':>6} {'refused':>8} {'crash':>6} {'hang':>5}  note")
    for r in rows:
        note = f"kept {r['kept']} of {r['intact']} intact chunks' messages" if r["command"] == "recover" else ""
        print(f"{r['command']:<10} {r['files']:>6} {r['ok']:>6} {r['refused']:>8} {r['crash']:>6} {r['hang']:>5}  {note}")
    print(f"real CLI processes on {sum(sample.values())} runs: {dict(sample)}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
