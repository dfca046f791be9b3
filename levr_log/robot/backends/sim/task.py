"""The orange-cube task in numbers: where the cube may start, and when it has succeeded or failed.

Everything is read off the MuJoCo scene (the `table_top`, `bin_*` and `cube` geoms every levr
scene has, authored or built from an embodiment), so any embodiment's scene gets the same task.
Success is judged from the cube's *position* alone — a logged `/sim/state` holds qpos, not
velocities — so a live run, a lockstep collection, an env rollout and a recorded session all give
the same verdict on the same states.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

SUCCESS = "success"
FAILURE = "failure"

# The cube must lie inside the bin, this still, for this long, to count as resting there.
REST_S = 0.5
REST_TRAVEL_M = 0.004
FALLEN_BELOW_TABLE_M = 0.10  # cube centre this far under the table top: off the table
# Default start randomisation: a square of ±SPREAD around the scene's cube position, a yaw in ±YAW.
SPREAD_M = 0.03
YAW_DEG = 20.0


def _box_aabb(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> tuple[np.ndarray, np.ndarray]:
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    if gid < 0:
        raise KeyError(name)
    half = np.abs(data.geom_xmat[gid].reshape(3, 3)) @ model.geom_size[gid]
    c = data.geom_xpos[gid]
    return c - half, c + half


@dataclass(frozen=True)
class CubeScene:
    """The task's geometry in world coordinates (metres), read off a scene at its initial state."""

    cube_qadr: int  # qpos address of the cube's free joint: (x, y, z, qw, qx, qy, qz)
    cube_half_m: float
    cube_home: np.ndarray  # (7,) the scene's own cube pose
    bin_lo: np.ndarray  # (2,) inner xy corner of the bin (inside its walls)
    bin_hi: np.ndarray
    bin_floor_z: float  # top of the bin's floor
    bin_top_z: float  # top of its walls
    table_lo: np.ndarray  # (2,) the table top's xy extent
    table_hi: np.ndarray
    table_z: float  # table top height

    @classmethod
    def of(cls, model: mujoco.MjModel) -> CubeScene:
        """Raises KeyError naming the first geom or joint the scene lacks."""
        data = mujoco.MjData(model)
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
        if key >= 0:
            mujoco.mj_resetDataKeyframe(model, data, key)
        mujoco.mj_forward(model, data)
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "cube")
        if jid < 0 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
            raise KeyError("cube (a free joint)")
        qadr = int(model.jnt_qposadr[jid])
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "cube")
        if gid < 0:
            raise KeyError("cube")
        floor_lo, floor_hi = _box_aabb(model, data, "bin_floor")
        walls = {s: _box_aabb(model, data, f"bin_wall_{s}") for s in ("px", "nx", "py", "ny")}
        table_lo, table_hi = _box_aabb(model, data, "table_top")
        return cls(
            cube_qadr=qadr, cube_half_m=float(model.geom_size[gid][0]),
            cube_home=data.qpos[qadr : qadr + 7].copy(),
            bin_lo=np.array([walls["nx"][1][0], walls["ny"][1][1]]),
            bin_hi=np.array([walls["px"][0][0], walls["py"][0][1]]),
            bin_floor_z=float(floor_hi[2]), bin_top_z=float(max(w[1][2] for w in walls.values())),
            table_lo=table_lo[:2].copy(), table_hi=table_hi[:2].copy(), table_z=float(table_hi[2]),
        )

    def cube_p(self, qpos: np.ndarray) -> np.ndarray:
        return np.asarray(qpos[self.cube_qadr : self.cube_qadr + 3], dtype=float)

    def in_bin(self, p_cube: np.ndarray) -> bool:
        """Lying inside the bin: between its walls, below their tops, on (or just above) its floor."""
        inside = bool(np.all(p_cube[:2] > self.bin_lo) and np.all(p_cube[:2] < self.bin_hi))
        return inside and p_cube[2] < min(self.bin_top_z, self.bin_floor_z + 2 * self.cube_half_m)

    def fallen(self, p_cube: np.ndarray) -> bool:
        """Off the table: below its top, or outside its extent and no higher than it."""
        if p_cube[2] < self.table_z - FALLEN_BELOW_TABLE_M:
            return True
        off = bool(np.any(p_cube[:2] < self.table_lo) or np.any(p_cube[:2] > self.table_hi))
        return off and p_cube[2] < self.table_z


