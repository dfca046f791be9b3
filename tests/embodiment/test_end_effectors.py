"""End effectors beyond the XHand: a four-finger hand pinches thumb to each finger, a gripper's
opening follows the pinch distance monotonically and stays in range, and a dex-retargeting config
file is accepted as the hand section."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from levr_log.capture.sim_quest.motion import pinch_cycle
from levr_log.embodiment import load_embodiment
from levr_log.embodiment.model import resolve_path
from levr_log.embodiment.urdf import package_dir
from levr_log.retarget.ee import make_branch
from levr_log.retarget.ee.gripper.gripper import opening_fraction
from levr_log.retarget.ee.hand.hand import HandBranch
from levr_log.retarget.params import load_params


def test_a_four_finger_hand_pinches_thumb_to_each_finger():
    robot = load_embodiment("ur5_allegro")
    b = HandBranch(load_params(robot.spec.params).hand, "right", robot)
    motion = pinch_cycle()  # the thumb touches index, middle, ring, little in turn, 1.8 s apart
    n = len(robot.hand.targets.tips) - 1
    for i in range(int(9.6 * 70)):
        t = i / 70
        out = b.step(motion.frame(t).landmarks, False)
        for k in range(n):
            if abs(t - (1.8 * k + 0.9)) < 0.5 / 70:  # the middle of the k-th pinch's hold
                P = b.model.tips(out.q[b.model.from_ee])
                d = np.array([np.linalg.norm(P[0] - P[j]) for j in range(1, n + 1)])
                assert d[k] < 5e-3, f"thumb–finger {k + 1}: {d[k] * 1e3:.1f} mm apart"
                others = np.delete(d, k)
                assert others.min() > 0.03, f"pinching finger {k + 1} pulled another in: {np.round(d * 1e3, 1)} mm"


def _landmarks_with_pinch(d_m: float) -> np.ndarray:
    """An open synthetic hand whose thumb tip is moved to `d_m` from the index tip."""
    lm = pinch_cycle().frame(0.0).landmarks.copy()
    idx, th = lm[8], lm[4]
    u = (th - idx) / np.linalg.norm(th - idx)
    lm[4] = idx + d_m * u
    return lm


@given(st.floats(0.0, 0.2), st.floats(0.0, 0.2), st.floats(0.001, 0.05), st.floats(0.01, 0.15))
def test_opening_is_monotonic_and_clipped(d1, d2, closed, span):
    lo, hi = sorted((d1, d2))
    f_lo, f_hi = opening_fraction(lo, closed, closed + span), opening_fraction(hi, closed, closed + span)
    assert 0.0 <= f_lo <= f_hi <= 1.0


def test_a_gripper_follows_the_pinch_in_range():
    for name in ("panda_gripper", "so101"):
        robot = load_embodiment(name)
        p = load_params(robot.spec.params)
        p = p.model_copy(update={"gripper": p.gripper.model_copy(update={"filter_alpha": 1.0})})  # no EMA lag here
        g = make_branch(robot, p)
        q = [g.step(_landmarks_with_pinch(d), False).q.copy() for d in np.linspace(0.0, 0.15, 40)]
        open_dir = np.sign(robot.gripper_open - robot.gripper_closed)
        s = np.array(q) * open_dir  # along the opening direction
        assert (np.diff(s, axis=0) >= -1e-12).all(), name
        assert np.allclose(q[0], robot.gripper_closed) and np.allclose(q[-1], robot.gripper_open), name
        lim = robot.ee_limits
        assert ((np.array(q) >= lim.q_min - 1e-12) & (np.array(q) <= lim.q_max + 1e-12)).all()
        held = g.hold(1).q
        assert np.allclose(held, q[-1])  # a hold repeats the last opening, never zeros


def test_a_dex_retargeting_config_is_the_hand_section(tmp_path):
    erd = package_dir("example-robot-data")
    urdf = Path(erd) / "robots" / "allegro_hand_description" / "urdf" / "allegro_right_hand.urdf"
    (tmp_path / "allegro_dexpilot.yml").write_text(f"""\
retargeting:
  type: DexPilot
  urdf_path: {urdf}
  wrist_link_name: palm_link
  finger_tip_link_names: [link_15.0_tip, link_3.0_tip, link_7.0_tip, link_11.0_tip]
  scaling_factor: 1.2
  low_pass_alpha: 0.2
""")
    builtin = resolve_path("ur5_allegro").read_text()
    mine = builtin.replace("  urdf: package://example-robot-data/robots/allegro_hand_description/urdf/allegro_right_hand.urdf\n",
                           "  dex_retargeting: allegro_dexpilot.yml\n")
    head, tail = mine.split("  hand_scale:", 1)
    mine = head + tail.split("\n", 1)[1]  # the scale comes from the dex config's scaling_factor
    mine = mine.split("  retargeting:")[0] + "sim:" + mine.split("\nsim:", 1)[1]
    (tmp_path / "mine.yaml").write_text(mine)
    robot = load_embodiment(tmp_path / "mine.yaml")
    ref = load_embodiment("ur5_allegro")
    assert robot.hand.targets == ref.hand.targets and robot.ee_joints == ref.ee_joints
    assert robot.hand.hand_scale == 1.2 and np.allclose(robot.hand.T_root_F, ref.hand.T_root_F)
    lm = pinch_cycle().frame(2.0).landmarks
    p = load_params("default").hand
    assert np.array_equal(HandBranch(p, "right", robot).step(lm, False).q, HandBranch(p, "right", ref).step(lm, False).q)
