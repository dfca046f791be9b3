"""B9 — crash anywhere, truncation and bit flips: what a SIGKILL or a damaged file costs.

1. SIGKILL at seeded random moments of `levr capture`, `teleop`, `retarget`, `render`, `export` and
   `replay --log` (inputs: `levr serve-robot --backend sim` and `levr sim-quest`). A kill survives
   when what it leaves is complete and valid (byte for byte the uninterrupted run's output) or
   visibly incomplete (`.partial`, an INCOMPLETE export that `--resume` finishes, a capture that
   `levr recover` brings back to within 1 s of the kill).
2. A finished session truncated at random byte offsets and with bytes flipped inside chunks:
   `levr recover` / `levr info` never crash and keep every chunk the damage did not touch.

Prints one JSON line per command / damage class (tried, survived, lost) and a table.
    python benchmarks/b9_crash.py            # >= 50 kills per command, >= 200 offsets (about 30 min)
    python benchmarks/b9_crash.py --quick    # 2 s sessions, 1 kill per command, 10 offsets, 5 flips
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from benchmarks._common import emitter  # noqa: E402
from tests.reliability.crash_campaign import COMMANDS, Campaign  # noqa: E402
from tests.reliability.damage import damage_campaign  # noqa: E402

emit = emitter("b9_crash")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few kills per command (for `make bench`)")
    ap.add_argument("--kills", type=int, default=None, help="kills per command (default 50, --quick 1)")
    ap.add_argument("--offsets", type=int, default=None, help="truncation offsets (default 250, --quick 10)")
    ap.add_argument("--seed", type=int, default=9)
    ap.add_argument("--commands", default=",".join(COMMANDS), help="comma-separated subset")
    args = ap.parse_args()
    kills = args.kills or (1 if args.quick else 50)
    offsets = args.offsets or (10 if args.quick else 250)
    rows = []
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="b9_") as tmp, Campaign(Path(tmp), args.seed, session_s=2.0 if args.quick else 4.0) as camp:
        camp.prepare()
        for command in args.commands.split(","):
            t0 = time.monotonic()
            tally = camp.run(command, kills)
            row = dict(kind="kill", what=command, tried=tally.tried, survived=tally.survived, lost=tally.lost,
                       left=tally.states, max_capture_loss_s=round(tally.max_loss_s, 3),
                       wall_s=round(time.monotonic() - t0, 1))
            emit(**row)
            rows.append(row)
        for d in damage_campaign(camp.ref["session"], Path(tmp) / "damage", offsets, flips_n=5 if args.quick else max(20, offsets // 5),
                                 seed=args.seed):
            row = dict(kind="damage", **d)
            emit(**row)
            rows.append(row)
    print(f"\nB9, seed {args.seed}, {time.monotonic() - t_start:.0f} s wall")
    print(f"{'fault / input':<34} {'tried':>6} {'survived':>9}  lost / left behind")
    for r in rows:
        name = f"SIGKILL during {r['what']}" if r["kind"] == "kill" else r["what"]
        extra = "; ".join(r["lost"]) if r["lost"] else "nothing"
        if r["kind"] == "kill":
            extra += f"  (left: {r['left']}" + (f", worst capture loss {r['max_capture_loss_s']:.2f} s"
                                                 if r["what"] in ("capture", "teleop") else "") + ")"
        else:
            extra += f"  ({r['note']})"
        print(f"{name:<34} {r['tried']:>6} {r['survived']:>9}  {extra}")


if __name__ == "__main__":
    main()
