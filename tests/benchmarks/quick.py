"""Benchmarks that cannot rot: every `benchmarks/b*.py --quick` must run to a zero exit. Only the
exit is judged — a benchmark's numbers move with the machine and belong in its own report, never in
a test. The timeout is a hang guard, far above what a slow machine needs. Two test files share the
scripts (the performance ones, the system ones) so that `make test`'s two workers split them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted((ROOT / "benchmarks").glob("b*.py"), key=lambda p: int(p.stem[1:].split("_")[0]))


def number(script: Path) -> int:
    return int(script.stem[1:].split("_")[0])


def scripts(lo: int, hi: int) -> list[Path]:
    return [p for p in SCRIPTS if lo <= number(p) <= hi]


def run_quick(script: Path, tmp_path: Path) -> None:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    with open(tmp_path / "out", "w+") as out:  # a file, not a pipe: chatter never stalls the run
        p = subprocess.run([sys.executable, str(script), "--quick"], stdout=out, stderr=subprocess.STDOUT,
                           cwd=ROOT, env=env, timeout=1200)
        out.seek(0)
        text = out.read()
    assert p.returncode == 0, f"{script.name} --quick exited {p.returncode}:\n{text[-3000:]}"
