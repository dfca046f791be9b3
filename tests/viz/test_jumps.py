"""Arm actions a robot cannot follow are flagged where a lab looks: `levr retarget`'s summary,
`levr info` and `levr report` (a `check` verdict naming how many, how far and when, and the plot)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from levr_log.retarget.jumps import find_jumps
from levr_log.retarget.params import load_params
from levr_log.retarget.session import retarget_session
from levr_log.viz.data import load_session
from levr_log.viz.metrics import session_metrics
from tests.fixtures.sessions import build_session

V_MAX = np.array([1.5, 1.5, 1.8, 1.8, 2.0, 2.0, 2.0])


def test_a_smooth_path_has_no_jumps_and_a_branch_flip_is_one():
    t = np.arange(200) * 14_285_714
    q = np.outer(np.sin(np.arange(200) / 30.0), 0.5 * np.ones(7))  # ≤ 0.5/30 rad/frame · 70 = 1.2 rad/s
    assert find_jumps(t, q, V_MAX).frames == 0
    q[120:, 2] += 0.8  # the elbow swaps at frame 120
    j = find_jumps(t, q, V_MAX)
    assert j.frames == 1 and j.times_ns.tolist() == [t[120]] and j.worst_joint == 2
    assert j.max_step_rad == pytest.approx(0.8, abs=0.02)
    assert "1 of 199 arm steps jump" in j.sentence(tuple(f"j{i}" for i in range(7)), 0) and "j2" in j.sentence(
        tuple(f"j{i}" for i in range(7)), 0)


def test_equal_times_carry_no_velocity_and_short_input_is_no_jump():
    t = np.array([0, 0, 10_000_000], np.int64)
    q = np.array([[0.0] * 7, [1.0] * 7, [1.0] * 7])
    assert find_jumps(t, q, V_MAX).steps == 1
    assert find_jumps(t[:1], q[:1], V_MAX).frames == 0


@pytest.fixture(scope="module")
def retargeted(tmp_path_factory):
    """The stand-in's pick_cube motion retargeted with the recorded reference set and with the default."""
    d = tmp_path_factory.mktemp("jumps")
    session = build_session(d / "s.mcap", motion="pick_cube", seed=1000, seconds=6.0, hands=("left", "right"))
    out = {}
    for name in ("xhand_franka", "xhand_franka_v3"):
        out[name] = retarget_session(session, load_params(name), d / f"{name}.mcap")
    return session, out


def test_report_gives_a_session_with_jumps_a_check_verdict_that_names_them(retargeted):
    session, out = retargeted
    ref = session_metrics(load_session([session, out["xhand_franka"].output]))
    [c] = [c for c in ref.checks if c.name.endswith("arm jumps")]
    assert c.status == "warn" and ref.verdict == "check"
    assert "jump over the velocity limit" in c.value and " s" in c.value  # how many, how far, when
    ok = session_metrics(load_session([session, out["xhand_franka_v3"].output]))
    [c] = [c for c in ok.checks if c.name.endswith("arm jumps")]
    assert c.status == "ok" and c.value.startswith("no arm step")


def test_retarget_summary_and_info_say_it_too(retargeted, tmp_path):
    _, out = retargeted
    assert out["xhand_franka"].metrics.arm_jump_frames > 0
    assert out["xhand_franka_v3"].metrics.arm_jump_frames == 0
    assert out["xhand_franka"].metrics.arm_step_rad_max > 0.2 > out["xhand_franka_v3"].metrics.arm_step_rad_max
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "info", "--json", str(out["xhand_franka"].output)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "jump over the velocity limit" in json.loads(r.stdout)["arm_actions"]
