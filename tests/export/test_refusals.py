"""Sessions that cannot be exported without padding are refused with the reason — and nothing is written."""

from __future__ import annotations

import numpy as np
import pytest

from levr_log.errors import UserError
from levr_log.export import EpisodeRefused, ExportRequest, align, export
from levr_log.export.plan import Rules, _isolated_substitutes
from levr_log.log.pb import levr_pb2 as pb

from .conftest import CAMERAS, levr

BASE = dict(cameras=CAMERAS, retarget=True, seconds=1.5)


def _export(tmp_path, sessions, **kw):
    root = tmp_path / "ds"
    return export(ExportRequest(sessions=sessions, repo_id="levr-test/bad", root=root, **kw)), root


def _refused(tmp_path, session, match, **kw):
    with pytest.raises(EpisodeRefused, match=match) as e:
        _export(tmp_path, [session], **kw)
    assert not (tmp_path / "ds").exists() and not (tmp_path / "ds.partial").exists()  # nothing left behind
    return str(e.value)


def test_dropped_camera_frames_are_refused_not_padded(build, tmp_path):
    s = build("dropped", drop_camera_frames=(20, 21), **BASE)
    msg = _refused(tmp_path, s, r"camera overhead has no frame within 20 ms at 2 of \d+ ticks \(first at 0\.6[67] s, worst 3[34] ms\) — refused, not padded")
    assert msg.startswith("dropped.mcap episode 1/1 (0.00–1.50 s)")


def test_an_isolated_dropped_frame_is_filled_and_counted_not_refused(build, tmp_path):
    import json

    s = build("one_drop", drop_camera_frames=(20,), **BASE)
    _, root = _export(tmp_path, [s])
    prov = json.loads((root / "meta" / "levr_provenance.json").read_text())
    filled = {f["feature"]: f["filled_ticks"] for f in prov["episodes"][0]["features"] if f["feature"].startswith("camera")}
    assert filled == {f"camera {c}": 1 for c in CAMERAS}  # the builder drops frame 20 of every camera


def test_frequent_isolated_drops_are_refused(build, tmp_path):
    s = build("many_drops", drop_camera_frames=(10, 20, 30), **BASE)
    _refused(tmp_path, s, r"camera overhead has no frame within 20 ms at 3 of \d+ ticks")


def test_a_camera_at_another_rate_is_misaligned(build, tmp_path):
    s = build("slow_cam", camera_fps=20.0, **{**BASE, "cameras": ("overhead",)})
    # every frame is within 17 ms of a tick, but every third tick would show the previous frame again
    _refused(tmp_path, s, r"camera overhead would repeat a frame at \d+ of \d+ ticks \(first at 0\.07 s\): it runs "
                          r"slower than 30 Hz or dropped frames — refused, not padded")


def test_a_camera_that_stops_early_is_a_truncated_session(build, tmp_path):
    s = build("cam_stops", camera_stop_s=(("wrist", 0.4),), **BASE)
    _refused(tmp_path, s, r"camera wrist ends 1\.1\d s before the episode ends \(limit 1 s; truncated session\?\) — refused")


def test_sparse_hand_state_cannot_be_interpolated(build, tmp_path):
    s = build("sparse_hand", hand_state_hz=10.0, **BASE)
    _refused(tmp_path, s, r"hand state has no samples bracketing it closer than 50 ms")


def test_missing_actions_say_how_to_get_them(build, tmp_path):
    s = build("no_actions", **{**BASE, "retarget": False})
    _refused(tmp_path, s, r"has no /retarget/arm, which the arm action needs \(pass --params or --retargeted, or use --actions commands\)")


def test_tracking_gap_stales_the_actions_beyond_their_tolerance(build, tmp_path):
    # no hand packets (hence no retarget outputs) for 0.5 s: the command in force is older than 250 ms
    s = build("tracking_gap", tracking_gaps=((0.5, 1.0),), **BASE)
    _refused(tmp_path, s, r"arm action has no sample younger than 250 ms at \d+ of \d+ ticks \(first at 0\.7\d s")


def test_skip_invalid_exports_the_rest_and_lists_what_it_left_out(build, tmp_path):
    good = build("good_short", **BASE)
    bad = build("dropped", drop_camera_frames=(20, 21), **BASE)
    result, root = _export(tmp_path, [good, bad], skip_invalid=True)
    assert len(result.episodes) == 1 and result.episodes[0].session == "good_short.mcap"
    assert len(result.refused) == 1 and "dropped.mcap" in result.refused[0]
    assert (root / "meta" / "info.json").exists()


