"""DexPilot vector retargeting for the XHand: adaptive references, objective, solver.

    min_q  Σ_i w_i · ρ_δ(‖v_i(q) − r_i‖) / N  +  λ ‖q − q_prev‖²     s.t. URDF joint limits

over N = 15 vectors (10 fingertip pairs, 5 wrist → fingertip), ρ_δ = SmoothL1 with β = δ (Huber/δ).

Reconciling the paper and dex-retargeting 0.5 (the reference implementation):
- Adaptive references and weights follow both: a thumb–finger pair closer than `project_dist`
  becomes "projected" (target length η1, weight 200) until it opens beyond `escape_dist`; a
  finger–finger pair whose two thumb pairs are projected and whose length is ≤ 0.03 m gets η2
  (weight 400); other pairs weigh 1.
- Wrist → fingertip vectors weigh 15 by default, like dex-retargeting (the paper says 1). The
  reference datasets were made with 15, and on tracked hands the wrist vectors are what keep the
  fingers' flexion from collapsing when the fingertip pairs are ambiguous. `weight_wrist` sets it.
- λ: dex-retargeting adds 2λ(q − q_prev) to the gradient but leaves λ‖q − q_prev‖² out of the value
  it hands to SLSQP, so its line search sees a different function than its gradient. Here both
  carry the term (the paper's objective). `vector_cost` is the value dex-retargeting reports; the
  gradients are identical (tests/retarget/test_dexpilot_reference.py).
- Solver: NLopt LD_SLSQP warm-started from the previous *unfiltered* solution, after two projected
  Gauss–Newton steps and in scaled variables (see DexPilotSolver), `ftol_abs` 1e-8 (dex-retargeting:
  1e-6), bounds = URDF limits (dex-retargeting widens them by 1e-3 rad; we do not, so outputs are
  always inside the limits). The objective is numpy + pinocchio Jacobians instead of torch: the
  same numbers, ~5× cheaper per evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass

import nlopt
import numpy as np

from levr_log.retarget.ee.hand.kinematics import HandKinematics
from levr_log.retarget.params import HandParams


def vector_pairs(n_fingers: int) -> tuple[np.ndarray, np.ndarray]:
    """(origin, task) keypoint indices into [wrist, tip_1..tip_n] of DexPilot's vectors, in
    dex-retargeting's order: finger pairs (i < j: v = tip_i − tip_j), then v = tip_i − wrist."""
    origin, task = [], []
    for i in range(1, n_fingers):
        for j in range(i + 1, n_fingers + 1):
            origin.append(j)
            task.append(i)
    for i in range(1, n_fingers + 1):
        origin.append(0)
        task.append(i)
    return np.array(origin), np.array(task)


