"""Real Franka arm through franky (`pip install 'levr[franka]'`), a thin adapter.

franky runs libfranka's 1 kHz loop in C++ with its own Ruckig, so this backend hands it targets
(`smooths_arm`) with the server's limits, and only reads state from the control loop.

Compatibility facts (spec/robot-io-protocol.md): the `franky-control` 2.0.0 wheel bundles
libfranka 0.21.2 and Ruckig; libfranka ≥ 0.10 drives the FR3 only, while a FER/Panda needs the 0.9
series — so against a FER, keep the lab's reference C++ server and point levr's client at it
(`RobotClient` speaks its protocol), or build franky against libfranka 0.9. Not testable here
(no robot); kept to the calls franky documents.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from levr_log.errors import UserError
from levr_log.models import franka
from levr_log.robot.backends.base import Backend, BackendConfig, Pacer, Reading, register_backend
from levr_log.robot.limits import JointLimits, reference_arm_limits

INSTALL_HINT = "pip install 'levr[franka]'"
# franky's generator with the reference's 8 rad/s³ (0.1 % of the datasheet jerk) did not settle
# on franky-sim's FR3 — joint 7 swung by tenths of a radian after a stop. Velocity and
# acceleration stay within the configured limits; the jerk factor is kept at least this.
MIN_JERK_FACTOR = 0.05


def no_hand() -> JointLimits:
    e = np.zeros(0)
    return JointLimits((), e, e, e, e, e)


@contextlib.contextmanager
def _scheduling_kept() -> Iterator[None]:
    """franky's Robot() makes the calling thread SCHED_FIFO 99, even with RealtimeConfig.Ignore (seen
    with franky-control 2.0). That thread is levr's (the server's), and every thread it starts later would
    inherit the class: connection handlers at real-time priority. libfranka's control loop raises its own
    thread when real time is enforced, so the caller's class is put back."""
    policy, priority = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    try:
        yield
    finally:
        if (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) != (policy, priority):
            os.sched_setscheduler(0, policy, os.sched_param(priority))


def import_franky():
    try:
        import franky  # type: ignore[import-not-found]
    except ImportError:
        raise UserError(f"the franka backend needs franky, which is not installed: {INSTALL_HINT}") from None
    return franky


@dataclass(frozen=True)
class FrankaConfig(BackendConfig):
    name = "franka"
    robot_ip: str = "172.16.0.2"
    # franky's dynamics factor for MOVE_TO_START (the server's 10 % rule).
    slow_factor: float = 0.1
    # libfranka refuses to run without a real-time kernel unless told to ignore it; only a
    # simulated robot (franky-sim, the tests) should ever set this to False.
    realtime_kernel: bool = True


