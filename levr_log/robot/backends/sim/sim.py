"""MuJoCo backend: an embodiment's orange-cube scene (levr_log/embodiment/sim.py; the Franka + XHand's
is the authored `urdf/scene.xml`) stepped one 1 ms period per tick.

Deterministic: the same commands give the same states, whatever the wall clock (pacing is the
control loop's business). The servos get velocity feed-forward — MuJoCo's position actuator
damps absolute joint velocity, so `ctrl = q + kv/kp·dq` turns it into a PD on the tracking
error, which cuts the lag behind a Ruckig trajectory ~20× (a real FER's joint controller tracks
its commanded velocity too).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from levr_log.embodiment import DEFAULT, Robot, load_embodiment
from levr_log.embodiment.sim import scene_xml
from levr_log.errors import UserError
from levr_log.robot.backends.base import BackendConfig, EmbodiedBackend, Reading, register_backend
from levr_log.robot.backends.sim.task import CubeScene, cube_start, place_cube

_BOTTOM_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    if len(idx) and (np.diff(idx) == 1).all():
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


@dataclass(frozen=True)
class SimConfig(BackendConfig):
    name = "sim"
    scene: str = ""  # MJCF path; empty: the embodiment's scene
    keyframe: str = "home"  # initial state
    q_arm_start: tuple[float, ...] = ()  # overrides the keyframe's arm joints (rad)
    embodiment: str = DEFAULT  # a built-in name or a YAML file
    cube_seed: int | None = None  # the orange cube's randomised start (levr_log/robot/backends/sim/task.py); None: the scene's


@register_backend(SimConfig)
class SimBackend(EmbodiedBackend):
    simulated = True

    def __init__(self, config: SimConfig | None = None, robot: Robot | None = None) -> None:
        self.config = config or SimConfig()
        self.robot = robot if robot is not None else load_embodiment(self.config.embodiment)
        where = self.config.scene or f"the {self.robot.name} scene"
        try:
            self._xml = Path(self.config.scene).read_text(encoding="utf-8") if self.config.scene else scene_xml(self.robot)
            self.model = mujoco.MjModel.from_xml_string(self._xml)
        except (ValueError, OSError, UnicodeDecodeError) as e:
            raise UserError(f"{where}: MuJoCo cannot load the scene ({str(e).splitlines()[0]})") from None
        self.data = mujoco.MjData(self.model)
        self.rate_hz = 1.0 / self.model.opt.timestep
        m = self.model
        arm, hand = self.robot.arm_joints, self.robot.ee_joints
        try:
            self._arm_qadr = np.array([m.joint(n).qposadr[0] for n in arm], dtype=int)
            self._arm_dadr = np.array([m.joint(n).dofadr[0] for n in arm], dtype=int)
            self._hand_qadr = np.array([m.joint(n).qposadr[0] for n in hand], dtype=int)
            self._hand_dadr = np.array([m.joint(n).dofadr[0] for n in hand], dtype=int)
            self._arm_act = np.array([m.actuator(n).id for n in arm], dtype=int)
            self._hand_act = np.array([m.actuator(n).id for n in hand], dtype=int)
        except KeyError as e:
            raise UserError(f"{where}: has no joint or actuator {e} of embodiment {self.robot.name}") from None
        kp = m.actuator_gainprm[:, 0]
        kv = -m.actuator_biasprm[:, 2]
        self._ff_arm = kv[self._arm_act] / kp[self._arm_act]
        self._ff_hand = kv[self._hand_act] / kp[self._hand_act]
        self._flange = m.body(self.robot.spec.arm.flange_link).id
        base = self.robot.spec.arm.base_link
        self._base = m.body(base).id if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, base) >= 0 else 0
        # A base welded to the world never moves: its inverse is taken once a start, not every tick
        # (np.linalg.solve each millisecond was a third of a replay's control loop).
        self._base_static = bool(self._base) and int(m.body_weldid[self._base]) == 0
        self._T_base_world: np.ndarray | None = None
        self._t0_ns = 0
        # The device clock: host monotonic at start + sim time, like a robot synced to this host;
        # lockstep collection sets this, and the device clock is the sim's alone.
        self.sim_clock = False
        self._cube_scene: CubeScene | None = None
        # Contiguous addresses (the generated scene's order) index as slices: a view, not a gather.
        self._arm_qadr, self._arm_dadr, self._hand_qadr, self._hand_dadr, self._arm_act, self._hand_act = (
            _as_slice(a) for a in (self._arm_qadr, self._arm_dadr, self._hand_qadr, self._hand_dadr,
                                   self._arm_act, self._hand_act))

    def start(self) -> Reading:
        m, d = self.model, self.data
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, self.config.keyframe)
        if key >= 0:
            mujoco.mj_resetDataKeyframe(m, d, key)
        else:
            mujoco.mj_resetData(m, d)
        if self.config.q_arm_start:
            d.qpos[self._arm_qadr] = self.config.q_arm_start
            d.ctrl[self._arm_act] = self.config.q_arm_start
        mujoco.mj_forward(m, d)
        self._T_base_world = None
        if self.config.cube_seed is not None:
            scene = self.cube_scene()
            place_cube(m, d, scene, cube_start(scene, self.config.cube_seed))
        self._t0_ns = 0 if self.sim_clock else time.monotonic_ns()
        return self.read()

    def command(self, q_arm: np.ndarray, dq_arm: np.ndarray, q_hand: np.ndarray, dq_hand: np.ndarray) -> None:
        d = self.data
        d.ctrl[self._arm_act] = q_arm + self._ff_arm * dq_arm
        d.ctrl[self._hand_act] = q_hand + self._ff_hand * dq_hand

    def step(self) -> Reading:
        mujoco.mj_step(self.model, self.data)
        return self.read()

    def step_many(self, n: int) -> None:
        """`n` periods with the same ctrl (holding still): one call instead of n."""
        mujoco.mj_step(self.model, self.data, nstep=n)

    def read(self) -> Reading:
        d = self.data
        T = np.empty((4, 4))
        T[:3, :3] = d.xmat[self._flange].reshape(3, 3)
        T[:3, 3] = d.xpos[self._flange]
        T[3] = _BOTTOM_ROW
        if self._base:  # the arm's base is not the world (a URDF rooted in another link)
            B = self._T_base_world
            if B is None or not self._base_static:
                R, p = d.xmat[self._base].reshape(3, 3), d.xpos[self._base]
                B = np.eye(4)
                B[:3, :3] = R.T
                B[:3, 3] = -R.T @ p
                if self._base_static:
                    self._T_base_world = B
            T = B @ T
        return Reading(
            q=d.qpos[self._arm_qadr].copy(), dq=d.qvel[self._arm_dadr].copy(),
            tau=d.actuator_force[self._arm_act].copy(), T_base_ee=T,
            hand_q=d.qpos[self._hand_qadr].copy(), hand_dq=d.qvel[self._hand_dadr].copy(),
            hand_effort=d.actuator_force[self._hand_act].copy(),
            t_ns=self._t0_ns + round(d.time * 1e9),
        )

    def sim_qpos(self) -> np.ndarray:
        return self.data.qpos.copy()

    def sim_time_ns(self) -> int:
        return round(self.data.time * 1e9)

    def cube_scene(self) -> CubeScene:
        """The orange-cube task's geometry in this scene (UserError if the scene has no such task)."""
        if self._cube_scene is None:
            try:
                self._cube_scene = CubeScene.of(self.model)
            except KeyError as e:
                raise UserError(f"{self.robot.name}'s scene has no orange-cube task: no {e} in it") from None
        return self._cube_scene

    def scene_xml(self) -> str:
        return self._xml
