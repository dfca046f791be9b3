"""B5 — replay speed into MuJoCo, without rendering and with 3 cameras rendered, vs real time.

Workload: a stand-in-Quest session (synthetic operator, orange-cube motion, right hand at 70 Hz)
retargeted with the default parameters, 60 s (`--quick`: 5 s). levr: `replay_mujoco` in-process
(1 kHz Ruckig loop + MuJoCo, the slow move to the first pose included), once without cameras and
once rendering overhead + third_person + wrist at 30 fps into an MP4. Baseline, measured in the
same run and alternated with levr: the same actions replayed in real time to `levr serve-robot`'s
sim backend through RobotClient — what "real time" costs on this machine. Targets: ≥ 20× / ≥ 2×.

Prints one JSON line per measurement, then the ratios (median of pairs) last.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks._common import emitter  # noqa: E402
from levr_log.replay import load_actions, replay_mujoco  # noqa: E402
from levr_log.replay.robot import replay_robot  # noqa: E402
from levr_log.retarget import load_params, retarget_session  # noqa: E402
from levr_log.robot import RobotClient, build_server  # noqa: E402
from tests.fixtures.sessions import build_session  # noqa: E402

emit = emitter("b5_replay")


def baseline(actions) -> tuple[float, float, float]:
    server = build_server("sim", port=0).start()
    try:
        with RobotClient(port=server.port) as c:
            w, cpu = time.perf_counter(), time.process_time()
            r = replay_robot(actions, c)
            return time.perf_counter() - w, time.process_time() - cpu, r.playback_s
    finally:
        server.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 s session, 2 pairs (CI smoke)")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--pairs", type=int, default=None)
    args = ap.parse_args()
    seconds = args.seconds or (5.0 if args.quick else 60.0)
    pairs = args.pairs or (2 if args.quick else 3)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        session = build_session(d / "session.mcap", seconds=seconds, arm_state_hz=0, hand_state_hz=0)
        derived = d / "session.retarget.mcap"
        retarget_session(session, load_params("xhand_franka"), derived)
        actions = load_actions(session, derived)
        ratios = {"no_render": [], "render_3_cameras": []}
        x_rt = {"no_render": [], "render_3_cameras": []}
        x_cpu = {"no_render": [], "render_3_cameras": []}
        for i in range(pairs):
            b_wall, b_cpu, b_play = baseline(actions)
            emit(run="baseline_realtime_to_sim_server", pair=i, wall_s=b_wall, cpu_s=b_cpu, playback_s=b_play)
            for mode, kw in (("no_render", {}), ("render_3_cameras", {"render": d / f"replay{i}.mp4"})):
                w, cpu = time.perf_counter(), time.process_time()
                r = replay_mujoco(load_actions(session, derived), **kw)
                wall, cpu = time.perf_counter() - w, time.process_time() - cpu
                played = r.playback_s + r.move_to_start_s
                emit(run=f"levr_{mode}", pair=i, wall_s=wall, cpu_s=cpu, playback_s=played,
                     x_real_time=played / wall, video_frames=r.video_frames)
                ratios[mode].append(b_wall / wall)
                x_rt[mode].append(played / wall)
                x_cpu[mode].append(played / cpu)
        for mode, target in (("no_render", 20.0), ("render_3_cameras", 2.0)):
            emit(result=mode, seconds=seconds, pairs=pairs, x_real_time_median=statistics.median(x_rt[mode]),
                 x_real_time_per_cpu_second_median=statistics.median(x_cpu[mode]),
                 ratio_vs_measured_realtime_median=statistics.median(ratios[mode]), target=target)
        for mode, target in (("no_render", 20.0), ("render_3_cameras", 2.0)):
            print(f"B5 {mode}: {statistics.median(ratios[mode]):.1f}x the real-time replay "
                  f"(median of {pairs} pairs; {statistics.median(x_rt[mode]):.1f}x nominal real time by wall clock, "
                  f"{statistics.median(x_cpu[mode]):.1f}x per CPU second; target >= {target:g}x)")


if __name__ == "__main__":
    main()