@register_backend(FrankaConfig)
class FrankaBackend(Backend):
    smooths_arm = True

    def __init__(self, config: FrankaConfig | None = None) -> None:
        self.config = config or FrankaConfig()
        self._franky = import_franky()
        self._robot = None
        self._pacer = Pacer(1.0 / self.rate_hz)
        self._limits = reference_arm_limits()
        self._stopped = False
        self._target: np.ndarray | None = None
        self._slow = False
        self._factors = (1.0, 1.0, 1.0)

    @property
    def hand_dof(self) -> int:
        return 0

    def limits(self) -> tuple[JointLimits, JointLimits]:
        return self._limits, no_hand()

    def start(self) -> Reading:
        f = self._franky
        rt = f.RealtimeConfig.Enforce if self.config.realtime_kernel else f.RealtimeConfig.Ignore
        try:
            with _scheduling_kept():
                self._robot = f.Robot(self.config.robot_ip, realtime_config=rt)
            self._robot.recover_from_errors()
        except Exception as e:  # noqa: BLE001 — libfranka raises many types; the user needs one sentence
            raise UserError(f"cannot connect to the Franka at {self.config.robot_ip} ({e}); libfranka needs "
                            "a real-time kernel and, for a FER/Panda, the 0.9 series") from None
        self._pacer.reset()
        return self.read()

    def apply_limits(self, arm: JointLimits) -> None:
        """Keep franky's generator within `arm`: its datasheet limits scaled by one factor each for
        velocity, acceleration and jerk, set by the most restrictive joint (jerk: see
        MIN_JERK_FACTOR).

        (Writing the per-joint values into franky's `joint_*_limit` made franky-sim's FR3 run away
        with the reference's 8 rad/s³ jerk; the uniform factor is conservative and stable.)
        """
        self._limits = arm
        v, a, j = (float(min(1.0, np.min(mine / datasheet))) for mine, datasheet in (
            (arm.v_max, franka.VEL_MAX_RAD_S), (arm.a_max, franka.ACC_MAX_RAD_S2), (arm.j_max, franka.JERK_MAX_RAD_S3)))
        self._factors = (v, a, max(j, MIN_JERK_FACTOR))

    def _stopping_point(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Where a velocity ramp-down within franky's effective limits comes to rest: holding
        there is a plain stop, while holding the current position would overshoot and come back."""
        from ruckig import ControlInterface, InputParameter, Ruckig, Trajectory

        v, a, j = self._factors
        inp = InputParameter(7)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position, inp.current_velocity, inp.current_acceleration = q.tolist(), dq.tolist(), [0.0] * 7
        inp.target_velocity, inp.target_acceleration = [0.0] * 7, [0.0] * 7
        inp.max_velocity = (franka.VEL_MAX_RAD_S * v).tolist()
        inp.max_acceleration = (franka.ACC_MAX_RAD_S2 * a).tolist()
        inp.max_jerk = (franka.JERK_MAX_RAD_S3 * j).tolist()
        traj = Trajectory(7)
        Ruckig(7).calculate(inp, traj)
        q_rest = np.asarray(traj.at_time(traj.duration)[0], dtype=float)
        return np.clip(q_rest, self._limits.q_min, self._limits.q_max)

    def _dynamics(self, slow: bool):
        s = self.config.slow_factor if slow else 1.0
        v, a, j = (f * s for f in self._factors)
        return self._franky.RelativeDynamicsFactor(v, a, j)

    def set_arm_target(self, q_arm: np.ndarray | None, slow: bool = False) -> None:
        f, r = self._franky, self._robot
        if q_arm is None:
            # Hold: a motion to where the arm is now, planned from its current velocity, so it
            # decelerates within the limits and stays in position control. (`Robot.stop()` ends
            # control altogether, and franky's JointStopMotion did not settle on franky-sim.)
            js = r.current_joint_state
            r.relative_dynamics_factor = self._dynamics(False)
            q_rest = self._stopping_point(np.asarray(js.position, float), np.asarray(js.velocity, float))
            r.move(f.JointMotion(f.JointState(q_rest.tolist())), asynchronous=True)
            self._target = None
            return
        if self._stopped or r.has_errors:
            # A stopped (preempted) motion leaves an error to clear before the next move.
            try:
                r.join_motion()
            except f.ControlException:
                pass
            r.recover_from_errors()
            self._stopped = False
        q = np.asarray(q_arm, dtype=float)
        if self._target is not None and slow == self._slow and np.array_equal(q, self._target):
            return  # a repeated target (30 Hz streaming of a still pose): replanning would only restart it
        self._target, self._slow = q.copy(), slow
        r.relative_dynamics_factor = self._dynamics(slow)
        # A new asynchronous motion replaces the running one; franky replans from the current state.
        r.move(f.JointMotion(f.JointState(q.tolist())), asynchronous=True)

    def motion_status(self) -> tuple[bool, str | None]:
        try:
            return bool(self._robot.poll_motion()), None
        except self._franky.ControlException as e:
            self._stopped = True  # the next target clears the error first
            return False, (str(e).splitlines()[0] if str(e) else type(e).__name__)

    def command(self, q_arm, dq_arm, q_hand, dq_hand) -> None:
        pass  # franky follows the targets given to set_arm_target

    def step(self) -> Reading:
        self._pacer.wait()
        return self.read()

    def read(self) -> Reading:
        s = self._robot.state
        T = np.asarray(s.O_T_EE.matrix, dtype=float)
        zero = np.zeros(0)
        return Reading(np.asarray(s.q, float), np.asarray(s.dq, float), np.asarray(s.tau_J, float), T,
                       zero, zero, zero, time.monotonic_ns())

    def close(self) -> None:
        if self._robot is not None:
            try:
                self._robot.stop()
                self._robot.join_motion()
            except Exception:  # noqa: BLE001  # noqa: BLE001 — closing must not mask the reason we are closing
                pass