@dataclass(frozen=True)
class VectorSet:
    """Which keypoints form each vector. Keypoint 0 is the wrist (F's origin, a constant) when
    `wrist` is set; the others are robot links. DexPilot's first `n_pairs` vectors are the
    fingertip pairs (thumb pairs first), whose references adapt to pinches; fixed vectors have none."""

    origin: np.ndarray
    task: np.ndarray
    n_pairs: int
    n_thumb: int
    wrist: bool

    @classmethod
    def dexpilot(cls, n_fingers: int) -> VectorSet:
        origin, task = vector_pairs(n_fingers)
        return cls(origin, task, n_fingers * (n_fingers - 1) // 2, n_fingers - 1, True)

    @classmethod
    def fixed(cls, origin: np.ndarray, task: np.ndarray, wrist: bool) -> VectorSet:
        return cls(np.asarray(origin), np.asarray(task), 0, 0, wrist)

    @property
    def n_vectors(self) -> int:
        return len(self.origin)

    @property
    def n_keypoints(self) -> int:
        return int(max(self.origin.max(), self.task.max())) + 1

    @property
    def C(self) -> np.ndarray:
        """V = C K: keypoints K [n_keypoints, 3] → vectors [n_vectors, 3]."""
        C = np.zeros((self.n_vectors, self.n_keypoints))
        C[np.arange(self.n_vectors), self.task] += 1.0
        C[np.arange(self.n_vectors), self.origin] -= 1.0
        return C

    @property
    def finger_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Finger–finger pair k (after the thumb pairs) is projected when both of its thumb pairs are."""
        n = self.n_thumb + 1
        a = np.array([j for i in range(n - 2) for j in range(i + 1, n - 1)], dtype=int)
        b = np.array([i for i in range(n - 2) for _ in range(i + 1, n - 1)], dtype=int)
        return a, b


class AdaptiveReferences:
    """DexPilot's per-frame reference vectors and weights, with the pinch hysteresis state.
    (For fixed vectors: the human vectors themselves, weight 1.)"""

    def __init__(self, p: HandParams, vs: VectorSet) -> None:
        self.p, self.vs = p, vs
        n_pairs, n_thumb = vs.n_pairs, vs.n_thumb
        self.projected = np.zeros(n_pairs, dtype=bool)
        self._eta = np.array([p.eta1_m] * n_thumb + [p.eta2_m] * (n_pairs - n_thumb))
        self._w_pinch = np.array([p.weight_thumb_pinch] * n_thumb + [p.weight_finger_pinch] * (n_pairs - n_thumb))
        self._w_wrist = np.full(vs.n_vectors - n_pairs, (vs.n_vectors if p.weight_wrist is None else p.weight_wrist) if vs.n_pairs else p.weight_free)
        self._s2_a, self._s2_b = vs.finger_pairs

    def reset(self) -> None:
        self.projected[:] = False

    def update(self, v_human: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(reference vectors, weights) for this frame's human vectors (metres)."""
        n_pairs, n_thumb = self.vs.n_pairs, self.vs.n_thumb
        if not n_pairs:
            return v_human.copy(), self._w_wrist
        d = np.sqrt((v_human[:n_pairs] ** 2).sum(axis=1))
        proj = self.projected
        thumb = proj[:n_thumb]
        thumb[d[:n_thumb] < self.p.project_dist_m] = True
        thumb[d[:n_thumb] > self.p.escape_dist_m] = False
        proj[n_thumb:] = thumb[self._s2_a] & thumb[self._s2_b] & (d[n_thumb:] <= self.p.finger_pair_dist_m)
        weights = np.concatenate([np.where(proj, self._w_pinch, self.p.weight_free), self._w_wrist])
        ref = v_human.copy()
        scaled = v_human[:n_pairs] / (d[:, None] + 1e-6) * self._eta[:, None]
        ref[:n_pairs] = np.where(proj[:, None], scaled, v_human[:n_pairs])
        return ref, weights


class DexPilotObjective:
    """Value and analytic gradient of the objective above (numpy + pinocchio Jacobians).

    `set_frame` fixes one frame's references, weights and q_prev; calling the object then
    evaluates at q (the solver's hot loop). `evaluate` does both in one call.
    """

    def __init__(self, model: HandKinematics, vs: VectorSet, huber_delta_m: float, regularization: float) -> None:
        self.model = model
        self.vs = vs
        self.delta = huber_delta_m
        self.lam = regularization
        C = vs.C
        self._n = vs.n_vectors
        self._C_tips = np.ascontiguousarray(C[:, 1:] if vs.wrist else C)
        self._ref = np.zeros((self._n, 3))
        self._w = np.zeros(self._n)
        self._q_prev = np.zeros(model.nq)
        self._2lam_eye = 2.0 * regularization * np.eye(model.nq)
        # V = C [p_base; P]: the wrist is a constant column, moved to the reference side
        self._v_wrist = C[:, :1] * model.p_base if vs.wrist else np.zeros((self._n, 3))

    def set_frame(self, ref: np.ndarray, weights: np.ndarray, q_prev: np.ndarray) -> None:
        self._ref = ref - self._v_wrist  # the constant wrist column moves to the reference side
        self._w = weights * (1.0 / self._n)
        self._q_prev = q_prev

    def evaluate(self, q: np.ndarray, ref: np.ndarray, weights: np.ndarray, q_prev: np.ndarray,
                 grad: np.ndarray | None = None) -> float:
        self.set_frame(ref, weights, q_prev)
        return self(q, grad)

    def _residuals(self, q: np.ndarray):
        """(Jacobians k×3×nq, vector errors E n×3, their norms, q − q_prev, objective value) at q."""
        P, J = self.model.tips_and_jacobians(q)
        E = self._C_tips @ P - self._ref
        n = np.sqrt(np.einsum("ij,ij->i", E, E))
        d = self.delta
        # SmoothL1: n²/2δ below δ, n − δ/2 above; its derivative over n is 1/max(n, δ).
        h = np.where(n < d, (0.5 / d) * n * n, n - 0.5 * d)
        dq = q - self._q_prev
        return J, E, n, dq, float(self._w @ h) + self.lam * float(dq @ dq)

    def __call__(self, q: np.ndarray, grad: np.ndarray | None = None) -> float:
        J, E, n, dq, value = self._residuals(q)
        if grad is not None and grad.size:
            G_P = self._C_tips.T @ ((self._w / np.maximum(n, self.delta))[:, None] * E)
            grad[:] = G_P.ravel() @ J.reshape(-1, J.shape[-1]) + (2.0 * self.lam) * dq
        return value

    def robot_vectors(self, q: np.ndarray) -> np.ndarray:
        """The robot hand's vectors at q (solver joint order), in F."""
        return self._C_tips @ self.model.tips(q) + self._v_wrist

    def vector_cost(self, V: np.ndarray, ref: np.ndarray, weights: np.ndarray) -> float:
        """The vector term alone (what dex-retargeting's objective returns)."""
        n = np.sqrt(((V - ref) ** 2).sum(axis=1))
        h = np.where(n < self.delta, 0.5 * n * n / self.delta, n - 0.5 * self.delta)
        return float(weights @ h) / self._n

    def gauss_newton(self, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(value, gradient, Gauss–Newton Hessian) at q. The Huber terms enter as iteratively
        reweighted least squares: weight w_i / max(‖e_i‖, δ) on J_iᵀJ_i, exact inside the quadratic zone."""
        J, E, n, dq, value = self._residuals(q)
        c = self._w / np.maximum(n, self.delta)
        nq = J.shape[-1]
        JV = (self._C_tips @ J.reshape(len(J), -1)).reshape(-1, nq)  # vector Jacobians, (n·3) × nq
        c3 = np.repeat(c, 3)
        grad = (c3 * E.ravel()) @ JV + (2.0 * self.lam) * dq
        A = np.sqrt(c3)[:, None] * JV
        H = A.T @ A + self._2lam_eye
        return value, grad, H


@dataclass(frozen=True)
class DexPilotResult:
    q: np.ndarray  # solver joint order (HandKinematics.joint_names)
    objective: float
    evaluations: int
    ok: bool


class DexPilotSolver:
    """SLSQP over the objective, warm-started from the previous solution. One per hand stream.

    SLSQP alone needs ~14 evaluations per frame to converge to 1e-8 here: it starts its
    quasi-Newton model from the identity, while the XHand's joints differ in curvature by two
    orders of magnitude (a proximal joint swings a whole finger, an abduction joint barely moves
    a tip). Two things make it cheap without changing the problem:
    - two projected Gauss–Newton steps (bounds kept by freezing joints pushed against a limit,
      Armijo backtracking) move the warm start close to the optimum first;
    - SLSQP then runs in variables scaled by D = 1/sqrt(diag H_GN), the same box constraints.
    Result: ~9 evaluations per frame at ftol 1e-8, and on the same frames and warm starts the
    objective is never worse than dex-retargeting's beyond 1e-6 (tests/retarget).
    """

    GN_STEPS = 2

    def __init__(self, model: HandKinematics, p: HandParams, vs: VectorSet) -> None:
        self.model = model
        self.vs = vs
        self.objective = DexPilotObjective(model, vs, p.huber_delta_m, p.regularization)
        self.references = AdaptiveReferences(p, vs)
        self._opt = nlopt.opt(nlopt.LD_SLSQP, model.nq)
        self._opt.set_ftol_abs(p.ftol_abs)
        self._opt.set_maxeval(p.max_evaluations)
        self._opt.set_min_objective(self._f)
        self._D = np.ones(model.nq)
        self._evals = 0
        self._best_value = np.inf
        self._best_q: np.ndarray | None = None
        self._start: tuple[np.ndarray, float, np.ndarray] | None = None
        self.reset()

    def reset(self) -> None:
        self.references.reset()
        self.q_prev = (0.5 * (self.model.lower + self.model.upper)).copy()  # dex-retargeting's start

    def _f(self, y: np.ndarray, grad: np.ndarray) -> float:
        if self._start is not None and np.array_equal(y, self._start[0]):
            # SLSQP's first call is at the Gauss–Newton result, already evaluated
            _, value, g = self._start
            if grad.size:
                grad[:] = g * self._D
            return value
        x = y * self._D
        value = self.objective(x, grad)
        if grad.size:
            grad *= self._D
        self._evals += 1
        if value < self._best_value:
            self._best_value, self._best_q = value, x
        return value

    def _gauss_newton(self, x: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """A few projected Gauss–Newton steps from x: (point, value, gradient, diag(H)) at the end."""
        lo, hi, obj = self.model.lower, self.model.upper, self.objective
        f, g, H = obj.gauss_newton(x)
        self._evals += 1
        for _ in range(self.GN_STEPS):
            free = ~(((x <= lo) & (g > 0)) | ((x >= hi) & (g < 0)))
            step = np.zeros_like(x)
            step[free] = -np.linalg.solve(H[np.ix_(free, free)], g[free])
            t = 1.0
            while True:
                x_new = np.clip(x + t * step, lo, hi)
                f_new, g_new, H_new = obj.gauss_newton(x_new)  # the next step's model comes with it
                self._evals += 1
                if f_new <= f + 1e-4 * float(g @ (x_new - x)) or t < 1e-3:
                    break
                t *= 0.5
            if f_new >= f:
                break
            x, f, g, H = x_new, f_new, g_new, H_new
        return x, f, g, np.diag(H).copy()

    def solve(self, v_human: np.ndarray) -> DexPilotResult:
        ref, weights = self.references.update(v_human)
        x0 = np.clip(self.q_prev, self.model.lower, self.model.upper)
        self.objective.set_frame(ref, weights, x0)
        self._evals, self._best_value, self._best_q, self._start = 0, np.inf, None, None
        try:
            x1, f1, g1, diag = self._gauss_newton(x0)
        except np.linalg.LinAlgError:
            x1, f1, g1, diag = x0, self.objective(x0), None, np.ones_like(x0)
        if not (np.isfinite(f1) and np.isfinite(x1).all() and np.isfinite(diag).all()):
            return DexPilotResult(x0.copy(), float("nan"), self._evals, False)
        self._best_value, self._best_q = f1, x1
        self._D = 1.0 / np.sqrt(np.maximum(diag, 1e-9))
        lo, hi = self.model.lower / self._D, self.model.upper / self._D
        y1 = np.clip(x1 / self._D, lo, hi)  # rounding must not start SLSQP outside its box
        if g1 is not None:
            self._start = (y1, f1, g1)
        self._opt.set_lower_bounds(lo.tolist())
        self._opt.set_upper_bounds(hi.tolist())
        try:
            self._opt.optimize(y1)
        except (nlopt.RoundoffLimited, RuntimeError, ValueError):
            pass  # the best point evaluated so far stands
        # _best_value started at the finite f1 and only ever decreased: no failure is left here.
        # Scaling by D and back can leave q a few ulps outside a bound.
        q = np.clip(self._best_q, self.model.lower, self.model.upper)
        self.q_prev = q
        return DexPilotResult(q, self._best_value, self._evals, True)
