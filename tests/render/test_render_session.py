"""`levr render`: frames drawn from the logged sim state, on simulated time, deterministic bytes,
and pixels that agree with the state they were drawn from."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from levr_log.errors import UserError
from levr_log.export.streams import load_session
from levr_log.log import LogFile, topics
from levr_log.log.images import decode_image
from levr_log.log.metadata import DERIVED_METADATA
from levr_log.render import SceneRenderer, View, load_scene, project, render_session
from levr_log.render.session import session_scene
from tests.fixtures.sessions import SessionSpec, build_session, sim_cube_xy


def _frames(path, camera):
    with LogFile(path) as lf:
        return [(m.log_time_ns, m.publish_time_ns, decode_image(m.msg))
                for m in lf.messages([topics.camera_image(camera)])]


def test_same_session_same_bytes_and_one_frame_per_instant_of_sim_time(late_sim_session, tmp_path):
    a = render_session(late_sim_session, None, tmp_path / "a.mcap")
    b = render_session(late_sim_session, None, tmp_path / "b.mcap")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    assert [v.name for v in a.views] == ["overhead", "third_person", "wrist"] and a.skipped == 0 == a.interpolated
    sim = load_session(late_sim_session).sim
    _, host = sim.frames(30.0)
    for cam in ("overhead", "third_person", "wrist"):
        got = _frames(a.output, cam)
        assert [t for t, _, _ in got] == host.tolist() == [p for _, p, _ in got]
    # The sim ran at 1/1.3 of real time: frames 1/30 s apart in sim time are ~43 ms apart on the host.
    assert 42e6 < np.median(np.diff(host)) < 45e6
    with LogFile(a.output) as lf:
        meta = lf.metadata()[DERIVED_METADATA]
    assert meta["kind"] == "cameras" and json.loads(meta["frames"])["wrist"] == host.size
    assert b.frames == a.frames


def _orange(rgb):
    """The cube's colour (1, 0.42, 0) under any of the scene's lights; the table (wood) keeps its blue."""
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return (r > 120) & (b < 80) & (r - b > 100) & (g < r - 30)


def test_the_cube_from_the_state_lands_on_the_cube_in_the_image(late_sim_session, tmp_path):
    views = [View("top", camera="overhead"),
             View("side", eye=(1.1, 0.7, 0.6), target=(0.45, 0.1, 0.0), fovy_deg=40, width=400, height=300, fps=15)]
    r = render_session(late_sim_session, views, tmp_path / "c.mcap")
    assert r.frames["side"] < r.frames["top"] and r.frames["side"] >= 0.45 * r.frames["top"]
    with LogFile(late_sim_session) as lf:
        renderer = SceneRenderer(load_scene(session_scene(lf), views), views)
    sim = load_session(late_sim_session).sim
    host_to_sim = dict(zip(sim.host_ns.tolist(), sim.sim_ns.tolist(), strict=True))
    try:
        for v in views:
            frames = _frames(r.output, v.name)
            assert frames[0][2].shape == (v.height, v.width, 3)
            K = np.array(renderer.calibration(v).K).reshape(3, 3)
            for log_ns, _, img in frames[:: max(1, len(frames) // 5)]:
                t_sim = host_to_sim[log_ns] / 1e9
                renderer.set_state(renderer.data.qpos)  # the camera pose does not move (world cameras)
                R, p = renderer.camera_pose(v)
                u, w = project(K, R, p, np.array([[*sim_cube_xy(t_sim), 0.025]]))[0]
                patch = img[int(w) - 2:int(w) + 3, int(u) - 2:int(u) + 3]
                assert _orange(patch).mean() > 0.8, (v.name, t_sim, u, w)
                # ... and not a few centimetres off: the cube is small in the image
                u2, w2 = project(K, R, p, np.array([[sim_cube_xy(t_sim)[0] + 0.08, 0.12, 0.025]]))[0]
                assert not _orange(img[int(w2) - 1:int(w2) + 2, int(u2) - 1:int(u2) + 2]).any()
    finally:
        renderer.close()


def test_holes_in_the_sim_state_are_bridged_or_left_out(tmp_path):
    short = build_session(tmp_path / "short.mcap", SessionSpec(seconds=1.0, sim=True, sim_drop_ticks=((300, 330),)))
    r = render_session(short, [View("top", camera="overhead")], tmp_path / "s.cameras.mcap")
    assert r.interpolated == 1 and r.skipped == 0 and r.frames["top"] == 30
    holey = build_session(tmp_path / "holey.mcap", SessionSpec(seconds=1.0, sim=True, sim_drop_ticks=((300, 500),)))
    r = render_session(holey, [View("top", camera="overhead")], tmp_path / "h.cameras.mcap")
    assert r.skipped == 6 and r.frames["top"] == 24 and any("left out" in n for n in r.notes)


def test_a_session_without_sim_state_is_refused_in_one_sentence(tmp_path):
    plain = build_session(tmp_path / "plain.mcap", SessionSpec(seconds=0.5))
    with pytest.raises(UserError, match="no /sim/state"):
        render_session(plain)
    res = subprocess.run([sys.executable, "-m", "levr_log.cli", "render", str(plain)], capture_output=True, text=True)
    assert res.returncode != 0 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    res = subprocess.run([sys.executable, "-m", "levr_log.cli", "render", str(plain), "--camera", "x=ceiling@1x1"],
                         capture_output=True, text=True)
    assert res.returncode != 0 and "Traceback" not in res.stderr
