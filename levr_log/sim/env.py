"""The orange-cube task as a step-by-step environment: what a policy sees and what its actions do.

One `step` is one frame of the exported dataset: the action (the embodiment's arm + end-effector
joint targets, the `levr` preset's `action`) is taken as levr's LeRobot robot (plugins/
lerobot_robot_levr) sends a policy's action to `levr serve-robot`, and the 1 kHz Ruckig-smoothed
control loop steps MuJoCo up to the next 1/fps instant of simulated time — the instants the export's
grid of a sim session uses (levr_log/render/timeline.py), so step k ends where dataset frame k+1 was
drawn. An action of the wrong length or with a value that is not finite is refused: the loop keeps
its previous target (the arm holds), never zeros, and the refusal is counted. A value outside the
joint limits is clipped to them and counted, as the robot plugin does: demonstrations hold fingers
on their limits, and a regressed action lands a few mrad either side (refusing those held the arm
for most of an ACT rollout). The observation is the `levr` preset's
`observation.state` and the scene's cameras drawn by levr's renderer from the sim state, at the
dataset's size (none with `cameras=False`), and with `environment_state=True` the cube's pose, as
`levr export --state-only --environment-state` writes them. `OutcomeWatch` decides the episode on
every control tick, as collection does.

No gym in here: the LeRobot env plugin (plugins/lerobot_env_levr) wraps this class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from levr_log.embodiment import DEFAULT, Robot, load_embodiment
from levr_log.errors import UserError
from levr_log.export.presets import ENV_STATE_NAMES, preset
from levr_log.render.renderer import SceneRenderer, load_scene
from levr_log.render.timeline import frame_sim_ns
from levr_log.render.views import DEFAULT_HEIGHT, DEFAULT_WIDTH, View, scene_views
from levr_log.robot.backends.sim import SimBackend, SimConfig
from levr_log.robot.backends.sim.task import Outcome, OutcomeWatch
from levr_log.robot.client import InvalidTarget, checked
from levr_log.robot.control import ControlLoop, Tick

DEFAULT_FPS = 30  # the export's


@dataclass(frozen=True)
class CubeEnvConfig:
    embodiment: str = DEFAULT
    fps: int = DEFAULT_FPS
    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    episode_steps: int | None = None  # steps after reset without success → failure; None: no limit
    cameras: bool = True  # False: nothing is rendered (a state-only policy; `levr export --state-only`)
    environment_state: bool = False  # also observe the cube's pose (`levr export --environment-state`)
    # How an action moves the robot. "path": the setpoint goes linearly from the previous action to
    # this one over the step — the path the dataset's `action` describes between frames, as its
    # robot followed it (FOLLOW) — at most at the joints' velocity limits. "limited": each action is
    # a target reached at rest within the velocity, acceleration and jerk limits, as `levr
    # serve-robot` does with the positions a policy sends; the robot then trails the actions by the
    # braking distance, and a policy trained on followed demonstrations stalls (docs/evaluation.md).
    control: str = "path"


@dataclass
class StepResult:
    state: np.ndarray  # float32, the `levr` preset's observation.state
    images: dict[str, np.ndarray]  # view name → H×W×3 uint8 (none without cameras)
    outcome: Outcome | None  # decided during this step (once per episode)
    refused: str | None  # why the action was refused (the arm held its previous target)
    environment_state: np.ndarray | None = None  # float32 (7,): the cube's pose, as the export's


@dataclass
class Counters:
    steps: int = 0
    refused: int = 0
    reasons: dict[str, int] = field(default_factory=dict)
    clipped: int = 0  # actions with a value outside the joint limits, clipped to them
    max_clip_rad: float = 0.0  # the farthest such value was outside its limit


class CubeEnv:
    """reset(seed) → StepResult; step(action) → StepResult. Same seed and actions → same states."""

    def __init__(self, config: CubeEnvConfig | None = None, robot: Robot | None = None) -> None:
        self.config = config or CubeEnvConfig()
        if self.config.control not in ("path", "limited"):
            raise UserError(f"control is 'path' or 'limited', not {self.config.control!r}")
        self.robot = robot if robot is not None else load_embodiment(self.config.embodiment)
        self.preset = preset("levr", self.robot)
        self.arm_dof, self.ee_dof = self.robot.arm_dof, self.robot.ee_dof
        self.backend = SimBackend(SimConfig(embodiment=self.config.embodiment), self.robot)
        self.scene = self.backend.cube_scene()  # UserError if this embodiment's scene has no cube task
        self.arm_limits, self.hand_limits = self.backend.limits()
        self.views: list[View] = scene_views(self.config.width, self.config.height, float(self.config.fps)) \
            if self.config.cameras else []
        self._renderer = SceneRenderer(load_scene(self.backend.scene_xml(), self.views), self.views) if self.views else None
        self._look: SceneRenderer | None = None
        self.period_ns = round(1e9 / self.backend.rate_hz)
        self.loop: ControlLoop | None = None
        self.watch: OutcomeWatch | None = None
        self.seed: int | None = None
        self.frame = 0
        self.counters = Counters()
        self.last_images: dict[str, np.ndarray] = {}

    @property
    def state_dim(self) -> int:
        return len(self.preset.state_names)

    @property
    def action_dim(self) -> int:
        return self.arm_dof + self.ee_dof

    @property
    def action_low(self) -> np.ndarray:
        return np.concatenate([self.arm_limits.q_min, self.hand_limits.q_min]) if self.ee_dof else self.arm_limits.q_min

    @property
    def action_high(self) -> np.ndarray:
        return np.concatenate([self.arm_limits.q_max, self.hand_limits.q_max]) if self.ee_dof else self.arm_limits.q_max

    def reset(self, seed: int) -> StepResult:
        """The scene at its home pose with the cube's start for `seed`, the arm held there."""
        self.backend.config = replace(self.backend.config, cube_seed=int(seed))
        # No watchdog: it runs on the host clock, and stepping here is paced by the caller.
        self.loop = ControlLoop(self.backend, self.arm_limits, self.hand_limits, realtime=False, watchdog_s=math.inf)
        first = self.loop.begin()
        self.watch = OutcomeWatch(self.scene, time_limit_s=self._time_limit_s())
        self.seed, self.frame, self.counters = int(seed), 0, Counters()
        self._last_q = np.concatenate([first.sample.q, first.sample.hand_q]) if self.ee_dof else first.sample.q.copy()
        self._last_action = self._last_q.copy()
        self.watch.update(self._sim_ns(first), self.backend.data.qpos)
        return self._observe(first, None, None)

    def step(self, action: object) -> StepResult:
        if self.loop is None or self.watch is None:
            raise RuntimeError("reset() first")
        q, refused = self._checked(action)
        if q is None and self.config.control == "path":
            q = self._last_action  # refused: as if the previous action came again (never zeros)
        elif q is not None:
            self._last_action = q
        end_ns = int(frame_sim_ns(np.array([self.frame + 1]), self.config.fps, self.period_ns)[0])
        outcome = None
        tick = self.loop.latest
        start_ns = self._sim_ns(tick)
        if q is not None and self.config.control == "limited":
            self.loop.submit(1, q[: self.arm_dof], q[self.arm_dof :] if self.ee_dof else None)
        path = q is not None and self.config.control == "path"
        if path:
            # At most the velocity limit: an action further than a step's worth is reached later.
            span_s = (end_ns - start_ns) / 1e9
            v_max = np.concatenate([self.arm_limits.v_max, self.hand_limits.v_max])
            dq = np.clip((q - self._last_q) / span_s, -v_max, v_max)
        while self._sim_ns(tick) < end_ns:
            if path:
                u = (self._sim_ns(tick) + self.period_ns - start_ns) / 1e9
                sp = self._last_q + dq * min(u, span_s)
                na = self.arm_dof
                self.loop.arm.put(sp[:na], dq[:na])
                self.loop.hand.put(sp[na:], dq[na:])
            tick = self.loop.step_once()
        if path:
            self._last_q = self._last_q + dq * span_s
            decided = self.watch.update(self._sim_ns(tick), tick.sim.qpos)
            outcome = outcome or decided
        self.frame += 1
        self.counters.steps += 1
        return self._observe(tick, outcome, refused)

    @property
    def environment_state_dim(self) -> int:
        return len(ENV_STATE_NAMES)

    def render(self) -> np.ndarray:
        """The third-person view of the last observation (RGB); drawn now if the env has no cameras."""
        if not self.last_images:  # no cameras: a view for whoever asks (a video of the rollout)
            assert self.loop is not None and self.loop.latest.sim is not None, "reset() first"
            if self._look is None:
                view = [v for v in scene_views(self.config.width, self.config.height, float(self.config.fps))
                        if v.name == "third_person"]
                self._look = SceneRenderer(load_scene(self.backend.scene_xml(), view), view)
            return self._look.render(self.loop.latest.sim.qpos)["third_person"]
        name = "third_person" if "third_person" in self.last_images else self.views[0].name
        return self.last_images[name]

    def close(self) -> None:
        for r in (self._renderer, self._look):
            if r is not None:
                r.close()

    # -- internals -------------------------------------------------------------------------------
    def _time_limit_s(self) -> float | None:
        """The limit the watch reaches on the last tick of step `episode_steps`, not a tick sooner
        or later (half a period before that step's end, whatever the float rounding)."""
        n = self.config.episode_steps
        if n is None:
            return None
        end_ns = int(frame_sim_ns(np.array([n]), self.config.fps, self.period_ns)[0])
        return (end_ns - self.period_ns // 2) / 1e9

    def _checked(self, action: object) -> tuple[np.ndarray | None, str | None]:
        """The action clipped to the joint limits, as the robot plugin sends it to `serve-robot`, or
        None and why it was refused (the robot then holds)."""
        assert self.loop is not None
        try:
            a = checked(action, self.action_dim, "action")
        except InvalidTarget as e:
            self.counters.refused += 1
            self.counters.reasons["invalid"] = self.counters.reasons.get("invalid", 0) + 1
            return None, str(e)
        q = np.clip(a, self.action_low, self.action_high)
        outside = float(np.abs(q - a).max())
        if outside > 0.0:
            self.counters.clipped += 1
            self.counters.max_clip_rad = max(self.counters.max_clip_rad, outside)
        return q, None

    def _sim_ns(self, tick: Tick) -> int:
        assert tick.sim is not None
        return int(tick.sim.sim_ns)

    def _observe(self, tick: Tick, outcome: Outcome | None, refused: str | None) -> StepResult:
        s = tick.sample
        parts = [s.q, s.dq, s.T_base_ee.ravel(order="F")]
        if self.ee_dof:
            parts += [s.hand_q, s.hand_effort]
        state = np.concatenate(parts).astype(np.float32)
        assert tick.sim is not None
        self.last_images = self._renderer.render(tick.sim.qpos) if self._renderer is not None else {}
        env = None
        if self.config.environment_state:
            a = self.scene.cube_qadr
            env = np.asarray(tick.sim.qpos[a : a + 7], dtype=np.float32)
        return StepResult(state, self.last_images, outcome, refused, env)


__all__ = ["DEFAULT_FPS", "CubeEnv", "CubeEnvConfig", "StepResult"]