def test_episode_events_split_one_session_into_episodes(build, tmp_path):
    K = pb.SessionEvent
    s = build("two_episodes", extra_events=[(0.1, K.EPISODE_START, ""), (0.7, K.EPISODE_END, ""), (0.75, K.SUCCESS, ""),
                                           (0.9, K.EPISODE_START, ""), (1.4, K.EPISODE_END, "")], **BASE)
    result, _ = _export(tmp_path, [s])
    assert [e.outcome for e in result.episodes] == ["success", ""]
    assert [e.frames for e in result.episodes] == [19, 16]  # 0.1–0.7 s and 0.9–1.4 s on the camera grid


@pytest.mark.slow
def test_cli_refusals_are_one_sentence_and_exit_2(build, tmp_path):
    bad = build("dropped", drop_camera_frames=(20, 21), **BASE)
    good = build("good_short", **BASE)
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(good.read_bytes()[:-5000])
    (tmp_path / "exists").mkdir()
    cases = [
        ([str(bad)], "refused, not padded"),
        ([str(tmp_path / "missing.mcap")], "no such file"),
        ([str(truncated)], "truncated"),
        ([str(good), "--repo-id", "no-slash"], "--repo-id must look like USER/NAME"),
        ([str(good), "--preset", "nope"], "unknown preset 'nope'"),
        ([str(good), "--actions", "guess"], "--actions must be one of retarget, commands"),
        ([str(good), "--root", str(tmp_path / "exists")], "already exists; add --overwrite"),
        ([str(good), "--root", str(tmp_path / "exists"), "--overwrite"], "exists and is not a LeRobot dataset"),
        ([str(good), "--vcodec", "nope"], "video encoding nope"),
        ([str(good), "--params", str(tmp_path / "nope.yaml")], "nope.yaml"),
        ([], "no session files were given"),
    ]
    for args, expected in cases:
        if "--repo-id" not in args:
            args = [*args, "--repo-id", "levr-test/cli"]
        if "--root" not in args:
            args = [*args, "--root", str(tmp_path / "out")]
        res = levr("export", *args)
        assert res.returncode == 2, (args, res.stderr)
        assert expected in res.stderr, (args, res.stderr)
        assert "Traceback" not in res.stderr + res.stdout
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert not (tmp_path / "out").exists() and not (tmp_path / "out.partial").exists()


def test_help_has_examples():
    res = levr("export", "--help")
    assert res.returncode == 0 and "Example: levr export" in res.stdout


def test_sessions_with_different_cameras_cannot_share_a_dataset(build, tmp_path):
    a = build("good_short", **BASE)
    b = build("one_cam", **{**BASE, "cameras": ("overhead",)})
    with pytest.raises(UserError, match="sessions disagree on cameras: good_short.mcap has overhead 320×240, third_person"):
        _export(tmp_path, [a, b])


def _substitutes(frames_ns, n_ticks=100):
    rules = Rules()
    ticks = np.arange(n_ticks, dtype=np.int64) * (align.NS // rules.fps)
    frames = np.asarray(frames_ns, np.int64)
    return _isolated_substitutes(frames, ticks, align.nearest(frames, ticks, rules.camera_tol_ns), rules), ticks


def test_a_missed_frame_that_makes_a_neighbour_serve_two_ticks_is_one_substitute():
    _, ticks = _substitutes([0])
    frames = np.delete(ticks.copy(), 50)
    frames[50] -= 15_000_000  # frame 51 came 15 ms early: it is the nearest one for ticks 50 and 51
    sub, _ = _substitutes(frames)
    assert np.flatnonzero(sub).tolist() == [51]
    on_time, _ = _substitutes(ticks)
    assert not on_time.any()


def test_substitutes_beyond_five_percent_or_in_a_row_are_not_allowed():
    _, ticks = _substitutes([0])
    many = np.delete(ticks, np.arange(5, 100, 14))  # 7 isolated drops in 100 ticks
    assert not _substitutes(many)[0].any()
    few = np.delete(ticks, [20, 60])
    assert _substitutes(few)[0].sum() == 2
    in_a_row = np.delete(ticks, [40, 41])
    assert not _substitutes(in_a_row)[0].any()
