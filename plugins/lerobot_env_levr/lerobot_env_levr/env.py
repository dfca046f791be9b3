"""The gym face of levr's `CubeEnv` (levr_log/sim/env.py): spaces, seeding, `is_success`, render."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from levr_log.robot.backends.sim.task import SUCCESS
from levr_log.sim.env import CubeEnv, CubeEnvConfig, StepResult


class LevrCubeGymEnv(gym.Env):
    """Observations: `agent_pos` (the `levr` preset's observation.state, float32), `pixels/<view>`
    (the scene's cameras, uint8 H×W×3; none with `cameras=False`) and, with `environment_state=True`,
    `environment_state` (the cube's pose, float32 [7]), which LeRobot maps to observation.state,
    observation.images.<view> and observation.environment_state. Action: the arm and end-effector joint targets (rad), float32.

    `reset(seed=s)` puts the cube at its start for seed s (levr_log/robot/backends/sim/task.py `cube_start`); a reset
    without a seed takes the next one. The episode terminates when the task's `OutcomeWatch`
    decides — success (cube at rest in the bin) or failure (cube off the table, or the time limit of
    `episode_length` steps) — and `info["is_success"]` says which.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, embodiment: str = "franka_xhand", fps: int = 30, width: int = 320, height: int = 240,
                 episode_length: int = 600, task_text: str = "", render_mode: str = "rgb_array", episode_log: str | None = None,
                 cameras: bool = True, environment_state: bool = False, control: str = "path") -> None:
        super().__init__()
        self.core = CubeEnv(CubeEnvConfig(embodiment=embodiment, fps=fps, width=width, height=height,
                                          episode_steps=episode_length, cameras=cameras,
                                          environment_state=environment_state, control=control))
        self.metadata = {**self.metadata, "render_fps": fps}
        self.render_mode = render_mode
        self.task = self.task_description = task_text
        self._next_seed = 0
        img = spaces.Box(0, 255, (height, width, 3), np.uint8)
        obs = {"agent_pos": spaces.Box(-np.inf, np.inf, (self.core.state_dim,), np.float32)}
        if environment_state:
            obs["environment_state"] = spaces.Box(-np.inf, np.inf, (self.core.environment_state_dim,), np.float32)
        if self.core.views:
            obs["pixels"] = spaces.Dict({v.name: img for v in self.core.views})
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(self.core.action_low.astype(np.float32),
                                       self.core.action_high.astype(np.float32), dtype=np.float32)
        self._outcome_kind = ""
        self._episode_log = Path(episode_log) if episode_log else None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        s = self._next_seed if seed is None else int(seed)
        self._next_seed = s + 1
        self._outcome_kind = ""
        r = self.core.reset(s)
        return self._obs(r), {"seed": s, "is_success": False}

    def step(self, action):
        r = self.core.step(action)
        if r.outcome is not None:
            self._outcome_kind = r.outcome.kind
        success = self._outcome_kind == SUCCESS
        info = {
            "is_success": success,
            "refused_actions": self.core.counters.refused,
            "clipped_actions": self.core.counters.clipped,
            "sim_time_s": self.core.backend.sim_time_ns() / 1e9,
        }
        if r.outcome is not None:
            info["outcome_t_s"] = r.outcome.t_ns / 1e9
            self._log_episode(r)
        return self._obs(r), float(r.outcome is not None and success), r.outcome is not None, False, info

    def _log_episode(self, r: StepResult) -> None:
        if self._episode_log is None or r.outcome is None:
            return
        core = self.core
        line = {"seed": core.seed, "outcome": r.outcome.kind, "reason": r.outcome.reason,
                "outcome_s": round(r.outcome.t_ns / 1e9, 6), "steps": core.counters.steps,
                "refused_actions": core.counters.refused, "refused_by_reason": core.counters.reasons,
                "clipped_actions": core.counters.clipped, "max_clip_rad": round(core.counters.max_clip_rad, 6),
                "cube_final_m": [round(float(v), 6) for v in core.scene.cube_p(core.backend.data.qpos)],
                "arm_q_final": [round(float(v), 6) for v in r.state[: core.arm_dof]]}
        self._episode_log.parent.mkdir(parents=True, exist_ok=True)
        with self._episode_log.open("a", encoding="utf-8") as f:
            f.write(json.dumps(line, sort_keys=True) + "\n")

    def render(self) -> np.ndarray:
        return self.core.render()

    def close(self) -> None:
        self.core.close()

    @staticmethod
    def _obs(r: StepResult) -> dict:
        obs: dict = {"agent_pos": r.state}
        if r.environment_state is not None:
            obs["environment_state"] = r.environment_state
        if r.images:
            obs["pixels"] = dict(r.images)
        return obs
