"""Retargeting quality beyond DexPilot: pinches that close, per-finger scales, and joint targets a
hand can follow. Pure numpy on arrays; the hand branch calls them in this order:

1. `scale_fingers`: each finger's landmarks scaled about the wrist by its own factor (an
   operator's calibration: `calibrate_finger_scales`);
2. DexPilot (dexpilot.py), unchanged;
3. `close_pinches`: the pinched thumb–finger pairs closed by Gauss–Newton over those fingers'
   joints only, near the DexPilot solution — DexPilot alone leaves ~7 mm between tips because the
   wrist vectors and the regulariser pull against the pinch term;
4. `OneEuro` instead of the EMA: little lag when the hand moves, strong smoothing when it is still;
5. then levr_log/retarget/limiter.py: velocity and acceleration within the hand's limits.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

# MediaPipe landmarks of each finger's chain, by its tip: thumb 1–4, index 5–8, ..., little 17–20.
CHAINS = {4: (1, 2, 3, 4), 8: (5, 6, 7, 8), 12: (9, 10, 11, 12), 16: (13, 14, 15, 16), 20: (17, 18, 19, 20)}


def scale_fingers(p: np.ndarray, human_tips: tuple[int, ...], scales: np.ndarray) -> np.ndarray:
    """Landmarks [21, 3] (wrist at the origin) with finger i's chain scaled by scales[i] about the wrist."""
    out = p.copy()
    for tip, s in zip(human_tips, scales, strict=True):
        idx = list(CHAINS[tip])
        out[idx] = p[idx] * s
    return out


def straightness(p: np.ndarray, tip: int) -> float:
    """|base → tip| over the chain's length: 1 for a straight finger."""
    c = (0, *CHAINS[tip]) if tip != 4 else CHAINS[tip]
    seg = np.linalg.norm(np.diff(p[list(c)], axis=0), axis=1).sum()
    return float(np.linalg.norm(p[c[-1]] - p[c[0]]) / max(seg, 1e-9))


def calibrate_finger_scales(frames: np.ndarray, human_tips: tuple[int, ...], robot_lengths_m: np.ndarray,
                            keep: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Per-finger scales from an open flat hand: (scales, the human wrist → tip lengths used).

    `frames` [n, 21, 3] are preprocessed landmarks (MANO frame, global scale applied); the `keep`
    fraction of frames whose fingers are straightest stands for "open and flat", and each finger's
    median wrist → tip length there is matched to the robot's (`robot_lengths_m`, straight hand)."""
    if len(frames) == 0:
        raise ValueError("no tracking frames to calibrate from")
    s = np.array([[straightness(f, t) for t in human_tips] for f in frames]).mean(axis=1)
    n = max(1, int(math.ceil(keep * len(frames))))
    best = frames[np.argsort(-s, kind="stable")[:n]]
    human = np.array([np.median(np.linalg.norm(best[:, t], axis=1)) for t in human_tips])
    return robot_lengths_m / human, human


def close_pinches(q: np.ndarray, pinched: np.ndarray, tips_and_jacobians: Callable, lower: np.ndarray,
                  upper: np.ndarray, iterations: int, weight_pose: float) -> np.ndarray:
    """q with each pinched pair (thumb = tip 0, pair k = tip k + 1) brought together: Gauss–Newton on
    Σ‖p_thumb − p_k‖² + weight_pose ‖q − q_start‖² over the joints that move those tips, in bounds."""
    pairs = np.flatnonzero(pinched)
    if not pairs.size:
        return q
    q0, x = q, q.copy()
    P, J = tips_and_jacobians(x)
    moving = np.zeros(len(q), dtype=bool)
    for k in pairs:
        moving |= np.abs(J[0]).sum(axis=0) + np.abs(J[k + 1]).sum(axis=0) > 0
    idx = np.flatnonzero(moving)
    for it in range(iterations):
        if it:
            P, J = tips_and_jacobians(x)
        r = np.concatenate([P[0] - P[k + 1] for k in pairs])
        Jr = np.concatenate([J[0][:, idx] - J[k + 1][:, idx] for k in pairs])
        g = Jr.T @ r + weight_pose * (x[idx] - q0[idx])
        # Joints at a bound that the step would push further out are held (a projected step):
        # clipping a full step instead stalls on the bound.
        xi = x[idx]
        free = ~(((xi <= lower[idx]) & (g > 0)) | ((xi >= upper[idx]) & (g < 0)))
        if not free.any():
            break
        f_idx = idx[free]
        Jf = Jr[:, free]
        H = Jf.T @ Jf + weight_pose * np.eye(len(f_idx))
        step = -np.linalg.solve(H, g[free])
        cost = float(r @ r) + weight_pose * float((x - q0) @ (x - q0))
        for _ in range(6):  # backtracking: a step must lower the cost, or it is halved
            trial = x.copy()
            trial[f_idx] = np.clip(x[f_idx] + step, lower[f_idx], upper[f_idx])
            Pt = tips_and_jacobians(trial)[0]
            rt = np.concatenate([Pt[0] - Pt[k + 1] for k in pairs])
            if float(rt @ rt) + weight_pose * float((trial - q0) @ (trial - q0)) < cost:
                x = trial
                break
            step *= 0.5
        else:
            break
    return x


class OneEuro:
    """One-Euro filter per joint (Casiez, Roussel, Vogel 2012): cut-off = min_cutoff + β |ẋ̂|."""

    def __init__(self, min_cutoff_hz: float, beta: float, d_cutoff_hz: float) -> None:
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff_hz, beta, d_cutoff_hz
        self.reset()

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._dx = None
        self._t = 0.0

    @staticmethod
    def _alpha(cutoff: np.ndarray | float, dt: float) -> np.ndarray | float:
        tau = 1.0 / (2.0 * math.pi * cutoff)
        return 1.0 / (1.0 + tau / dt)

    def __call__(self, x: np.ndarray, t_s: float) -> np.ndarray:
        if self._x is None or t_s <= self._t:
            if self._x is None:
                self._x, self._dx = x.copy(), np.zeros_like(x)
            self._t = max(t_s, self._t)
            return self._x.copy()  # a repeated or out-of-order time carries no new information
        dt = t_s - self._t
        dx = (x - self._x) / dt
        a_d = self._alpha(self.d_cutoff, dt)
        self._dx = a_d * dx + (1 - a_d) * self._dx
        a = self._alpha(self.min_cutoff + self.beta * np.abs(self._dx), dt)
        self._x = a * x + (1 - a) * self._x
        self._t = t_s
        return self._x.copy()
