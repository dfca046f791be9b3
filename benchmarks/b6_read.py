"""B6 — read: full decode of a 60 s session, against real time and a generic MCAP reader.

Workload: the reference 60 s session (BENCHMARKS.md: 2 hands at 70 Hz, 3 noisy 320×240 cameras
at 30 fps, arm state 1 kHz, hand state 100 Hz), stored as capture stores it (RawImage frames).
levr: `SessionReader` over every topic, every message decoded to its protobuf class, every
image to an H×W×3 array. Baseline, in the same run and alternated with levr: the mcap library's
own reader with mcap-protobuf-support's decoder factory (`iter_decoded_messages`, no pixels) —
what any protobuf-aware tool gets. Target: ≥ 10× real time.

Prints one JSON line per measurement, then the results (medians) last.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from benchmarks._common import emitter  # noqa: E402
from levr_log.log import SessionReader  # noqa: E402
from levr_log.log.images import decode_image  # noqa: E402
from tests.fixtures.sessions import build_session  # noqa: E402

emit = emitter("b6_read")


def levr_read(path: Path, pixels: bool) -> int:
    n = 0
    with SessionReader([path]) as r:
        for m in r.messages():
            msg = m.msg
            if pixels and m.topic.endswith("/image"):
                decode_image(msg)
            n += 1
    return n


def generic_read(path: Path) -> int:
    n = 0
    with open(path, "rb") as f:
        for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            n += 1
    return n


def timed(fn, *args) -> tuple[int, float, float]:
    w, c = time.perf_counter(), time.process_time()
    n = fn(*args)
    return n, time.perf_counter() - w, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 s session, 2 rounds (CI smoke)")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--rounds", type=int, default=None)
    args = ap.parse_args()
    seconds = args.seconds or (5.0 if args.quick else 60.0)
    rounds = args.rounds or (2 if args.quick else 3)
    with tempfile.TemporaryDirectory() as d:
        path = build_session(Path(d) / "session.mcap", seconds=seconds, hands=("right", "left"),
                             cameras=("overhead", "third_person", "wrist"), camera_format="rgb8")
        size = path.stat().st_size
        res: dict[str, list[tuple[float, float]]] = {"levr_messages": [], "levr_messages_and_pixels": [],
                                                      "generic_mcap_protobuf": []}
        for i in range(rounds):
            for run, fn, a in (("generic_mcap_protobuf", generic_read, (path,)),
                               ("levr_messages", levr_read, (path, False)),
                               ("levr_messages_and_pixels", levr_read, (path, True))):
                n, wall, cpu = timed(fn, *a)
                emit(run=run, round=i, messages=n, wall_s=wall, cpu_s=cpu, x_real_time=seconds / wall,
                     mb_per_s=size / wall / 1e6)
                res[run].append((wall, cpu))
        base = statistics.median(w for w, _ in res["generic_mcap_protobuf"])
        for run in ("levr_messages", "levr_messages_and_pixels"):
            wall = statistics.median(w for w, _ in res[run])
            cpu = statistics.median(c for _, c in res[run])
            emit(result=run, seconds=seconds, file_mb=size / 1e6, wall_s=wall, cpu_s=cpu,
                 x_real_time=seconds / wall, target_x_real_time=10.0,
                 ratio_vs_generic_reader=base / wall)


if __name__ == "__main__":
    main()
