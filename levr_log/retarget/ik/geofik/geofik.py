"""Arm IK plugin `geofik`: GeoFIK analytical IK with a search over the redundant joint q7.

For arms with Franka FER / FR3 / Panda kinematics (checked against GeoFIK's own FK when the
embodiment is loaded); joint limits, the tool frame and the neutral pose come from the embodiment.

For a fixed q7, `geofikpy.franka_ik_q7` gives up to 8 closed-form solutions (joints outside the
limits come back NaN). The redundancy is resolved by maximising, over q7 and the solutions,

    J(q) = w_m·sqrt(det(J Jᵀ)) − w_n·‖W_n (q − q_neutral)‖ − w_c·‖W_c (q − q_prev)‖

with joint differences divided by the joint ranges. Measured pitfalls decide the search: a
bounded Brent over the whole q7 range from a cold start misses solutions (46/300 poses) and good
optima (43 %), so while tracking we search a small window around the previous q7, and fall back to
a coarse grid plus a local refinement on the first frame, after a failure and after a re-anchor.
About 0.2 % of GeoFIK's "valid" solutions miss the pose by millimetres, so every candidate is
checked with `franka_fk` before it may be chosen.

GeoFIK's end-effector "E" is the Franka Hand TCP; the tool we control is the end effector's
operator frame, so poses are converted explicitly: T_O,E = T_O,tool · T_tool,E with
T_tool,E = T_flange,toolⁱⁿᵛ · T_flange,E.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import geofikpy
import numpy as np
from scipy.optimize import minimize_scalar

from levr_log.embodiment import EmbodimentError, Robot
from levr_log.log.pb import levr_pb2 as pb
from levr_log.models.description import transform
from levr_log.retarget.ik.base import ArmSolution
from levr_log.retarget.params import ArmParams

_INVALID = -1e9  # score of a q7 with no usable solution (the 1-D search needs a finite value)
# Modified-DH facts (spec/robot-models.md): shoulder point O2, link lengths of the elbow triangle,
# the offset a7 between the joint-6/7 axes and the flange distance d8 along z7.
_O2 = (0.0, 0.0, 0.333)
_A_UPPER = math.hypot(0.316, 0.0825)
_B_FORE = math.hypot(0.384, 0.0825)
_REACH_MIN, _REACH_MAX = abs(_A_UPPER - _B_FORE), _A_UPPER + _B_FORE
_A7 = 0.088
_D_FLANGE = 0.107
# GeoFIK's end-effector frame E (the Franka Hand TCP) in the flange frame: Rz(−π/4), 0.1034 m along z.
_T_FLANGE_E = transform((0.0, 0.0, 0.1034), (0.0, 0.0, -math.pi / 4))
_FK_CHECK_M = 1e-6


@dataclass
class _Best:
    """The best candidate evaluated so far in one solve (every candidate is FK-verified first)."""

    score: float = _INVALID
    q7: float = math.nan
    q: list[float] | None = None
    branch: int = -1  # GeoFIK solution index
    manipulability: float = 0.0
    error: tuple[float, float] = (0.0, 0.0)  # FK (position m, orientation rad) error at E
    any_analytic: bool = False  # GeoFIK found solutions, but joint limits removed them all
    fk_mismatch: bool = False  # ... and some passed the limits but missed the pose
    far_branch: bool = False  # ... and some reached it, but only beyond the step budget from q_prev
    evaluations: int = 0
    skipped: list[float] = field(default_factory=list)  # q7s not solved: every candidate there is beyond the budget


class GeofikIK:
    """The solver; the caller (the pipeline) keeps q_prev and says when a solve is cold, this keeps
    the previous q7 for the warm, near-previous search."""

    def __init__(self, robot: Robot, p: ArmParams) -> None:
        if robot.arm_dof != 7:
            raise EmbodimentError(f"{robot.source}: the geofik IK plugin needs a 7-joint Franka arm, not "
                                  f"{robot.arm_dof} joints; use `ik: {{type: numeric}}`")
        _check_franka_kinematics(robot)
        self.robot, self.p = robot, p
        self.Q_MIN, self.Q_MAX = np.asarray(robot.arm_limits.q_min), np.asarray(robot.arm_limits.q_max)
        self._lo, self._hi = self.Q_MIN.tolist(), self.Q_MAX.tolist()
        self.T_flange_tool = robot.T_flange_tool
        self.T_tool_E = np.linalg.inv(self.T_flange_tool) @ _T_FLANGE_E
        self._T_E_tool = np.linalg.inv(self.T_tool_E)
        self._T_E_flange = np.linalg.inv(_T_FLANGE_E)
        ranges = self.Q_MAX - self.Q_MIN
        self._q_neutral_l = [float(v) for v in robot.neutral_arm]
        self._wn_l = (p.joint_weights("neutral", 7) / ranges).tolist()
        self._wc_l = (p.joint_weights("continuity", 7) / ranges).tolist()
        self._w = (p.weights.manipulability, p.weights.neutral, p.weights.continuity)
        self._fk_tol_m = p.fk_tol_mm * 1e-3
        self._fk_tol_rad = math.radians(p.fk_tol_deg)
        self._q7_lo, self._q7_hi = float(self.Q_MIN[6]), float(self.Q_MAX[6])
        self._q7: float | None = None  # the previous solution's q7: the warm search starts there
        self._numeric = None  # the continuous fallback across GeoFIK's singular seams (max_joint_step_rad)
        self._budget: float | None = None  # the step budget of the solve in progress (rad per joint)
        self._missed = 0  # solves since the last solution: the budget grows with the time held

    # -- kinematics --------------------------------------------------------------------------------
    def fk_tool(self, q_arm: np.ndarray) -> np.ndarray:
        """Pose of the tool (XHand base) in the robot base frame, 4×4."""
        return geofikpy.franka_fk(list(q_arm), "F") @ self.T_flange_tool

    # -- scoring -----------------------------------------------------------------------------------
    def _evaluate(self, t: _Target, q7: float, q_prev: list[float], best: _Best,
                  lazy: bool = True) -> tuple[float, tuple | None]:
        """(best J over the verified solutions at this q7 (_INVALID if none), its (S, continuity
        distance) or None); updates `best`.

        Plain-float loops: with ≤ 8 candidates of 7 joints, numpy's per-call overhead costs more
        than the arithmetic, and this runs ~4 times per tracking frame.
        """
        budget = self._budget
        if lazy and budget is not None and abs(q7 - q_prev[6]) > budget:
            # GeoFIK's solutions at q7 have q[6] = q7 exactly, so each is beyond the step budget and
            # none can be chosen: solved later only if the solve ends with nothing, for its reason.
            # (With the budget most of the grid is such q7s: this took 90 % of the arm's solves.)
            best.skipped.append(q7)
            return _INVALID, None
        best.evaluations += 1
        if not t.reachable(q7):
            return _INVALID, None
        sols, n = geofikpy.franka_ik_q7(t.r, t.ROE, q7)
        if n:
            best.any_analytic = True
        top, parts = _INVALID, None
        wm, wn, wc = self._w
        for k in range(n):
            q = sols[k]
            # NaN (GeoFIK's out-of-limit marker) fails these comparisons too
            if not all(lo <= v <= hi for v, lo, hi in zip(q, self._lo, self._hi, strict=True)):
                continue
            err = self._fk_error(q, t)
            if err is None:
                best.fk_mismatch = True
                continue
            if budget is not None and max(abs(v - a) for v, a in zip(q, q_prev, strict=True)) > budget:
                best.far_branch = True  # another branch: not a candidate while the arm is continuous
                continue
            # GeoFIK's Jacobian is 7 rows of (ω, v): det(JᵀJ) is det(J Jᵀ) of the usual 6×7 form.
            J = np.array(geofikpy.J_from_q(q, "E"))
            manip = math.sqrt(max(float(np.linalg.det(J.T @ J)), 0.0))
            dn = math.sqrt(sum(((v - a) * w) ** 2 for v, a, w in zip(q, self._q_neutral_l, self._wn_l, strict=True)))
            dc = math.sqrt(sum(((v - a) * w) ** 2 for v, a, w in zip(q, q_prev, self._wc_l, strict=True)))
            smooth = wm * manip - wn * dn
            score = smooth - wc * dc
            if score > top:
                top, parts = score, (smooth, dc)
            if score > best.score:
                best.score, best.q7, best.q, best.branch = score, q7, q, k
                best.manipulability, best.error = manip, err
        return top, parts

    def _search(self, t: _Target, q_prev: list[float], q7_prev: float | None) -> tuple[_Best, bool]:
        best = _Best()
        if q7_prev is not None and math.isfinite(q7_prev):
            self._track(t, q_prev, q7_prev, best)
            if best.q is not None:
                return best, False
        # The current configuration's own q7 first: holding still after a re-anchor must return
        # exactly the anchor configuration, not a grid point's neighbour.
        self._evaluate(t, q_prev[6], q_prev, best)
        # Near the joint limits the feasible q7 range can be a sliver narrower than the coarse
        # grid's spacing; only when the coarse grid finds nothing, a grid 8× denser looks again.
        for points in (self.p.grid_points, 8 * self.p.grid_points):
            grid = np.linspace(self._q7_lo, self._q7_hi, points)
            for q7 in grid:
                self._evaluate(t, float(q7), q_prev, best)
            if best.q is not None:
                break
        else:
            return best, True
        spacing = float(grid[1] - grid[0])
        lo, hi = max(self._q7_lo, best.q7 - spacing), min(self._q7_hi, best.q7 + spacing)
        self._brent(t, q_prev, lo, hi, self.p.refine_tol_rad, best)
        return best, True

    def _track(self, t: _Target, q_prev: list[float], x0: float, best: _Best) -> None:
        """Near-previous search: three samples around the previous q7, walk uphill inside the
        window while an end sample is best, then one step to the maximum of a local model.

        J is V-shaped near its maximum (the continuity term is a norm, with a kink where the
        solution curve passes closest to q_prev), so a parabola through J models it badly. The
        model here is J ≈ S(q7) − w_c·sqrt(D(q7)), S (manipulability and neutral terms) and D (the
        squared continuity distance) each a parabola through the samples, which has the kink.
        Four evaluations in the usual case; on smooth motion J ends ~1e-5 below a bounded Brent
        to 1e-9 in the same window (a parabola through J: ~5e-4).
        """
        h = self.p.track_step_rad
        lo = max(self._q7_lo, x0 - self.p.track_window_rad)
        hi = min(self._q7_hi, x0 + self.p.track_window_rad)
        pts = [self._sample(t, x, q_prev, best) for x in (max(lo, x0 - h), x0, min(hi, x0 + h))]
        while True:
            k = max(range(3), key=lambda i: pts[i][1])
            if k == 0 and pts[0][0] > lo:
                pts = [self._sample(t, max(lo, pts[0][0] - h), q_prev, best), *pts[:2]]
            elif k == 2 and pts[2][0] < hi:
                pts = [*pts[1:], self._sample(t, min(hi, pts[2][0] + h), q_prev, best)]
            else:
                break
        xs = [p[0] for p in pts]
        if any(p[2] is None for p in pts) or xs[0] == xs[1] or xs[1] == xs[2]:
            return
        cs = _parabola(xs, [p[2][0] for p in pts])
        cd = _parabola(xs, [p[2][1] ** 2 for p in pts])
        g = np.linspace(xs[0], xs[2], 129)
        model = (cs[0] * g + cs[1]) * g + cs[2] - self._w[2] * np.sqrt(np.maximum((cd[0] * g + cd[1]) * g + cd[2], 0.0))
        x = float(g[int(np.argmax(model))])
        if x not in xs:
            self._evaluate(t, x, q_prev, best)

    def _sample(self, t: _Target, x: float, q_prev: list[float], best: _Best):
        """(q7, J, (S, continuity distance) of the top candidate or None)."""
        return (x, *self._evaluate(t, x, q_prev, best))

    def _brent(self, t: _Target, q_prev: list[float], lo: float, hi: float, tol: float, best: _Best) -> None:
        if hi - lo <= tol:
            self._evaluate(t, 0.5 * (lo + hi), q_prev, best)
            return
        # `best` keeps the best point ever evaluated, so the result never falls below the grid's.
        minimize_scalar(lambda q7: -self._evaluate(t, float(q7), q_prev, best)[0],
                        bounds=(lo, hi), method="bounded", options={"xatol": tol, "maxiter": 100})

    # -- solve -------------------------------------------------------------------------------------
    def solve(self, T_base_tool: np.ndarray, q_prev: np.ndarray, cold: bool) -> ArmSolution:
        """Joint targets reaching the tool pose; `cold` forces the grid (no previous q7).

        With `max_joint_step_rad` set the arm stays on its branch: a candidate further than the step
        budget from `q_prev` (the budget per frame, times the frames since the last solution) is not
        a candidate — while tracking and after a failure; a cold solve with nothing held is free.
        Where GeoFIK's parametrisation is singular (q2 ≈ 0, q6 ≈ 0: the closed form jumps while the
        arm need not) the numerical IK continues from `q_prev`; where the pose really is only on
        another branch the step holds with HOLD_BRANCH_SEAM."""
        cap = self.p.max_joint_step_rad
        # A cold solve with nothing held (the first frame, a re-anchor, a pose asked for from anywhere)
        # has no previous motion to continue; after a failure the arm must continue from where it held.
        self._budget = None if cap is None or (cold and not self._missed) else cap * (self._missed + 1)
        sol = self._solve(T_base_tool, q_prev, None if cold else self._q7)
        if sol.q is None and cap is not None and sol.hold == pb.HOLD_BRANCH_SEAM:
            sol = self._continue(T_base_tool, q_prev, self._budget) or sol
        self._q7 = sol.q7 if sol.q is not None else None  # after a failure the next frame searches it all
        self._missed = 0 if sol.q is not None else self._missed + 1
        return sol

    def _solve(self, T_base_tool: np.ndarray, q_prev: np.ndarray, q7_prev: float | None) -> ArmSolution:
        T_E = T_base_tool @ self.T_tool_E
        t = _Target(T_E, T_E @ self._T_E_flange)
        q_prev_l = list(map(float, q_prev))
        best, grid = self._search(t, q_prev_l, q7_prev)
        if best.q is None:
            # Why nothing was found, as if every q7 had been solved: a far branch anywhere outranks
            # the other reasons, so the skipped q7s are solved only until one shows.
            for q7 in best.skipped:
                if best.far_branch:
                    break
                self._evaluate(t, q7, q_prev_l, best, lazy=False)
            if best.far_branch:
                reason = pb.HOLD_BRANCH_SEAM
            elif best.fk_mismatch:
                reason = pb.HOLD_FK_MISMATCH
            else:
                reason = pb.HOLD_JOINT_LIMITS if best.any_analytic else pb.HOLD_NO_IK_SOLUTION
            return ArmSolution(None, reason, grid_search=grid, evaluations=best.evaluations)
        q = np.array(best.q)
        # Report the error where the tool is, not at GeoFIK's E.
        T = geofikpy.franka_fk(best.q, "E") @ self._T_E_tool
        dp = float(np.linalg.norm(T[:3, 3] - T_base_tool[:3, 3]))
        margin = self.p.limit_margin_rad
        hits = int(((q - self.Q_MIN < margin) | (self.Q_MAX - q < margin)).sum())
        return ArmSolution(q, pb.HOLD_NONE, best.q7, best.branch, best.manipulability, best.score, dp,
                           best.error[1], hits, grid, best.evaluations)

    def _continue(self, T_base_tool: np.ndarray, q_prev: np.ndarray, budget: float) -> ArmSolution | None:
        """Follow the pose with the numerical IK from the previous joints, if that reaches it within
        the step budget: across GeoFIK's singular seams (at q2 ≈ 0 the j1/j3 split is free, and every
        analytic candidate is on the other side, radians away) the arm itself moves continuously."""
        if self._numeric is None:
            from levr_log.retarget.ik.numeric import NumericIK

            self._numeric = NumericIK(self.robot, self.p)
        s = self._numeric.solve(T_base_tool, q_prev, False)
        if s.q is None or float(np.abs(s.q - q_prev).max()) > budget:
            return None
        return ArmSolution(s.q, pb.HOLD_NONE, float(s.q[6]), -1, s.manipulability, 0.0, s.position_error_m,
                           s.orientation_error_rad, s.limit_hits, False, s.evaluations)

    def _fk_error(self, q: list[float], t: _Target) -> tuple[float, float] | None:
        """(position m, orientation rad) error of a candidate at E, or None above the tolerance."""
        T = geofikpy.franka_fk(q, "E")
        dp = math.dist(T[:3, 3], t.p_E)
        if dp > self._fk_tol_m:
            return None
        c = (float(np.vdot(T[:3, :3], t.R_E)) - 1.0) / 2.0  # trace(Rᵀ R_E) = Σ R ∘ R_E
        dr = math.acos(min(1.0, max(-1.0, c)))
        return (dp, dr) if dr <= self._fk_tol_rad else None


def _check_franka_kinematics(robot: Robot) -> None:
    """GeoFIK solves Franka FER/FR3 kinematics only: the arm's flange FK must be GeoFIK's."""
    rng = np.random.default_rng(0)
    lim = robot.arm_limits
    worst = 0.0
    for _ in range(8):
        q = rng.uniform(lim.q_min, lim.q_max)
        worst = max(worst, float(np.abs(robot.T_base_flange(q) - geofikpy.franka_fk(q.tolist(), "F")).max()))
    if worst > _FK_CHECK_M:
        raise EmbodimentError(f"{robot.source}: the geofik IK plugin needs Franka FER/FR3 kinematics, but this "
                              f"arm's flange is {worst * 1e3:.1f} mm from GeoFIK's; use `ik: {{type: numeric}}`")


def _parabola(xs: list[float], ys: list[float]) -> tuple[float, float, float]:
    """Coefficients (a, b, c) of a·x² + b·x + c through three points (divided differences)."""
    (x0, x1, x2), (y0, y1, y2) = xs, ys
    d01, d12 = (y1 - y0) / (x1 - x0), (y2 - y1) / (x2 - x1)
    a = (d12 - d01) / (x2 - x0)
    b = d01 - a * (x0 + x1)
    return a, b, y0 - x0 * (b + a * x0)


class _Target:
    """A target pose as GeoFIK wants it (E frame, row-major), plus what the reach test needs."""

    __slots__ = ("r", "ROE", "p_E", "R_E", "_O7", "_R7")

    def __init__(self, T_E: np.ndarray, T_F: np.ndarray) -> None:
        self.p_E, self.R_E = T_E[:3, 3].copy(), T_E[:3, :3].copy()
        self.r = T_E[:3, 3].tolist()
        self.ROE = T_E[:3, :3].ravel().tolist()
        # Frame 7 shares the flange's axes and sits d8 behind it along z.
        self._R7 = T_F[:3, :3]
        self._O7 = T_F[:3, 3] - _D_FLANGE * T_F[:3, 2]

    def reachable(self, q7: float) -> bool:
        """Whether the elbow triangle can close for this q7.

        With q7 fixed the wrist point O6 = O7 − a7·R7·(cos q7, −sin q7, 0) is known, and |O6 − O2|
        must lie in [|a − b|, a + b] (upper arm a, forearm b). GeoFIK prints "unable to assembly
        kinematic chain" to stdout in exactly the other cases, so they are answered here instead.
        """
        c, s = math.cos(q7), math.sin(q7)
        R = self._R7
        x = self._O7[0] - _A7 * (R[0, 0] * c - R[0, 1] * s)
        y = self._O7[1] - _A7 * (R[1, 0] * c - R[1, 1] * s)
        z = self._O7[2] - _A7 * (R[2, 0] * c - R[2, 1] * s) - _O2[2]
        d = math.sqrt(x * x + y * y + z * z)
        return _REACH_MIN < d < _REACH_MAX
