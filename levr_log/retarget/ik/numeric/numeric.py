"""Arm IK plugin `numeric`: damped, joint-limited, prioritised Gauss–Newton on the embodiment's
URDF (Pinocchio kinematics), for any serial arm — 7, 6 or 5 joints.

Each iteration solves, in priority order (each in the null space of the ones before):
1. the tool **position** (3 rows) — always first, so an arm that cannot also turn the tool (5
   joints) still puts it where the operator's wrist is;
2. the tool **orientation** (3 rows), as far as the remaining freedom allows;
3. with joints to spare, a pull towards the neutral pose (posture) and the previous solution
   (continuity), which keeps a redundant arm's self-motion quiet and smooth.
Every solve is damped least squares (λ = `damping`), joints pressed against a limit are frozen for
the step (an active set), steps are capped per joint, and the result stays inside the limits.
Warm-started from the previous target while tracking; a cold solve (first frame, re-anchor, after a
failure) also tries the neutral pose and a few seeded starts and keeps the best. A target it cannot
reach within tolerance holds the previous target (HOLD_NO_IK_SOLUTION) — never zeros.

Pinocchio kinematics on the arm's model re-rooted at its base with the tool as a frame (one FK
call per iteration); benchmarks/b2_retarget.py --embodiments measures it against a plain DLS.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from levr_log.embodiment import Robot
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget.ik.base import ArmSolution
from levr_log.retarget.params import ArmParams


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (base axes, rad) that turns R into R_target (Pinocchio's log3, robust at π)."""
    return np.asarray(pin.log3(R_target @ R.T))


def _dls(A: np.ndarray, b: np.ndarray, lam2: float) -> tuple[np.ndarray, np.ndarray]:
    """Damped least squares: (x = Aᵀ(AAᵀ + λ²I)⁻¹ b, the damped pseudo-inverse)."""
    Ap = A.T @ np.linalg.inv(A @ A.T + lam2 * np.eye(A.shape[0]))
    return Ap @ b, Ap


class NumericIK:
    def __init__(self, robot: Robot, p: ArmParams) -> None:
        self.robot = robot
        self.n = robot.arm_dof
        self.p = p
        self.np = p.numeric
        lim = robot.arm_limits
        self.lo, self.hi = np.asarray(lim.q_min, float), np.asarray(lim.q_max, float)
        ranges = self.hi - self.lo
        self.q_neutral = np.asarray(robot.neutral_arm, float)
        self.w_neutral = p.joint_weights("neutral", self.n) / ranges
        self.w_cont = p.joint_weights("continuity", self.n) / ranges
        self._lam2 = self.np.damping**2
        self._tol_p = self.np.tolerance_mm * 1e-3
        self._tol_r = math.radians(self.np.tolerance_deg if self.n >= 6 else self.np.underactuated_orientation_tolerance_deg)
        rng = np.random.default_rng(12345)  # fixed: the same cold solve every run
        self._seeds = rng.uniform(self.lo, self.hi, (self.np.cold_restarts, self.n))

    def fk_tool(self, q_arm: np.ndarray) -> np.ndarray:
        return self.robot.T_base_tool(np.asarray(q_arm, float))

    def _iterate(self, T_t: np.ndarray, q0: np.ndarray, q_prev: np.ndarray) -> tuple[np.ndarray, float, float, int, np.ndarray]:
        """(q, position error m, orientation error rad, iterations, the tool Jacobian at q)."""
        q = np.clip(np.asarray(q0, float), self.lo, self.hi)
        p_t, R_t = T_t[:3, 3], T_t[:3, :3]
        n = self.n
        prev_er = math.inf
        for it in range(1, self.np.max_iterations + 2):
            T, J = self.robot.tool_pose_and_jacobian(q)
            e_p = p_t - T[:3, 3]
            e_r = rotation_error(R_t, T[:3, :3])
            ep, er = float(np.linalg.norm(e_p)), float(np.linalg.norm(e_r))
            # Done: both errors well inside the tolerance — or, for an arm that cannot follow every
            # orientation, the position is and the orientation stopped improving.
            if it > self.np.max_iterations or (
                    ep <= 0.1 * self._tol_p and (er <= 0.1 * self._tol_r or (n < 6 and prev_er - er < 1e-7))):
                break
            prev_er = er
            dq = self._step(J, e_p, e_r, q, q_prev)
            q_new = np.clip(q + dq, self.lo, self.hi)
            if np.max(np.abs(q_new - q)) < 1e-10:
                break
            q = q_new
        return q, ep, er, it - 1, J

    def _step(self, J: np.ndarray, e_p: np.ndarray, e_r: np.ndarray, q: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        n = self.n
        free = np.ones(n, bool)
        dq = np.zeros(n)
        for _ in range(2):  # freeze joints at a limit that the step would push further out, once
            Jf = J * free
            Jp, Jr = Jf[:3], Jf[3:]
            x1, Pp = _dls(Jp, e_p, self._lam2)
            N1 = np.eye(n) - Pp @ Jp
            x2, Pr = _dls(Jr @ N1, e_r - Jr @ x1, self._lam2)
            dq = x1 + N1 @ x2
            if n > 6:  # joints to spare: the posture and continuity pull, in the tool task's null space
                JN = np.vstack([Jp, Jr])
                N2 = np.eye(n) - np.linalg.pinv(JN, rcond=1e-6) @ JN
                pull = -self.np.posture_weight * self.w_neutral * (q - self.q_neutral) \
                    - self.np.continuity_weight * self.w_cont * (q - q_prev)
                dq = dq + N2 @ (pull * free)
            dq *= free
            out = ((q <= self.lo + 1e-12) & (dq < 0)) | ((q >= self.hi - 1e-12) & (dq > 0))
            if not out.any():
                break
            free &= ~out
        cap = self.np.step_limit_rad
        m = np.max(np.abs(dq))
        return dq * (cap / m) if m > cap else dq

    def solve(self, T_base_tool: np.ndarray, q_prev: np.ndarray, cold: bool) -> ArmSolution:
        q_prev = np.asarray(q_prev, float)
        starts = [q_prev]
        if cold:
            starts += [self.q_neutral, *self._seeds]
        best = None
        evals = 0
        for q0 in starts:
            q, ep, er, it, J = self._iterate(T_base_tool, q0, q_prev)
            evals += it
            ok = ep <= self._tol_p and er <= self._tol_r
            # the best: reached first, then the smaller error, then the nearer to the previous target
            key = (not ok, ep if not ok else 0.0, er if (self.n < 6 or not ok) else 0.0,
                   float(np.linalg.norm(q - q_prev)))
            if best is None or key < best[0]:
                best = (key, q, ep, er, ok, J)
            if ok and (self.n >= 6 or er <= 0.1 * self._tol_r) and not cold:
                break
        _, q, ep, er, ok, J = best
        if not ok:
            return ArmSolution(None, pb.HOLD_NO_IK_SOLUTION, grid_search=cold, evaluations=evals)
        manip = math.sqrt(max(float(np.linalg.det(J @ J.T)), 0.0)) if self.n >= 6 else \
            math.sqrt(max(float(np.linalg.det(J[:3] @ J[:3].T)), 0.0))
        m = self.p.limit_margin_rad
        hits = int(((q - self.lo < m) | (self.hi - q < m)).sum())
        return ArmSolution(q, pb.HOLD_NONE, manipulability=manip, position_error_m=ep, orientation_error_rad=er,
                           limit_hits=hits, grid_search=cold, evaluations=evals)
