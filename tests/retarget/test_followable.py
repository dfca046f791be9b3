"""The default parameters give arm targets a robot can follow: one IK branch, within the embodiment's
velocity and acceleration limits, on the stand-in's own orange-cube motions (the ones `levr collect`
records). `xhand_franka`, kept as recorded, is the control: on the same motions it jumps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from levr_log.capture.sim_quest.motion import pick_cube
from levr_log.embodiment import load_embodiment
from levr_log.log import topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget.ik.geofik.geofik import GeofikIK
from levr_log.retarget.params import DEFAULT_PARAMS, load_params
from levr_log.retarget.pipeline import RetargetPipeline
from tests.fixtures.sessions import hand_msg

RATE_HZ = 70.0
ROBOT = load_embodiment("franka_xhand")


def _arm_path(params_name: str, seed: int, offset=(0.03, -0.02)) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """(t_s, q_arm [n, 7], holds) of the pipeline on the stand-in's pick_cube motion for `seed`."""
    motion = pick_cube(cube_offset_m=offset, variation=seed, seed=seed)
    pipe = RetargetPipeline(load_params(params_name), ROBOT)
    pipe.hand.step = lambda pts, pinky, t: pipe.hand.hold(pb.HOLD_NONE)  # the arm is under test, not the hand
    ts, qs, holds, q_ik = [], [], [], []
    for i in range(int(motion.duration_s * RATE_HZ)):
        t = i / RATE_HZ
        for side in ("left", "right"):
            topic = topics.VR_LEFT_HAND if side == "left" else topics.VR_RIGHT_HAND
            for tp, m in pipe.step(topic, hand_msg(motion.frame(t, side)), round(t * 1e9)):
                if tp == topics.RETARGET_ARM:
                    ts.append(t)
                    qs.append(list(m.position))
                    holds.append(m.hold)
                    q_ik.append(pipe._q_ik.copy())
    _arm_path.q_ik = np.array(q_ik)  # the IK's own solutions, before the rate limit
    return np.array(ts), np.array(qs), holds


def test_the_followable_set_is_the_default_and_the_recorded_one_stays():
    assert DEFAULT_PARAMS.stem == "xhand_franka_v3"
    for name in ("franka_xhand", "fr3_xhand"):
        assert load_embodiment(name).spec.params == "xhand_franka_v3"
    p = load_params()
    assert p.name == "xhand_franka_v3" and p.arm.within_limits and p.arm.max_joint_step_rad == pytest.approx(0.05)
    assert p.hand.within_limits
    # The other built-ins' defaults keep their arms within their limits too.
    for name in ("panda_gripper", "so101", "ur5_allegro"):
        assert load_params(load_embodiment(name).spec.params).arm.within_limits, name
    ref = load_params("xhand_franka")  # old outputs reproduce: the recorded set is unchanged
    assert ref.arm.max_joint_step_rad is None and not ref.arm.within_limits


@pytest.mark.parametrize("seed", [1000, 1010])
def test_default_arm_targets_stay_on_one_branch_within_the_arm_limits(seed):
    t, q, holds = _arm_path("xhand_franka_v3", seed)
    lim = ROBOT.arm_limits
    dt = np.diff(t)[:, None]
    v = np.diff(q, axis=0) / dt
    assert np.all(np.abs(v) <= lim.v_max * (1 + 1e-6)), f"velocity {np.abs(v).max():.3f} rad/s over the limit"
    a = np.diff(v, axis=0) / dt[1:]
    over = np.abs(a) / lim.a_max
    assert over.max() <= 1 + 1e-5, f"acceleration {over.max():.3f}× the limit"
    # The IK itself stays on its branch (the limit alone would only slow a flip down): no solution
    # further than the step budget from the previous one.
    assert np.abs(np.diff(_arm_path.q_ik, axis=0)).max() <= 0.05 + 1e-9
    assert np.all(q >= lim.q_min) and np.all(q <= lim.q_max)
    assert holds.count(pb.HOLD_NONE) >= 0.98 * len(holds)  # it follows the motion, not a standstill


@pytest.mark.parametrize("seed", [1000, 1010])
def test_the_recorded_reference_set_still_flips_branches_on_the_same_motion(seed):
    # The control: what the issue measured, reproduced. Without it the test above proves nothing.
    _, q, _ = _arm_path("xhand_franka", seed)
    assert np.abs(np.diff(q, axis=0)).max() > 0.3


def _through_the_seam() -> list[np.ndarray]:
    """Tool poses along a joint-space path whose q2 crosses 0 (GeoFIK's seam: j1 and j3 coaxial)."""
    ik = GeofikIK(ROBOT, load_params("xhand_franka_v3").arm)
    q0 = np.array([0.3, -0.25, -0.2, -2.0, 0.1, 1.8, 0.4])
    out = []
    for s in np.linspace(0.0, 1.0, 120):
        q = q0.copy()
        q[1] = -0.25 + 0.5 * s
        q[5] = 1.8 + 0.3 * math.sin(math.pi * s)
        out.append(ik.fk_tool(q))
    return out, q0


def test_across_the_seam_the_arm_moves_continuously_or_holds_saying_so():
    poses, q0 = _through_the_seam()
    ik = GeofikIK(ROBOT, load_params("xhand_franka_v3").arm)
    q_prev, worst, holds = q0, 0.0, []
    ik._q7 = float(q0[6])  # tracking from q0, as the pipeline would be
    for T in poses:
        s = ik.solve(T, q_prev, False)
        holds.append(s.hold)
        if s.q is not None:
            worst = max(worst, float(np.abs(s.q - q_prev).max()))
            q_prev = s.q
    assert worst <= 0.05 + 1e-9, f"a {worst:.3f} rad step"
    assert set(holds) <= {pb.HOLD_NONE, pb.HOLD_BRANCH_SEAM}
    assert holds.count(pb.HOLD_NONE) > 0.9 * len(holds)
