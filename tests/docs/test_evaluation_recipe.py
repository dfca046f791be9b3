"""docs/evaluation.md's loop, run as written: collect, render, export, train, evaluate — the commands
of its marked block, verbatim but for their sizes (2 episodes, 2 training steps, 1 evaluation)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "HF_HUB_DISABLE_TELEMETRY": "1",
       "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
# Sizes only: episodes, steps, batch, rollouts, and ACT's width (the default's 52 M parameters cost
# minutes a step on this CPU; a 30-step rollout shows the env, the policy and lerobot-eval work).
SMALL_ACT = ("--policy.dim_model=32 --policy.n_heads=2 --policy.dim_feedforward=64 --policy.n_encoder_layers=1 "
             "--policy.n_decoder_layers=1 --policy.latent_dim=8 --policy.chunk_size=10 --policy.n_action_steps=10")
SHRINK = (("--episodes 100", "--episodes 2"), ("--steps=100000", "--steps=2 --save_freq=2"),
          ("--eval.n_episodes=10", "--eval.n_episodes=1 --env.episode_length=30"), ("--batch_size=8", "--batch_size=2"),
          ("--policy.type=act", f"--policy.type=act {SMALL_ACT}"))

pytestmark = pytest.mark.slow


def recipe() -> list[str]:
    text = (ROOT / "docs" / "evaluation.md").read_text()
    block = re.search(r"<!-- evaluation-loop -->\s*```bash\n(.*?)```\s*<!-- /evaluation-loop -->", text, re.S)
    assert block, "docs/evaluation.md lost its marked loop"
    return [line.strip() for line in block.group(1).replace("\\\n", " ").splitlines() if line.strip()]


def test_the_recipe_is_the_loop_and_shrinks_only_in_size():
    cmds = recipe()
    assert [c.split()[0] for c in cmds] == ["levr", "levr", "levr", "lerobot-train", "lerobot-eval"]
    for old, _ in SHRINK:
        assert sum(old in c for c in cmds) == 1, f"{old} is not in the recipe once"


def test_docs_evaluation_loop_runs_verbatim(tmp_path):
    for i, cmd in enumerate(recipe()):
        for old, new in SHRINK:
            cmd = cmd.replace(old, new)
        log = tmp_path / f"step{i}.log"
        with open(log, "w") as out:
            r = subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=ENV, stdout=out, stderr=subprocess.STDOUT,
                               timeout=900)
        assert r.returncode == 0, f"`{cmd}` exited {r.returncode}:\n{log.read_text()[-3000:]}"
    demos = sorted((tmp_path / "demos").glob("*.mcap"))
    assert len([p for p in demos if not p.name.endswith(".cameras.mcap")]) == 2
    assert len([p for p in demos if p.name.endswith(".cameras.mcap")]) == 2
    info = json.loads((tmp_path / "datasets/cube/meta/info.json").read_text())
    assert info["total_episodes"] == 2
    # The render step a second time is not an error: it skips the cameras files it made.
    again = subprocess.run(["bash", "-c", "levr render demos/*.mcap"], cwd=tmp_path, env=ENV, capture_output=True,
                           text=True, timeout=600)
    assert again.returncode == 0 and "skipping 2 derived file(s)" in again.stdout, again.stdout + again.stderr
    evals = list((tmp_path / "outputs/eval_cube").rglob("eval_info.json"))
    assert evals, "lerobot-eval wrote no eval_info.json"
