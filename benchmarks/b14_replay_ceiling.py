"""B14 — the open-loop replay ceiling: does replaying a demonstration's exported actions in the
levr_cube env (30 Hz actions, each held for 1/30 s by the 1 kHz Ruckig loop) give the outcome the
lockstep session recorded (the robot got its targets at the headset's 70 Hz)?

Per seed: collect a lockstep session, render it small, export all of them as one dataset, replay
episode k through levr's `CubeEnv` with seed k, and print one JSON line: the recorded and the
replayed outcome and time, the cube's final position in both (and their distance), and how far
the replayed arm strayed from the recorded one at the same simulated instants (the session's frame 0
is 0.1 s of lead-in after its reset; the env's is its reset). A summary line counts agreements.

    python benchmarks/b14_replay_ceiling.py            # 10 seeds from 1000
    python benchmarks/b14_replay_ceiling.py --quick    # 1 seed
    python benchmarks/b14_replay_ceiling.py --seeds 20 --first 2000
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from benchmarks._common import emitter  # noqa: E402
from levr_log.export import ExportRequest, export  # noqa: E402
from levr_log.log import LogFile, topics  # noqa: E402
from levr_log.log.pb import levr_pb2 as pb  # noqa: E402
from levr_log.render.session import render_session  # noqa: E402
from levr_log.render.views import scene_views  # noqa: E402
from levr_log.sim.collect import COLLECT_METADATA, LEAD_IN_S, CollectConfig, collect_episode  # noqa: E402
from levr_log.sim.env import CubeEnv, CubeEnvConfig  # noqa: E402

emit = emitter("b14_replay_ceiling")
W, H = 64, 48
KINDS = {pb.SessionEvent.SUCCESS: "success", pb.SessionEvent.FAILURE: "failure"}


def recorded(session: Path) -> tuple[str, float, np.ndarray, np.ndarray]:
    """(outcome, its sim time s, sim times ns, qpos per sim state) of a session."""
    kind, sim_ns, qpos = None, [], []
    with LogFile(session) as lf:
        t_s = float(json.loads(lf.metadata()[COLLECT_METADATA]["result"])["outcome_s"])
        for m in lf.messages([topics.SESSION_EVENTS, topics.SIM_STATE]):
            if m.topic == topics.SESSION_EVENTS and m.msg.kind in KINDS:
                kind = KINDS[m.msg.kind]
            elif m.topic == topics.SIM_STATE:
                sim_ns.append(m.msg.sim_time_ns)
                qpos.append(np.asarray(m.msg.qpos))
    return kind or "none", t_s, np.asarray(sim_ns), np.asarray(qpos)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first", type=int, default=1000)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    n = 1 if a.quick else a.seeds
    seeds = list(range(a.first, a.first + n))
    from lerobot_policy_levr_replay.modeling_levr_replay import dataset_episodes

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        sessions, cams = [], []
        t0 = time.monotonic()
        for s in seeds:
            r = collect_episode(CollectConfig(start_wall_ns=1_800_000_000_000_000_000), s, d / f"seed_{s}.mcap")
            sessions.append(r.path)
            cams.append(render_session(r.path, scene_views(W, H)).output)
        collect_s = time.monotonic() - t0
        export(ExportRequest(sessions, repo_id="local/b14", root=d / "ds", cameras=cams))
        episodes = dataset_episodes("local/b14", str(d / "ds"))
        env = CubeEnv(CubeEnvConfig(width=W, height=H, episode_steps=max(len(e) for e in episodes) + 15))
        arm = env.backend._arm_qadr
        agree = replayed_ok = 0
        for s, session, actions in zip(seeds, sessions, episodes, strict=True):
            kind, t_rec, sim_ns, qpos = recorded(session)
            env.reset(s)
            outcome, errs = None, []
            for k in range(env.config.episode_steps or 0):
                res = env.step(actions[min(k, len(actions) - 1)])
                outcome = outcome or res.outcome
                i = int(np.searchsorted(sim_ns, env.backend.sim_time_ns() + round(LEAD_IN_S * 1e9)))
                if i < len(sim_ns):
                    errs.append(float(np.abs(qpos[i][arm] - env.backend.data.qpos[arm]).max()))
                if outcome is not None:
                    break
            cube_env = env.scene.cube_p(env.backend.data.qpos).copy()
            cube_rec = env.scene.cube_p(qpos[-1])
            same = outcome is not None and outcome.kind == kind
            agree += same
            replayed_ok += outcome is not None and outcome.kind == "success"
            emit(seed=s, recorded=kind, recorded_s=round(t_rec, 3), replayed=outcome.kind if outcome else "none",
                 replayed_s=round(outcome.t_ns / 1e9 + LEAD_IN_S, 3) if outcome else None, same=same,
                 reason=outcome.reason if outcome else "", cube_final_env_m=np.round(cube_env, 4).tolist(),
                 cube_final_recorded_m=np.round(cube_rec, 4).tolist(),
                 cube_distance_m=round(float(np.linalg.norm(cube_env - cube_rec)), 4),
                 arm_err_max_rad=round(max(errs), 4), arm_err_median_rad=round(float(np.median(errs)), 4),
                 refused=env.counters.refused, clipped=env.counters.clipped)
        env.close()
        emit(summary=True, seeds=n, same_outcome=agree, replay_success=replayed_ok, replay_rate=round(replayed_ok / n, 3),
             recorded_success=sum(
            recorded(s)[0] == "success" for s in sessions), collect_wall_s=round(collect_s, 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
