"""Offline retargeting: derived files, determinism, provenance, parameter comparison, `levr retarget`."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from levr_log.log import LogFile, SessionReader, SessionWriter, topics
from levr_log.log.metadata import DERIVED_METADATA, file_sha256
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import load_params, parse_params, read_derived, retarget_many, retarget_session
from levr_log.retarget.session import PARAMS_ATTACHMENT, Job, RetargetInputError, plan
from tests.fixtures.sessions import build_session


def levr(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "levr_log.cli", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("sessions")
    cube = build_session(d / "cube.mcap", seconds=4.0, hands=("right", "left"), arm_state_hz=200, hand_state_hz=0)
    pinch = build_session(d / "pinch.mcap", seconds=4.0, motion="pinch_cycle", arm_state_hz=0, hand_state_hz=0)
    return cube, pinch


def _outputs(path: Path):
    with SessionReader([path]) as r:
        return [(m.topic, m.log_time_ns, m.msg) for m in r.messages()]


def test_two_runs_are_byte_identical_and_name_their_source(sessions, tmp_path):
    cube, _ = sessions
    p = load_params()
    a = retarget_session(cube, p, tmp_path / "a.mcap")
    b = retarget_session(cube, p, tmp_path / "b.mcap")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    assert a.metrics.frames == 280 and a.metrics.ms_per_frame > 0  # timing is measured...
    with LogFile(a.output) as f:
        meta = f.metadata()[DERIVED_METADATA]
        attached = parse_params(f.attachment(PARAMS_ATTACHMENT).decode())
    assert meta["source_sha256"] == file_sha256(cube) and meta["source_file"] == "cube.mcap"
    assert meta["params_hash"] == p.hash == attached.hash
    assert attached == p
    outs = _outputs(a.output)
    assert all(m.compute_ns == 0 for _, _, m in outs)  # ...but kept out of the file
    # outputs sit at the log times of the tracking frames they came from
    with SessionReader([cube]) as r:
        hand_times = [m.log_time_ns for m in r.messages([topics.VR_RIGHT_HAND])]
    assert [t for topic, t, _ in outs if topic == topics.RETARGET_ARM] == hand_times
    assert all(m.source_log_time_ns == t for _, t, m in outs)
    # and merge with the session on one timeline
    with SessionReader([cube, a.output]) as r:
        merged = [m.log_time_ns for m in r.messages()]
    assert merged == sorted(merged)
    assert b.metrics.frames == a.metrics.frames


def test_metrics_read_back_from_the_file_match_the_run(sessions, tmp_path):
    cube, _ = sessions
    r = retarget_session(cube, load_params(), tmp_path / "d.mcap")
    meta, m = read_derived(r.output)
    assert meta["params_name"] == "xhand_franka_v3"  # the default set
    got, want = vars(m).copy(), vars(r.metrics).copy()
    got.pop("ms_per_frame")
    want.pop("ms_per_frame")
    assert got == want


def test_different_parameters_give_different_outputs_and_the_metrics_say_how(sessions, tmp_path):
    _, pinch = sessions
    ref = retarget_session(pinch, load_params("xhand_franka"), tmp_path / "ref.mcap")
    smooth = retarget_session(pinch, load_params("xhand_franka_smooth"), tmp_path / "smooth.mcap")
    assert ref.output.read_bytes() != smooth.output.read_bytes()
    q_ref = np.array([m.position for t, _, m in _outputs(ref.output) if t == topics.RETARGET_HAND])
    q_smooth = np.array([m.position for t, _, m in _outputs(smooth.output) if t == topics.RETARGET_HAND])
    assert np.abs(q_ref - q_smooth).max() > 0.05
    # the smooth set filters harder: its hand trajectory is calmer, at the price of tracking lag
    assert smooth.metrics.hand_jerk_peak < 0.7 * ref.metrics.hand_jerk_peak
    assert smooth.metrics.hand_velocity_peak < ref.metrics.hand_velocity_peak
    assert ref.metrics.pinch_error_mm_mean < smooth.metrics.pinch_error_mm_mean


def test_parallel_workers_write_the_same_bytes(sessions, tmp_path):
    cube, pinch = sessions
    p = load_params()
    serial = retarget_many([Job(s, p, tmp_path / f"serial-{s.name}") for s in (cube, pinch)], workers=1)
    parallel = retarget_many([Job(s, p, tmp_path / f"parallel-{s.name}") for s in (cube, pinch)], workers=2)
    for a, b in zip(serial, parallel, strict=True):
        assert a.output.read_bytes() == b.output.read_bytes()
        assert a.metrics.frames == b.metrics.frames


def test_a_failure_leaves_no_output_and_the_source_untouched(sessions, tmp_path, monkeypatch):
    cube, _ = sessions
    before = file_sha256(cube)
    from levr_log.retarget import pipeline

    calls = {"n": 0}
    real = pipeline.RetargetPipeline.step

    def failing(self, *a):
        calls["n"] += 1
        if calls["n"] > 100:
            raise RuntimeError("boom")
        return real(self, *a)

    monkeypatch.setattr(pipeline.RetargetPipeline, "step", failing)
    with pytest.raises(RuntimeError):
        retarget_session(cube, load_params(), tmp_path / "out.mcap")
    assert list(tmp_path.iterdir()) == []
    assert file_sha256(cube) == before
    with pytest.raises(RetargetInputError, match="refusing to overwrite"):
        retarget_session(cube, load_params(), cube)


def test_sessions_without_the_hand_topic_are_refused_before_anything_is_written(sessions, tmp_path):
    cube, _ = sessions
    empty = tmp_path / "no_hands.mcap"
    with SessionWriter(empty, live=False) as w:
        w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.SESSION_START), 1)
    with pytest.raises(RetargetInputError, match="has no /vr/right_hand messages to retarget"):
        plan([cube, empty], [load_params()], tmp_path / "out")
    assert not any((tmp_path / "out").iterdir())
    left_only = build_session(tmp_path / "left.mcap", seconds=0.5, hands=("left",), arm_state_hz=0, hand_state_hz=0)
    with pytest.raises(RetargetInputError, match="set `side: left`"):
        plan([left_only], [load_params()])
    # ...and with `side: left` the same session retargets
    jobs, total = plan([left_only], [parse_params("version: 1\nname: left\nside: left\n")], tmp_path / "out")
    assert total == 35 and retarget_many(jobs)[0].metrics.frames == 35


# -- the command ---------------------------------------------------------------------------------------

def test_cli_writes_derived_files_and_a_summary(sessions, tmp_path):
    cube, pinch = sessions
    res = levr("retarget", str(cube), str(pinch), "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "cube.retarget.mcap").is_file() and (tmp_path / "pinch.retarget.mcap").is_file()
    for needle in ("retargeting with xhand_franka", "fingertip error mean (mm)", "q7 branch switches", "overall",
                   "hand jerk peak", "compute ms / frame", "holds by reason"):
        assert needle in res.stdout
    # derived files are rejected as inputs, with a sentence that says why
    again = levr("retarget", str(tmp_path / "cube.retarget.mcap"))
    assert again.returncode == 2
    assert "is a derived file" in again.stderr and "Traceback" not in again.stderr


def test_cli_compares_two_parameter_sets(sessions, tmp_path):
    _, pinch = sessions
    res = levr("retarget", str(pinch), "--compare", "xhand_franka", "xhand_franka_smooth", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert "A xhand_franka" in res.stdout and "B xhand_franka_smooth" in res.stdout and "B − A" in res.stdout
    assert "B better" in res.stdout and "A better" in res.stdout
    assert {p.name for p in tmp_path.glob("*.mcap")} == {
        "pinch.retarget.xhand_franka.mcap", "pinch.retarget.xhand_franka_smooth.mcap"}


@pytest.mark.parametrize(
    "args,expected",
    [
        (["--params", "{bad}"], "unknown key 'hand.filter'"),
        (["--params", "nope.yaml"], "no such parameter file"),
        (["--params", "xhand_franka", "--compare", "xhand_franka", "xhand_franka_smooth"], "either --params or --compare"),
        (["--compare", "xhand_franka", "xhand_franka"], "both parameter sets are named 'xhand_franka'"),
    ],
)
def test_cli_bad_parameters_give_one_sentence(sessions, tmp_path, args, expected):
    cube, _ = sessions
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nname: bad\nhand:\n  filter: 0.5\n")
    args = [str(bad) if a == "{bad}" else a for a in args]
    res = levr("retarget", str(cube), "--out", str(tmp_path / "out"), *args, cwd=tmp_path)
    assert res.returncode == 2
    assert expected in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_cli_missing_and_handless_sessions(tmp_path):
    empty = tmp_path / "no_hands.mcap"
    with SessionWriter(empty, live=False) as w:
        w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.SESSION_START), 1)
    for path, expected in ((tmp_path / "missing.mcap", "no such file"),
                           (empty, "has no /vr/right_hand messages to retarget (it holds no hand tracking at all)")):
        res = levr("retarget", str(path))
        assert res.returncode == 2
        assert expected in res.stderr and "Traceback" not in res.stderr


def test_cli_help_has_an_example():
    res = levr("retarget", "--help")
    assert res.returncode == 0
    assert "Example: levr retarget" in res.stdout


def test_outputs_are_named_per_embodiment_and_parameter_set(sessions, tmp_path):
    from levr_log.embodiment import load_embodiment

    cube, _ = sessions
    ur5 = load_embodiment("ur5_allegro")
    cases = [
        (None, None, "cube.retarget.mcap"),  # its own robot, its own parameters
        ([load_params("xhand_franka_smooth")], None, "cube.retarget.xhand_franka_smooth.mcap"),
        (None, ur5, "cube.retarget.ur5_allegro.mcap"),  # the UR5's own set (default)
        ([load_params("so101")], ur5, "cube.retarget.ur5_allegro.so101.mcap"),
    ]
    names = set()
    for sets, robot, expected in cases:
        jobs, _ = plan([cube], sets, tmp_path, robot)
        assert [j.output.name for j in jobs] == [expected]
        names.add(expected)
    assert len(names) == len(cases)  # one session holds them all, none overwriting another
