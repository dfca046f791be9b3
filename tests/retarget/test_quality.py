"""Retargeting quality beyond DexPilot (levr_log/retarget/ee/hand/quality.py, xhand_franka_v2):
filters and limits as properties, pinch closure on the XHand model, per-operator calibration, and
the whole pipeline on synthetic operators with noise and glitches."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from levr_log.embodiment import load_embodiment
from levr_log.log import LogFile, topics
from levr_log.retarget import RetargetPipeline, load_params, retarget_session
from levr_log.retarget.calibrate import calibrate, robot_finger_lengths
from levr_log.retarget.ee.hand.kinematics import HandKinematics
from levr_log.retarget.ee.hand.quality import OneEuro, close_pinches
from levr_log.retarget.limiter import RateLimiter
from levr_log.retarget.metrics import MetricsAccumulator
from tests.fixtures.operators import CALIBRATION_WINDOW_S, write_session

LEVR = [sys.executable, "-m", "levr_log.cli"]
XHAND = load_embodiment("franka_xhand")


def retarget(session, params, robot=XHAND):
    pipe = RetargetPipeline(params, robot)
    acc = MetricsAccumulator(robot.ee_limits.v_max)
    with LogFile(session) as f:
        for m in f.messages([topics.VR_RIGHT_HAND]):
            out = dict(pipe.step(m.topic, m.msg, m.log_time_ns))
            acc.add(out[topics.RETARGET_ARM], out[topics.RETARGET_HAND])
    return acc.finish()


@pytest.fixture(scope="module")
def operators(tmp_path_factory):
    d = tmp_path_factory.mktemp("operators")
    return {s: write_session(d / f"hand_{s}.mcap", s, seed=k) for k, s in enumerate((0.85, 1.0, 1.15))}


# -- the pieces, as properties ---------------------------------------------------------------------
@settings(max_examples=60)
@given(st.lists(st.floats(-3, 3), min_size=2, max_size=40), st.floats(0.005, 0.05))
def test_one_euro_stays_within_what_it_was_given(xs, dt):
    f = OneEuro(1.5, 0.4, 5.0)
    out = [float(f(np.array([x]), k * dt)[0]) for k, x in enumerate(xs)]
    # Each output is a convex combination of the previous output and the input: never outside them.
    assert all(min(xs[: k + 1]) - 1e-12 <= y <= max(xs[: k + 1]) + 1e-12 for k, y in enumerate(out))


def test_one_euro_lags_less_than_the_ema_when_moving_and_smooths_as_much_when_still():
    t = np.arange(200) / 70.0
    ramp = np.where(t < 1.0, 0.0, 3.0 * (t - 1.0))  # 3 rad/s from t = 1 s
    f, ema, e = OneEuro(2.0, 10.0, 5.0), None, []
    out = []
    for k, x in enumerate(ramp):
        out.append(f(np.array([x]), t[k])[0])
        ema = x if ema is None else 0.6 * x + 0.4 * ema
        e.append(ema)
    lag_one_euro = ramp[-1] - out[-1]
    lag_ema = ramp[-1] - e[-1]
    assert lag_one_euro < lag_ema  # at speed, the cut-off rises
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 0.01, 300)
    f = OneEuro(2.0, 10.0, 5.0)
    still = np.array([f(np.array([x]), k / 70.0)[0] for k, x in enumerate(noise)])
    assert still[50:].std() < 0.5 * noise.std()  # jitter of a still hand mostly removed


@settings(max_examples=60)
@given(st.lists(st.floats(-2, 2), min_size=3, max_size=60), st.floats(0.005, 0.03))
def test_rate_limiter_keeps_velocity_and_acceleration(xs, dt):
    v_max, a_max = np.array([4.0]), np.array([60.0])
    lim = RateLimiter(v_max, a_max)
    q = np.array([lim(np.array([x]), k * dt)[0] for k, x in enumerate(xs)])
    v = np.diff(q) / dt
    assert (np.abs(v) <= v_max[0] * (1 + 1e-9)).all()
    assert (np.abs(np.diff(np.concatenate([[0.0], v]))) <= a_max[0] * dt * (1 + 1e-9)).all()


def test_rate_limiter_reaches_a_target_without_overshoot():
    lim = RateLimiter(np.array([2.0]), np.array([20.0]))
    q = [lim(np.array([0.0 if k == 0 else 1.0]), k / 70.0)[0] for k in range(200)]
    assert max(q) <= 1.0 + 1e-9 and abs(q[-1] - 1.0) < 1e-6


def test_the_little_finger_pinch_closes_only_with_the_closure_stage(operators):
    """DexPilot leaves the XHand's thumb ~11 mm from its (33 % longer) little finger; closing the
    pair reaches it, and the other pairs stay as closed as before."""
    import yaml

    from levr_log.retarget.params import parse_params

    v2 = load_params("xhand_franka_v2")
    data = v2.model_dump(mode="json")
    data["hand"]["pinch_closure"], data["name"] = None, "no_closure"
    without = parse_params(yaml.safe_dump(data))
    per = {}
    for p in (without, v2):
        pipe, d = RetargetPipeline(p, XHAND), [[] for _ in range(4)]
        with LogFile(operators[1.0]) as f:
            for m in f.messages([topics.VR_RIGHT_HAND]):
                h = dict(pipe.step(m.topic, m.msg, m.log_time_ns))[topics.RETARGET_HAND]
                for k, (dist, on) in enumerate(zip(h.pinch_distance_mm, h.pinched, strict=True)):
                    if on:
                        d[k].append(dist)
        per[p.name] = [float(np.median(x)) for x in d]
    assert per["no_closure"][3] > 8.0 and per["xhand_franka_v2"][3] <= 5.0
    assert all(a <= b + 0.5 for a, b in zip(per["xhand_franka_v2"][:3], per["no_closure"][:3], strict=True))


def test_close_pinches_closes_the_pair_and_leaves_the_other_fingers():
    model = HandKinematics(XHAND, XHAND.hand.targets.tips)
    q = 0.5 * (model.lower + model.upper)
    gap0 = np.linalg.norm(model.tips(q)[0] - model.tips(q)[1])
    pinched = np.array([True, False, False, False])
    q2 = close_pinches(q, pinched, model.tips_and_jacobians, model.lower, model.upper, 6, 1e-5)
    P = model.tips(q2)
    assert np.linalg.norm(P[0] - P[1]) < 0.2 * gap0
    # Only the thumb's and the index's joints moved; the middle, ring and little tips did not.
    np.testing.assert_allclose(P[2:], model.tips(q)[2:], atol=1e-12)
    assert ((q2 >= model.lower) & (q2 <= model.upper)).all()


def test_old_parameter_sets_are_untouched_by_the_new_keys():
    for name in ("xhand_franka", "xhand_franka_smooth"):
        text = load_params(name).to_yaml()
        assert not any(k in text for k in ("finger_scales", "pinch_closure", "one_euro", "within_limits"))
    v2 = load_params("xhand_franka_v2")
    assert v2.hand.pinch_closure is not None and v2.hand.one_euro is not None and v2.hand.within_limits


# -- the whole pipeline on synthetic operators -----------------------------------------------------
def test_v2_closes_pinches_within_the_hands_limits(operators):
    base = retarget(operators[1.0], load_params("xhand_franka"))
    v2 = retarget(operators[1.0], load_params("xhand_franka_v2"))
    assert base.pinched_frames > 100 and v2.pinched_frames > 100
    assert v2.pinch_closure_mm_median <= 5.0
    assert v2.hand_over_velocity_limit_frac <= 0.01 < base.hand_over_velocity_limit_frac
    assert v2.hand_jitter_rad < base.hand_jitter_rad
    # What the closure costs elsewhere: the fingertip-vector error grows by at most a few mm.
    assert v2.fingertip_error_mm_mean < base.fingertip_error_mm_mean + 5.0


def test_calibration_gives_small_and_large_hands_the_same_pinches(operators):
    v2 = load_params("xhand_franka_v2")
    closures, scales = {}, {}
    for s in (0.85, 1.15):
        cal = calibrate(operators[s], v2, XHAND, *CALIBRATION_WINDOW_S)
        scales[s] = cal.finger_scales
        closures[s] = retarget(operators[s], cal.params).pinch_closure_mm_median
    # The small hand's fingers are scaled up by the size ratio relative to the large one's.
    np.testing.assert_allclose(scales[0.85] / scales[1.15], 1.15 / 0.85, rtol=0.05)
    assert abs(closures[0.85] - closures[1.15]) < 1.5 and max(closures.values()) <= 5.0
    # The calibrated lengths are the robot's: a straight XHand finger, wrist to tip.
    assert (robot_finger_lengths(XHAND) > 0.08).all()


def test_an_old_session_re_retargets_with_a_calibration_made_later(tmp_path, operators):
    old = operators[1.15]
    out = tmp_path / "alice.yaml"
    r = subprocess.run([*LEVR, "calibrate", str(old), "--start", "0", "--end", "1.5", "--out", str(out),
                        "--embodiment", "franka_xhand", "--params", "xhand_franka_v2"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "calibrated on" in r.stdout and out.exists()
    cal = load_params(str(out))
    assert len(cal.hand.finger_scales) == 5
    derived = tmp_path / "old.retarget.mcap"
    retarget_session(old, cal, derived, robot=XHAND)
    with LogFile(derived) as f:
        assert f.metadata()["levr.derived"]["params_hash"] == cal.hash
    again = subprocess.run([*LEVR, "calibrate", str(old), "--out", str(out), "--embodiment", "franka_xhand"],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode != 0 and "never overwritten" in again.stderr and len(again.stderr.strip().splitlines()) == 1


def test_release_has_hysteresis_so_a_hand_hovering_at_the_threshold_does_not_chatter():
    from levr_log.retarget.ee.hand.dexpilot import AdaptiveReferences, VectorSet

    vs = VectorSet.dexpilot(5)
    rng = np.random.default_rng(1)
    toggles = {}
    for name in ("xhand_franka", "xhand_franka_v2"):
        refs = AdaptiveReferences(load_params(name).hand, vs)
        state, n = False, 0
        for _ in range(700):  # 10 s of a thumb–index gap hovering at 3 cm with 2 mm tracking noise
            v = np.tile([0.0, 0.0, 0.1], (vs.n_vectors, 1))
            v[0] = [0.03 + rng.normal(0, 0.002), 0.0, 0.0]
            refs.update(v)
            n += bool(refs.projected[0]) != state
            state = bool(refs.projected[0])
        toggles[name] = n
    assert toggles["xhand_franka_v2"] * 20 < toggles["xhand_franka"]