def scene_of(scene_xml: str) -> CubeScene | None:
    """The cube task of a scene's MJCF, or None when the scene has none (a user's own)."""
    try:
        return CubeScene.of(mujoco.MjModel.from_xml_string(scene_xml))
    except (KeyError, ValueError):
        return None


def cube_start(scene: CubeScene, seed: int, spread_m: float = SPREAD_M, yaw_deg: float = YAW_DEG) -> np.ndarray:
    """The cube's randomised start (7,) for `seed`: x, y uniform in ±spread around the scene's,
    yaw uniform in ±yaw_deg, resting on the table. Same seed → same pose, on every machine."""
    rng = np.random.default_rng([0x1E5C, int(seed)])
    dx, dy = rng.uniform(-spread_m, spread_m, 2)
    yaw = np.radians(rng.uniform(-yaw_deg, yaw_deg))
    q = scene.cube_home.copy()
    q[0] += dx
    q[1] += dy
    q[3:7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))  # MuJoCo's (w, x, y, z)
    return q


def cube_yaw_rad(pose: np.ndarray) -> float:
    w, x, y, z = pose[3:7]
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def place_cube(model: mujoco.MjModel, data: mujoco.MjData, scene: CubeScene, pose: np.ndarray) -> None:
    """Put the cube at `pose` (7,), at rest, and update the derived quantities."""
    data.qpos[scene.cube_qadr : scene.cube_qadr + 7] = pose
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "cube")
    dadr = int(model.jnt_dofadr[jid])
    data.qvel[dadr : dadr + 6] = 0.0
    mujoco.mj_forward(model, data)


@dataclass(frozen=True)
class Outcome:
    kind: str  # SUCCESS | FAILURE
    t_ns: int  # sim time the verdict was reached
    reason: str


class OutcomeWatch:
    """Feed it the scene state each step (`update`); it returns the outcome once, then None.

    Success: the cube rests in the bin (inside, travelled < REST_TRAVEL_M over REST_S). Failure:
    the cube is off the table, or `time_limit_s` of sim time passed without success.
    """

    def __init__(self, scene: CubeScene, *, time_limit_s: float | None = None, rest_s: float = REST_S) -> None:
        self.scene = scene
        self.time_limit_ns = None if time_limit_s is None else round(time_limit_s * 1e9)
        self.rest_ns = round(rest_s * 1e9)
        self.outcome: Outcome | None = None
        self._rest_from: tuple[int, np.ndarray] | None = None
        self._t0_ns: int | None = None

    def update(self, t_ns: int, qpos: np.ndarray) -> Outcome | None:
        if self.outcome is not None:
            return None
        if self._t0_ns is None:
            self._t0_ns = t_ns
        p = self.scene.cube_p(qpos)
        if self.scene.fallen(p):
            return self._decide(FAILURE, t_ns, f"the cube fell off the table (at z {p[2]:+.3f} m)")
        if self.scene.in_bin(p):
            if self._rest_from is None or np.linalg.norm(p - self._rest_from[1]) > REST_TRAVEL_M:
                self._rest_from = (t_ns, p)
            elif t_ns - self._rest_from[0] >= self.rest_ns:
                return self._decide(SUCCESS, t_ns, "the cube rests in the bin")
        else:
            self._rest_from = None
        if self.time_limit_ns is not None and t_ns - self._t0_ns >= self.time_limit_ns:
            return self._decide(FAILURE, t_ns, f"time limit of {self.time_limit_ns / 1e9:g} s reached")
        return None

    @property
    def success(self) -> bool:
        return self.outcome is not None and self.outcome.kind == SUCCESS

    def _decide(self, kind: str, t_ns: int, reason: str) -> Outcome:
        self.outcome = Outcome(kind, t_ns, reason)
        return self.outcome
