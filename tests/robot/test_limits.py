"""Ruckig-smoothed sim motion stays within the configured limits, checked from the server's log."""

from __future__ import annotations

import math

import numpy as np
import pytest

from levr_log.log import SessionReader, topics
from levr_log.models import franka, xhand
from levr_log.robot import RobotClient, build_server
from levr_log.robot.limits import load_limits, reference_arm_limits
from tests.fixtures.wait import wait_until

DT = 1e-3


def derivatives(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finite differences of one sample per tick (the log has them all: the tests check it dropped none)."""
    v = np.diff(q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    return v, a, np.diff(a, axis=0) / DT


def drive(server, seconds: float, seed: int = 0) -> None:
    """A demanding operator: jumpy arm and hand targets at 30 Hz of simulated time, then a vanished
    client. Paced by the loop's ticks, not the wall clock: a sim behind real time on a busy machine
    would otherwise get its targets faster, and never build up the accelerations checked."""
    rng = np.random.default_rng(seed)
    c = RobotClient(port=server.port)
    lim = c.limits()
    # Arm raised so that no target brings the hand near the table or cube (flange z ≥ 0.54 m):
    # contacts would make the servo response depend on timing.
    centre = np.array(franka.Q_HOME_RAD) + np.array([0.0, -0.5, 0.0, 0.5, 0.0, -0.4, 0.0])
    tick0 = server.loop.tick
    for k in range(int(seconds * 30)):
        arm = np.clip(centre + rng.uniform(-0.6, 0.6, 7) * (k // 15 % 2 * 2 - 1), lim.arm_min, lim.arm_max)
        hand = rng.uniform(lim.hand_min, lim.hand_max)
        c.set_all(arm, hand)
        due = tick0 + round((k + 1) * 1000 / 30)
        assert wait_until(lambda due=due: server.loop.tick >= due, every_s=0.002)
    c._conn.sock.close()  # disconnect mid-motion: the controlled stop is checked too
    assert wait_until(server.loop.at_rest)  # however long the sim takes to get there


def read_log(path):
    with SessionReader([path]) as r:
        out = {}
        for topic in (topics.ROBOT_ARM_SETPOINT, topics.ROBOT_ARM_STATE, topics.ROBOT_HAND_SETPOINT):
            msgs = [m.msg for m in r.messages([topic])]
            out[topic] = (np.array([m.tick for m in msgs]), np.array([m.position for m in msgs]),
                          np.array([m.velocity for m in msgs]))
        meta = r.files[0].metadata()["levr.session"]
    return out, meta


@pytest.mark.slow
def test_setpoints_and_motion_stay_within_limits(tmp_path):
    log = tmp_path / "state.mcap"
    server = build_server("sim", port=0, log_path=str(log)).start()
    try:
        drive(server, 4.0)
    finally:
        server.close()
    data, meta = read_log(log)
    arm = reference_arm_limits()
    assert meta["arm_max_jerk"] == "8,8,8,8,12,12,12"  # the log says which limits were in force
    ticks, q_sp, dq_sp = data[topics.ROBOT_ARM_SETPOINT]
    assert server.log.dropped == 0 and (np.diff(ticks) == 1).all()  # every 1 kHz sample is in the log
    v, a, j = derivatives(q_sp)
    # The commanded signal: within every limit (finite differences of a sampled Ruckig trajectory).
    assert (np.abs(dq_sp) <= arm.v_max * (1 + 1e-9)).all()
    assert (np.abs(v) <= arm.v_max * (1 + 1e-6)).all()
    assert (np.abs(a) <= arm.a_max * (1 + 1e-6)).all()
    assert (np.abs(j) <= arm.j_max * (1 + 1e-4)).all()
    # ... and it used them: the test would pass vacuously on a motion that never got near.
    assert (np.abs(a).max(axis=0) > 0.3 * arm.a_max).all()
    assert (np.abs(j).max(axis=0) > 0.99 * arm.j_max).all()
    # The measured sim joints follow within the velocity/acceleration limits too (the servo's
    # response rounds the jerk profile's corners, so its jerk is not a meaningful check).
    _, q_m, dq_m = data[topics.ROBOT_ARM_STATE]
    a_m = np.diff(dq_m, axis=0) / DT
    assert (np.abs(dq_m) <= arm.v_max * 1.05).all()
    assert (np.abs(a_m) <= arm.a_max * 1.10).all()
    # Tracking error of the sim servos (rad): ~3 mrad; how hard Ruckig pushes depends on the ticks the
    # targets arrive at, which a busy machine shifts (5.4 mrad seen beside two CPU hogs).
    assert np.abs(q_m - q_sp).max() < 1e-2
    # The hand's setpoints keep the hand limits.
    _, h_sp, _ = data[topics.ROBOT_HAND_SETPOINT]
    hv, ha, hj = derivatives(h_sp)
    hand = server.loop.hand_limits
    assert (np.abs(hv) <= hand.v_max * (1 + 1e-6)).all()
    assert (np.abs(ha) <= hand.a_max * (1 + 1e-6)).all()
    assert (np.abs(hj) <= hand.j_max * (1 + 1e-4)).all()
    assert (h_sp >= xhand.Q_MIN_RAD - 1e-9).all() and (h_sp <= xhand.Q_MAX_RAD + 1e-9).all()


def test_configured_limits_are_the_ones_kept(tmp_path):
    cfg = tmp_path / "limits.yaml"
    cfg.write_text("arm:\n  max_velocity: 0.5\n  max_acceleration: [2, 2, 2, 2, 3, 3, 3]\n  max_jerk: 20\n")
    log = tmp_path / "state.mcap"
    # As fast as the machine allows: what is checked is the logged setpoints, over simulated time.
    server = build_server("sim", port=0, log_path=str(log), limits_path=str(cfg), realtime=False).start()
    server.loop.watchdog_s = math.inf  # one target, then silence: a busy machine may take over 0.5 s
    target = np.array(franka.Q_HOME_RAD) + 0.4
    try:
        c = RobotClient(port=server.port)
        c.set_arm(target)
        # The whole motion, to rest at the target (the watchdog's 0.5 s of host time is many
        # seconds of this sim's time).
        assert wait_until(lambda: np.allclose(server.loop.arm.q, target) and server.loop.at_rest())
        c.close()
    finally:
        server.close()
    data, meta = read_log(log)
    assert meta["arm_max_velocity"] == "0.5,0.5,0.5,0.5,0.5,0.5,0.5"
    ticks, q_sp, _ = data[topics.ROBOT_ARM_SETPOINT]
    assert server.log.dropped == 0 and (np.diff(ticks) == 1).all()  # one setpoint per tick, none lost
    v, a, j = derivatives(q_sp)
    assert np.abs(v).max() <= 0.5 * (1 + 1e-6) and np.abs(v).max() > 0.45
    assert (np.abs(a) <= np.array([2, 2, 2, 2, 3, 3, 3]) * (1 + 1e-6)).all()
    assert np.abs(j).max() <= 20 * (1 + 1e-4)


@pytest.mark.parametrize(("text", "message"), [
    ("arm: [1, 2]", "'arm' takes only"),
    ("arm:\n  max_velocity: [1, 2]", "arm.max_velocity needs 7 finite numbers"),
    ("arm:\n  max_jerk: -1", "must be above 0"),
    ("hand:\n  q_min: 5", "q_min must be below q_max"),
    ("robot: {}", "only the sections 'arm' and 'hand'"),
    ("arm: {max_velocity: .nan}", "needs 7 finite numbers"),
    (": :", "not valid YAML"),
])
def test_bad_limits_files_are_one_sentence(tmp_path, text, message):
    from levr_log.errors import UserError
    from levr_log.robot.limits import hand_limits

    p = tmp_path / "l.yaml"
    p.write_text(text)
    with pytest.raises(UserError, match=message):
        load_limits(p, reference_arm_limits(), hand_limits())
