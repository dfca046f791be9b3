"""The move where Ruckig 0.19's time synchronisation fails, through both of levr's Ruckig users:
the retargeting's TrajectoryLimiter (a collected session lost 0.34 s of arm targets there, 23
frames in a row while the operator held still, and export refused the episode) and the robot
server's 1 kHz bridge (whose control loop died of the same exception)."""

from __future__ import annotations

import numpy as np
import pytest
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from levr_log.embodiment import load_embodiment
from levr_log.retarget.limiter import TrajectoryLimiter
from levr_log.robot.bridge import Bridge

LIM = load_embodiment("franka_xhand").arm_limits
# The state and target logged when it failed (levr collect seed 1000, xhand_franka_v3, 2026-12-24).
P = [0.7040211981808714, 0.8666233294681842, -0.08197548205828815, -1.8087312135646285, -0.9531815943480086,
     1.3434372652306399, 0.2607573695159966]
V = [0.0038547219437171515, -0.003854745489706612, -0.0038547200030172243, -0.003854731037894338,
     0.00578208491116003, 0.00578208491081496, -0.005782118234557526]
A = [-0.24834562835577934, 0.2483463867973713, 0.24834556584054945, 0.2483459212614902, -0.3725185068168674,
     -0.3725185068057517, 0.37251958019589404]
TARGET = np.array([0.7040610858201773, 0.8665834414634179, -0.08201536966747784, -1.8087711013450796,
                   -0.9531217628580758, 1.3434970967205826, 0.2606975375088471])
DT = 0.01399993896484375


def limiter_in_that_state() -> TrajectoryLimiter:
    lim = TrajectoryLimiter(LIM.v_max, LIM.a_max, LIM.j_max)
    lim(np.array(P), 0.0)
    lim._inp.current_velocity, lim._inp.current_acceleration = V, A
    return lim


def test_ruckig_itself_fails_on_that_move():
    # The control: without it the test below would prove nothing.
    otg, inp, traj = Ruckig(7), InputParameter(7), Trajectory(7)
    inp.current_position, inp.current_velocity, inp.current_acceleration = P, V, A
    inp.target_position = TARGET.tolist()
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = LIM.v_max.tolist(), LIM.a_max.tolist(), LIM.j_max.tolist()
    with pytest.raises(RuckigError):
        otg.calculate(inp, traj)


def test_the_limiter_moves_on_within_the_limits_where_ruckig_fails():
    lim = limiter_in_that_state()
    q = lim(TARGET, DT)
    assert np.all(np.isfinite(q))
    assert np.all(np.abs(TARGET - q) < np.abs(TARGET - np.array(P)))  # towards the target, every joint
    v, a = np.array(lim._inp.current_velocity), np.array(lim._inp.current_acceleration)
    assert np.all(np.abs(v) <= LIM.v_max) and np.all(np.abs(a) <= LIM.a_max * (1 + 1e-9))
    # The operator holds still: the next frames reach the target, synchronised again.
    for k in range(2, 40):
        q = lim(TARGET, k * DT)
    assert np.abs(q - TARGET).max() < 1e-9
    assert lim._inp.synchronization.name == "Time"
    assert lim._otg.calculate(lim._inp, lim._traj) in (Result.Working, Result.Finished)


def test_the_server_bridge_keeps_its_1khz_setpoints_going_where_ruckig_fails():
    b = Bridge(LIM, 0.001)
    b.reset(np.array(P))
    b._inp.current_position, b._inp.current_velocity, b._inp.current_acceleration = P, V, A
    b.dq, b._active = np.array(V), True  # mid-move, as the loop is when the next target comes
    b.set_target(TARGET)
    qs, dqs = [], []
    for _ in range(200):
        b.step()  # raised RuckigError before, which ended the control loop
        qs.append(b.q.copy())
        dqs.append(b.dq.copy())
    dq = np.array(dqs)
    assert np.all(np.abs(dq) <= LIM.v_max)
    assert np.all(np.abs(np.diff(dq, axis=0)) / 0.001 <= LIM.a_max * (1 + 1e-6))  # no velocity jump
    assert not b.moving and np.abs(b.q - TARGET).max() < 1e-9  # it got there and holds there
