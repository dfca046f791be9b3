"""B15: does a policy learn from levr's data? The whole loop on this CPU, judged by the scene.

1. `levr collect` demonstrations on seeds 0..N-1 (both cores: `--workers`), the stand-in operator
   through the live chain in lockstep; their own success rate is the first figure.
2. `levr export --state-only --environment-state` of the successful ones: observation.state plus
   the cube's pose, no cameras (nothing is rendered or decoded). For the visuomotor policy
   (`--policy act_visual`): `levr render` of the three scene cameras at `--image-size`, then the
   default export (state and cameras, no cube pose).
3. `lerobot-train --policy.type=act` (or diffusion) on CPU for at most `--train-minutes` of wall time (the run is
   stopped then; the newest complete checkpoint is evaluated), with ENV normalised like STATE
   (LeRobot's default mapping leaves it raw: metres of a cube that moves ±3 cm would look constant).
4. `lerobot-eval --env.type=levr_cube` (state and cube pose, or state and cameras) on held-out
   seeds 1000.. (none trained on): the scene's own SUCCESS/FAILURE, one line per episode.
5. Beside it, the replay ceiling on the same held-out seeds (benchmarks/b14_replay_ceiling.py:
   demonstrations recorded there, used only for that, replayed open loop through the env).

Every figure is one JSON line; the last one gives the rates and their ratios.

    python benchmarks/b15_policy.py                        # 50 demos, 60 min of ACT, 20 held-out seeds
    python benchmarks/b15_policy.py --policy diffusion     # the same loop with Diffusion Policy
    python benchmarks/b15_policy.py --policy act_visual    # ACT on the three cameras, no cube pose
    python benchmarks/b15_policy.py --quick                # smoke: 1 demo, 2 steps, 1 short episode
    python benchmarks/b15_policy.py --keep runs/b15        # keep demos, dataset, checkpoints and logs
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks._common import emitter  # noqa: E402

BIN = Path(sys.executable).parent
REPO = {False: "bench/b15_cube_state", True: "bench/b15_cube_visual"}  # by whether the policy sees cameras
NORMALISE_ENV = '{"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}'
# Diffusion clips each denoised sample to [-1, 1] (clip_sample): its actions must be min-max
# normalised, as LeRobot's default for it has them. With mean-std they were cut at one standard
# deviation, and in a first run (11 000 steps) the hand never reached the cube on any seed.
NORMALISE = {"diffusion": '{"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX", "ACTION": "MIN_MAX"}'}
VISUAL_ARGS = ["--policy.pretrained_backbone_weights=null", "--dataset.video_backend=pyav"]
POLICY_ARGS = {
    # A short CPU run: a higher learning rate than ACT's 1e-5, chunks of one second re-planned
    # every third of one, and a small model (1.1 M parameters): at 7.4 M (d=256, 4 layers) a step of
    # 32 took 0.7 s here, and data loading (~10 ms an item) is the other half of a step.
    "act": ["--policy.type=act", "--policy.optimizer_lr=1e-4", "--policy.chunk_size=30", "--policy.n_action_steps=10",
            "--policy.dim_model=128", "--policy.n_heads=4", "--policy.dim_feedforward=512",
            "--policy.n_encoder_layers=2", "--policy.n_vae_encoder_layers=2", "--policy.n_decoder_layers=1"],
    "diffusion": ["--policy.type=diffusion", "--policy.n_obs_steps=2", "--policy.horizon=16",
                  "--policy.n_action_steps=8",
                  # 4.9 M parameters: a step of 16 takes 0.2 s here (plus 0.2 s of data loading), where
                  # down_dims [128,256,512] (17 M) took 0.75 s. DDIM with 10 reverse steps at inference:
                  # DDPM's 100 would make the evaluation the long part on a CPU.
                  "--policy.down_dims=[64,128,256]",
                  "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10"],
    # The same small ACT on images: ResNet-18 from random weights (ImageNet's are a download this
    # machine cannot make) and chunks as above; what an hour of CPU buys is the measurement.
    "act_visual": ["--policy.type=act", "--policy.optimizer_lr=1e-4", "--policy.chunk_size=30",
                   "--policy.n_action_steps=10", "--policy.dim_model=128", "--policy.n_heads=4",
                   "--policy.dim_feedforward=512", "--policy.n_encoder_layers=2", "--policy.n_vae_encoder_layers=2",
                   "--policy.n_decoder_layers=1", *VISUAL_ARGS],
}
VISUAL = {"act_visual"}  # policies that observe the cameras (and not the cube's pose)
CAMERAS = ("overhead", "third_person", "wrist")
emit = emitter("b15_policy")
LOG_FREQ = 100  # training steps between LeRobot's log lines
QUICK_ACT = ["--policy.type=act", "--policy.chunk_size=10", "--policy.n_action_steps=10", "--policy.dim_model=32",
             "--policy.n_heads=2", "--policy.dim_feedforward=64", "--policy.n_encoder_layers=1",
             "--policy.n_decoder_layers=1", "--policy.latent_dim=8"]


# One intra-op thread for torch: with two, its OpenMP threads wait on each other whenever anything
# else takes a core — a training step went from 0.17 s to 3 s beside one niced process here, while
# one thread runs nearly as fast as two on an idle machine (about 5 steps a second against 6).
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def run(args: list, log: Path, timeout_s: float | None = None) -> str:
    with open(log, "w") as out:
        p = subprocess.run([str(a) for a in args], stdout=out, stderr=subprocess.STDOUT, timeout=timeout_s,
                           env=ENV, cwd=log.parent)
    text = log.read_text()
    if p.returncode != 0:
        raise SystemExit(f"{Path(str(args[0])).name} exited {p.returncode}; the end of {log}:\n{text[-2500:]}")
    return text


def collect(out: Path, n: int, first: int, workers: int, log: Path) -> list[dict]:
    text = run([BIN / "levr", "collect", "--out", out, "--episodes", n, "--seed", first, "--workers", workers, "--json"],
               log)
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def train(dataset: Path, out: Path, policy: str, minutes: float, quick: bool, log: Path) -> dict:
    """lerobot-train until done or `minutes` of wall time; the newest complete checkpoint."""
    args = [BIN / "lerobot-train", f"--dataset.repo_id={REPO[policy in VISUAL]}", f"--dataset.root={dataset}", "--policy.device=cpu",
            "--policy.push_to_hub=false", f"--policy.normalization_mapping={NORMALISE.get(policy, NORMALISE_ENV)}", "--num_workers=0",
            "--wandb.enable=false", f"--output_dir={out}", "--seed=0"]
    if quick:
        args += [*QUICK_ACT, *(VISUAL_ARGS if policy in VISUAL else []), "--steps=2", "--batch_size=2", "--save_freq=2"]
    else:
        args += [*POLICY_ARGS[policy], "--steps=1000000", "--batch_size=16", "--save_freq=1000", f"--log_freq={LOG_FREQ}"]
    t0 = time.monotonic()
    with open(log, "w") as f:
        p = subprocess.Popen([str(a) for a in args], stdout=f, stderr=subprocess.STDOUT, cwd=log.parent, env=ENV)
        try:
            p.wait(timeout=minutes * 60)
        except subprocess.TimeoutExpired:
            p.terminate()
            try:
                p.wait(60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    wall = time.monotonic() - t0
    text = log.read_text()
    if p.returncode not in (0, -15) and "Traceback" in text:
        raise SystemExit(f"lerobot-train failed; the end of {log}:\n{text[-2500:]}")
    done = sorted((c for c in (out / "checkpoints").glob("[0-9]*") if (c / "pretrained_model" / "model.safetensors").is_file()),
                  key=lambda c: int(c.name))
    if not done:
        raise SystemExit(f"lerobot-train left no complete checkpoint in {out / 'checkpoints'}; see {log}")
    # LeRobot logs the step rounded ("step:17K" from 17 000 to 17 999): count the lines instead.
    found = re.findall(r"step:\S+ .*?loss:([0-9.]+)", text)
    losses = [(LOG_FREQ * (i + 1), float(v)) for i, v in enumerate(found)]
    return {"checkpoint": done[-1] / "pretrained_model", "steps": int(done[-1].name), "wall_s": round(wall, 1),
            "loss_curve": losses[9::10], "final_loss": losses[-1][1] if losses else None}


def evaluate(checkpoint: Path, first: int, n: int, steps: int, visual: tuple[int, int] | None, out: Path,
             log: Path) -> list[dict]:
    """lerobot-eval on seeds first.., observing what the policy was trained on: the cameras at
    `visual` (width, height), or the cube's pose."""
    episodes = out.parent / f"{out.name}_episodes.jsonl"
    seen = (["--env.cameras=true", "--env.environment_state=false", f"--env.observation_width={visual[0]}",
             f"--env.observation_height={visual[1]}"] if visual else
            ["--env.cameras=false", "--env.environment_state=true"])
    run([BIN / "lerobot-eval", "--env.type=levr_cube", *seen, f"--env.episode_length={steps}", f"--env.episode_log={episodes}", f"--policy.path={checkpoint}",
         f"--eval.n_episodes={n}", "--eval.batch_size=1", f"--seed={first}", f"--output_dir={out}",
         "--policy.device=cpu"], log)
    return [json.loads(line) for line in episodes.read_text().splitlines()]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--demos", type=int, default=50, help="demonstrations collected (seeds 0..N-1)")
    ap.add_argument("--held-out", type=int, default=20, help="evaluation seeds from 1000 (never trained on)")
    ap.add_argument("--policy", choices=sorted(POLICY_ARGS), default="act")
    ap.add_argument("--train-minutes", type=float, default=60.0)
    ap.add_argument("--episode-steps", type=int, default=600, help="steps before an evaluation episode fails (20 s)")
    ap.add_argument("--workers", type=int, default=2, help="collection processes")
    ap.add_argument("--no-ceiling", action="store_true", help="skip the replay ceiling on the held-out seeds")
    ap.add_argument("--dataset", type=Path, help="reuse a dataset exported by an earlier run (skips 1-2)")
    ap.add_argument("--keep", type=Path, help="work here and keep everything (default: a temporary directory)")
    ap.add_argument("--image-size", default="128x96", help="camera frames for --policy act_visual, WxH")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    try:
        size = tuple(int(x) for x in a.image_size.lower().split("x"))
        assert len(size) == 2 and min(size) > 0
    except (ValueError, AssertionError):
        ap.error(f"--image-size {a.image_size!r} is not WxH (for example 128x96)")
    visual = size if a.policy in VISUAL else None
    if a.quick:
        a.demos, a.held_out, a.episode_steps, a.workers, a.no_ceiling = 1, 1, 20, 1, True
    work = a.keep or Path(tempfile.mkdtemp(prefix="b15_"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        emit(metric="machine", cores=os.cpu_count(), load_avg_1m=round(os.getloadavg()[0], 2), policy=a.policy)
        dataset = a.dataset
        demo_rate = None
        if dataset is None:
            t0 = time.monotonic()
            demos = collect(work / "demos", a.demos, 0, a.workers, work / "collect.log")
            ok = [Path(d["path"]) for d in demos if d["outcome"] == "success"]
            demo_rate = len(ok) / len(demos)
            emit(metric="demonstrations", seeds=f"0..{a.demos - 1}", succeeded=len(ok), of=len(demos),
                 wall_s=round(time.monotonic() - t0, 1), failed=[d["seed"] for d in demos if d["outcome"] != "success"])
            dataset = work / "dataset"
            shutil.rmtree(dataset, ignore_errors=True)
            t0 = time.monotonic()
            if visual:
                views = [x for name in CAMERAS for x in ("--camera", f"{name}={name}@{visual[0]}x{visual[1]}:30")]
                run([BIN / "levr", "render", *ok, *views, "--workers", a.workers], work / "render.log")
                emit(metric="render", sessions=len(ok), size=a.image_size, wall_s=round(time.monotonic() - t0, 1))
                t0 = time.monotonic()
                features = ["--workers", a.workers]
            else:
                features = ["--state-only", "--environment-state"]
            run([BIN / "levr", "export", *ok, *features, "--repo-id", REPO[bool(visual)], "--root", dataset, "--skip-invalid"],
                work / "export.log")
            info = json.loads((dataset / "meta" / "info.json").read_text())
            emit(metric="dataset", episodes=info["total_episodes"], frames=info["total_frames"],
                 wall_s=round(time.monotonic() - t0, 1))
        info = json.loads((dataset / "meta" / "info.json").read_text())
        has_cameras = any(k.startswith("observation.images.") for k in info["features"])
        if has_cameras != bool(visual):
            raise SystemExit(f"{dataset} {'has' if has_cameras else 'has no'} camera features, and --policy {a.policy} "
                             f"{'observes the cameras' if visual else 'observes state and the cube pose'}")
        trained = train(dataset, work / f"train_{a.policy}", a.policy, a.train_minutes, a.quick,
                        work / f"train_{a.policy}.log")
        emit(metric="training", policy=a.policy, steps=trained["steps"], wall_s=trained["wall_s"],
             final_loss=trained["final_loss"], loss_curve=trained["loss_curve"])
        t0 = time.monotonic()
        episodes = evaluate(trained["checkpoint"], 1000, a.held_out, a.episode_steps, visual, work / f"eval_{a.policy}",
                            work / f"eval_{a.policy}.log")
        wins = [e["seed"] for e in episodes if e["outcome"] == "success"]
        emit(metric="evaluation", policy=a.policy, seeds=f"1000..{999 + a.held_out}", succeeded=len(wins),
             of=len(episodes), wall_s=round(time.monotonic() - t0, 1),
             refused_actions=sum(e["refused_actions"] for e in episodes),
             clipped_actions=sum(e["clipped_actions"] for e in episodes),
             max_clip_rad=max(e["max_clip_rad"] for e in episodes),
             failed={e["seed"]: e["reason"] for e in episodes if e["outcome"] != "success"})
        ceiling = None
        if not a.no_ceiling:
            out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "b14_replay_ceiling.py"), "--first", "1000",
                                  "--seeds", str(a.held_out)], capture_output=True, text=True, cwd=ROOT)
            lines = [json.loads(x) for x in out.stdout.splitlines() if x.startswith("{")]
            if out.returncode != 0 or not lines:
                raise SystemExit(f"the replay ceiling failed:\n{out.stderr[-2000:]}")
            ceiling = lines[-1]
            emit(metric="replay_ceiling", **{k: v for k, v in ceiling.items() if k != "bench"})
        rate = len(wins) / len(episodes)
        ceil_rate = ceiling.get("replay_rate") if ceiling else None
        emit(metric="summary", policy=a.policy, success_rate=round(rate, 3), demonstrations_rate=demo_rate,
             replay_ceiling_rate=ceil_rate,
             vs_demonstrations=round(rate / demo_rate, 3) if demo_rate else None,
             vs_ceiling=round(rate / ceil_rate, 3) if ceil_rate else None)
    finally:
        if a.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
