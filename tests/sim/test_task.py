"""The orange-cube task on real MuJoCo scenes: start randomisation and the success detector."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from levr_log.embodiment import builtin_names
from levr_log.robot.backends.sim import SimBackend, SimConfig
from levr_log.robot.backends.sim.task import REST_S, SPREAD_M, YAW_DEG, cube_yaw_rad
from levr_log.sim import FAILURE, SUCCESS, CubeScene, OutcomeWatch, cube_start, place_cube


@pytest.fixture(scope="module")
def sim() -> SimBackend:
    b = SimBackend(SimConfig())
    b.start()
    return b


def _run(b: SimBackend, pose: np.ndarray, seconds: float, watch: OutcomeWatch, qvel: np.ndarray | None = None):
    """Free physics (the arm held at home) from the cube at `pose`, feeding the watch each step."""
    m, d = b.model, b.data
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    scene = b.cube_scene()
    place_cube(m, d, scene, pose)
    if qvel is not None:
        dadr = m.joint("cube").dofadr[0]
        d.qvel[dadr : dadr + 6] = qvel
    for _ in range(round(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
        out = watch.update(round(d.time * 1e9), d.qpos)
        if out is not None:
            return out
    return None


def _in_bin(scene: CubeScene) -> np.ndarray:
    pose = scene.cube_home.copy()
    pose[:2] = (scene.bin_lo + scene.bin_hi) / 2
    pose[2] = scene.bin_floor_z + scene.cube_half_m + 0.002
    return pose


def test_cube_dropped_into_the_bin_succeeds_once_at_rest(sim):
    scene = sim.cube_scene()
    pose = _in_bin(scene)
    pose[2] += 0.06  # released above the bin: it falls, bounces, settles
    watch = OutcomeWatch(scene, time_limit_s=5.0)
    out = _run(sim, pose, 3.0, watch)
    assert out is not None and out.kind == SUCCESS, out
    # Not before it has rested REST_S: the fall alone takes ~0.1 s.
    assert out.t_ns >= REST_S * 1e9
    assert watch.update(out.t_ns + 1_000_000, sim.data.qpos) is None  # decided once


def test_cube_left_on_the_table_fails_at_the_time_limit_only(sim):
    scene = sim.cube_scene()
    watch = OutcomeWatch(scene, time_limit_s=1.5)
    out = _run(sim, scene.cube_home, 3.0, watch)
    assert out is not None and out.kind == FAILURE and "time limit" in out.reason
    assert abs(out.t_ns - 1.5e9) <= 2e6
    assert OutcomeWatch(scene).update(0, sim.data.qpos) is None  # no limit: no verdict on a resting cube


def test_cube_on_a_bin_wall_is_not_in_the_bin(sim):
    scene = sim.cube_scene()
    pose = _in_bin(scene)
    pose[0] = scene.bin_hi[0] + 0.003  # centred over the +x wall, resting on it
    pose[2] = scene.bin_top_z + scene.cube_half_m
    assert not scene.in_bin(pose[:3])
    held_above = _in_bin(scene)
    held_above[2] = scene.bin_top_z + 0.03  # held high over the bin by the hand: not resting in it
    assert not scene.in_bin(held_above[:3])


def test_cube_knocked_off_the_table_fails(sim):
    scene = sim.cube_scene()
    pose = scene.cube_home.copy()
    pose[1] = scene.table_hi[1] - 0.03  # near the table's +y edge ...
    watch = OutcomeWatch(scene, time_limit_s=10.0)
    out = _run(sim, pose, 3.0, watch, qvel=np.array([0.0, 1.5, 0.5, 0.0, 0.0, 0.0]))  # ... and knocked over it
    assert out is not None and out.kind == FAILURE and "fell off" in out.reason
    assert out.t_ns < 2e9


def test_start_randomisation_is_seeded_bounded_and_varied(sim):
    scene = sim.cube_scene()
    poses = [cube_start(scene, s) for s in range(50)]
    assert np.array_equal(cube_start(scene, 7), poses[7])  # same seed, same pose
    d = np.array([p[:2] - scene.cube_home[:2] for p in poses])
    assert np.abs(d).max() <= SPREAD_M and np.abs(d).max() > 0.6 * SPREAD_M
    yaws = np.degrees([cube_yaw_rad(p) for p in poses])
    assert np.abs(yaws).max() <= YAW_DEG + 1e-9 and np.ptp(yaws) > YAW_DEG
    assert all(p[2] == scene.cube_home[2] for p in poses)  # resting on the table
    assert np.allclose([np.linalg.norm(p[3:]) for p in poses], 1.0)


def test_a_seeded_sim_backend_starts_with_that_cube_and_it_stays_put():
    b = SimBackend(SimConfig(cube_seed=3))
    b.start()
    scene = b.cube_scene()
    start = cube_start(scene, 3)
    assert np.allclose(b.data.qpos[scene.cube_qadr : scene.cube_qadr + 7], start)
    for _ in range(500):
        b.step()
    assert np.linalg.norm(scene.cube_p(b.data.qpos) - start[:3]) < 1e-3  # placed at rest, not dropped


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_scene_has_the_task(name):
    b = SimBackend(SimConfig(embodiment=name))
    scene = b.cube_scene()
    assert np.all(scene.bin_lo < scene.bin_hi) and scene.bin_floor_z < scene.bin_top_z
    assert np.all(scene.table_lo < scene.cube_home[:2]) and np.all(scene.cube_home[:2] < scene.table_hi)
    assert not scene.in_bin(scene.cube_home[:3]) and not scene.fallen(scene.cube_home[:3])
    assert scene.in_bin(_in_bin(scene)[:3])
