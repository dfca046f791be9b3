"""A sim session whose simulator ran late (1 s of sim time per 1.3 s of host time): the export puts
its grid on simulated time, has a rendered frame for every tick of every camera, and pairs each
frame with the robot state and the action of the same instant."""

from __future__ import annotations

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from levr_log.export import ExportRequest, export
from levr_log.export.provenance import read_provenance
from levr_log.export.streams import load_session
from levr_log.log import LogFile, topics
from levr_log.render import SceneRenderer, load_scene, scene_views
from levr_log.render.session import session_scene
from tests.fixtures.sessions import SessionSpec, arm_q, build_session

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def late(tmp_path_factory):
    d = tmp_path_factory.mktemp("late")
    return build_session(d / "late.mcap", SessionSpec(seconds=2.0, sim=True, sim_slowdown=1.3, retarget=True))


@pytest.fixture(scope="module")
def exported(late, tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "late"
    result = export(ExportRequest([late], repo_id="local/late", root=root))  # rendered on the fly
    return result, root


def test_every_tick_of_every_camera_has_its_frame(late, exported):
    result, root = exported
    s = load_session(late)
    sim_ns, host_ns = s.sim.frames(30.0)
    ep = read_provenance(root)["episodes"][0]
    cams = [f for f in ep["features"] if f["feature"].startswith("camera ")]
    assert len(cams) == 3 and all(f["bad_ticks"] == 0 and f["filled_ticks"] == 0 and f["worst_ms"] == 0.0 for f in cams)
    assert result.frames == ep["frames"] >= 40  # 2 s of host time is 1.5 s of sim time
    # The ticks are the sim's instants: the first one and every one after it.
    at = int(np.searchsorted(host_ns, ep["t0_ns"]))
    assert host_ns[at] == ep["t0_ns"]
    ds = LeRobotDataset("local/late", root=root, video_backend="pyav")
    assert len(ds) == ep["frames"]
    assert np.allclose([float(ds[k]["timestamp"]) for k in (0, 10, 20)], [0, 10 / 30, 20 / 30])


def test_frame_state_and_action_are_of_the_same_instant(late, exported):
    """The state and the picture are of the sim instant; the action is the one sent by then."""
    _, root = exported
    s = load_session(late)
    sim_ns, host_ns = s.sim.frames(30.0)
    ep = read_provenance(root)["episodes"][0]
    k0 = int(np.searchsorted(host_ns, ep["t0_ns"]))
    ds = LeRobotDataset("local/late", root=root, video_backend="pyav")
    views = scene_views()
    with LogFile(late) as lf:
        renderer = SceneRenderer(load_scene(session_scene(lf), views), views)
        states = {m.msg.sim_time_ns: np.asarray(m.msg.qpos) for m in lf.messages([topics.SIM_STATE])}
    psnr = []
    try:
        for k in range(0, ep["frames"], 9):
            item = ds[k]
            t_host_s = (host_ns[k0 + k] - host_ns[0]) / 1e9
            # robot state: where the commands of that host instant put the arm (the fixture's truth)
            state = item["observation.state"].numpy()[:7]
            assert np.allclose(state, arm_q(t_host_s), atol=1e-5)
            action = item["action"].numpy()[:7]
            assert np.abs(action - arm_q(t_host_s)).max() < 0.01  # actions come at 70 Hz: ≤ 1 frame older
            fresh = renderer.render(states[int(sim_ns[k0 + k])])
            for v in views:
                got = (item[f"observation.images.{v.name}"].numpy().transpose(1, 2, 0) * 255).round()
                err = got - fresh[v.name].astype(np.float64)
                psnr.append(10 * np.log10(255**2 / np.mean(err**2)))
    finally:
        renderer.close()
    print(f"decoded video vs a fresh re-render: PSNR min {min(psnr):.1f} dB, median {np.median(psnr):.1f} dB")
    assert min(psnr) > 30.0


def test_a_host_time_grid_would_have_refused_this_session(late):
    """What the sim grid fixes: on host time, frames 43 ms apart serve two ticks of a 33 ms grid."""
    from levr_log.export.episodes import windows
    from levr_log.export.plan import EpisodeRefused, Rules, plan_episode
    from levr_log.render.session import render_session

    out = late.with_name("late.cameras.mcap")
    render_session(late, None, out)
    s = load_session(late, [out])
    s.sim = None
    w = windows(s.events, s.start_ns, s.end_ns)[0]
    with pytest.raises(EpisodeRefused, match="camera"):
        plan_episode(s, w, Rules(), label="episode 1/1")


def test_state_only_export_with_the_cube_pose_renders_nothing_and_matches_the_sim(late, tmp_path):
    root = tmp_path / "state"
    result = export(ExportRequest([late], repo_id="local/state", root=root, state_only=True, environment_state=True))
    ds = LeRobotDataset("local/state", root=root)
    assert not [k for k, f in ds.meta.features.items() if f["dtype"] in ("video", "image")]
    assert ds.meta.features["observation.environment_state"]["names"] == [
        "cube.x", "cube.y", "cube.z", "cube.qw", "cube.qx", "cube.qy", "cube.qz"]
    assert not list(root.rglob("*.mp4")) and len(ds) == result.frames
    # Each frame holds the cube's pose at its own sim instant (the fixture's cube slides along x).
    s = load_session(late)
    sim_ns, host_ns = s.sim.frames(30.0)
    k0 = int(np.searchsorted(host_ns, read_provenance(root)["episodes"][0]["t0_ns"]))
    with LogFile(late) as lf:
        from levr_log.robot.backends.sim.task import scene_of

        qadr = scene_of(session_scene(lf)).cube_qadr
        states = {m.msg.sim_time_ns: np.asarray(m.msg.qpos) for m in lf.messages([topics.SIM_STATE])}
    env = np.stack([ds[k]["observation.environment_state"].numpy() for k in range(0, len(ds), 7)])
    want = np.stack([states[int(sim_ns[k0 + k])][qadr : qadr + 7] for k in range(0, len(ds), 7)]).astype(np.float32)
    assert np.array_equal(env, want) and np.ptp(env[:, 0]) > 0.01


def test_environment_state_of_a_session_without_a_sim_is_one_sentence(tmp_path):
    from levr_log.errors import UserError

    real = build_session(tmp_path / "real.mcap", SessionSpec(seconds=1.0, retarget=True))
    with pytest.raises(UserError, match="not a sim session") as e:
        export(ExportRequest([real], repo_id="local/x", root=tmp_path / "x", environment_state=True))
    assert "\n" not in str(e.value) and not (tmp_path / "x").exists() and not (tmp_path / "x.partial").exists()
