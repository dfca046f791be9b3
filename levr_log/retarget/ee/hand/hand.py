"""Hand branch: Quest landmarks → the reference vectors of the embodiment's hand → joint targets.

Steps (spec/retargeting.md, hand branch):
1. wrist-local Unity landmarks (left-handed) → right-handed by mirroring x; scale;
2. express them in the MANO/operator frame (z to the fingers, y to the thumb, x out of the palm —
   the XHand `base_link` axes): either the reference's estimate from points 0/5/9 (SVD plane of
   wrist, index MCP, middle MCP, then OPERATOR2MANO) or the app's own wrist-local axes;
3. little-finger compensation when the app sent the shifted pinky (points one joint short);
4. the vectors the embodiment's hand matches (levr_log/embodiment: `retargeting`): DexPilot's
   fingertip pairs and wrist → fingertip vectors for the fingers it has (thumb first), or a
   dex-retargeting `vector` / `position` set; scaled by the hand's size relative to a human's.

A left hand is retargeted onto the right-hand model by mirroring it (y → −y in its MANO frame):
the mirror image of a left hand is a right hand, and the joint angles of mirror-symmetric hands
are equal. Hardware conventions (e.g. the sign of the index abduction on a real hand) belong to
the hand backend, not here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from levr_log.embodiment import Robot
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget.ee.hand.dexpilot import DexPilotSolver, VectorSet
from levr_log.retarget.ee.hand.kinematics import HandKinematics
from levr_log.retarget.ee.hand.quality import OneEuro, close_pinches, scale_fingers
from levr_log.retarget.limiter import RateLimiter
from levr_log.retarget.params import HandParams, ParamsError

# MediaPipe indices of the wrist and the fingertips (thumb, index, middle, ring, little).
WRIST = 0
TIPS = (4, 8, 12, 16, 20)

OPERATOR2MANO = {
    "right": np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "left": np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
}
# The app's wrist-local axes after mirroring x (x radial, y dorsal, z distal) → MANO axes
# (x palmar, y radial, z distal), as a right-multiplied matrix like OPERATOR2MANO.
LOCAL2MANO = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_MIRROR_X = np.array([-1.0, 1.0, 1.0])
_MIRROR_Y = np.array([1.0, -1.0, 1.0])




def unity_to_right_handed(p_unity: np.ndarray) -> np.ndarray:
    """Mirror x: the wrist-local Unity (left-handed) points as right-handed coordinates."""
    p = np.array(p_unity, dtype=float)
    p[:, 0] = -p[:, 0]
    return p


def wrist_frame_svd(p: np.ndarray) -> np.ndarray:
    """Rotation (columns x, n, z) from wrist, index MCP and middle MCP (points 0, 5, 9).

    x points from the middle MCP to the wrist, made orthogonal to the plane normal n of the three
    points; z = x × n; n and z flip so that z points from the middle MCP towards the index MCP.
    The reference takes n from an SVD of the centred points; for three points that is exactly the
    normal of the plane through them, computed here as a cross product (same frame, 10× cheaper).
    """
    w, i, m = p[0].tolist(), p[5].tolist(), p[9].tolist()
    a = (i[0] - w[0], i[1] - w[1], i[2] - w[2])  # wrist → index MCP
    b = (m[0] - w[0], m[1] - w[1], m[2] - w[2])  # wrist → middle MCP
    n = _unit(_cross(a, b))
    x = (-b[0], -b[1], -b[2])  # middle MCP → wrist
    d = x[0] * n[0] + x[1] * n[1] + x[2] * n[2]
    x = _unit((x[0] - d * n[0], x[1] - d * n[1], x[2] - d * n[2]))
    z = _cross(x, n)
    if z[0] * (a[0] - b[0]) + z[1] * (a[1] - b[1]) + z[2] * (a[2] - b[2]) < 0:
        n, z = (-n[0], -n[1], -n[2]), (-z[0], -z[1], -z[2])
    return np.array([x, n, z]).T


def _cross(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float]:
    # np.cross costs ~15 µs on 3-vectors; this runs once per frame in the hot path.
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(v: tuple[float, ...]) -> tuple[float, float, float]:
    k = 1.0 / math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] * k, v[1] * k, v[2] * k)


def to_mano(p_rh: np.ndarray, side: str, wrist_frame: str) -> np.ndarray:
    """Right-handed wrist-local points → the MANO frame of a *right* hand (left hands mirrored)."""
    p = p_rh - p_rh[WRIST]
    if wrist_frame == "local":
        if side == "left":
            p = p * _MIRROR_X  # the mirror image of a left hand is a right hand
        return p @ LOCAL2MANO
    p = p @ wrist_frame_svd(p) @ OPERATOR2MANO[side]
    return p * _MIRROR_Y if side == "left" else p


def compensate_pinky(p: np.ndarray, extension_range_m: tuple[float, float],
                     gamma_range: tuple[float, float]) -> np.ndarray:
    """Stretch the little finger 17→18→19→20 by γ ∈ gamma_range, more the straighter it is.

    The reference applied this to data from app builds that sent the little finger one joint short
    (no tip); it makes up part of the missing length. γ grows linearly with ‖p20 − p17‖ over
    extension_range_m.
    """
    lo, hi = extension_range_m
    g_lo, g_hi = gamma_range
    r = min(max((float(np.linalg.norm(p[20] - p[17])) - lo) / (hi - lo), 0.0), 1.0)
    gamma = g_lo + (g_hi - g_lo) * r
    out = p.copy()
    for k in (18, 19, 20):
        out[k] = out[k - 1] + gamma * (p[k] - p[k - 1])
    return out


def human_vectors(p_mano: np.ndarray, origin: np.ndarray, task: np.ndarray) -> np.ndarray:
    """The reference vectors of a hand in its MANO frame: task − origin points (MediaPipe indices)."""
    return p_mano[task] - p_mano[origin]


def preprocess(landmarks_unity: np.ndarray, *, side: str, scale: float, wrist_frame: str,
               pinky: tuple[tuple[float, float], tuple[float, float]] | None) -> np.ndarray:
    """Landmarks (21×3, wrist-local Unity) → scaled MANO-frame points (21×3) of a right hand.

    `pinky` = (extension range, γ range) to compensate a shifted little finger, else None. The
    compensation runs before scaling: its thresholds are lengths of the human hand.
    """
    p = unity_to_right_handed(landmarks_unity)
    if pinky is not None:
        p = compensate_pinky(p, *pinky)
    return to_mano(p, side, wrist_frame) * scale


@dataclass(frozen=True)
class HandOutput:
    """One end-effector result; joint vectors in the embodiment's order (`Robot.ee_joints`)."""

    q: np.ndarray  # filtered targets, rad (m for prismatic joints)
    q_raw: np.ndarray  # optimiser (or mapping) solution
    hold: int
    objective: float = 0.0
    evaluations: int = 0
    fingertip_error_mm: float = 0.0  # mean over the vectors, commanded hand vs (scaled) human
    pinch_error_mm: tuple[float, ...] = ()  # thumb–each finger: robot − intended distance
    projected_pairs: int = 0
    limit_hits: int = 0
    pinch_distance_mm: tuple[float, ...] = ()  # robot thumb–each finger distance
    pinched: tuple[bool, ...] = ()  # which of those pairs are pinched (projected)


class HandBranch:
    """Landmarks → filtered joint targets of the embodiment's hand, with per-frame quality
    numbers. Stateful."""

    def __init__(self, p: HandParams, side: str, robot: Robot) -> None:
        self.p = p
        self.side = side
        t = robot.hand.targets
        if t.kind == "dexpilot":
            links, vs = t.tips, VectorSet.dexpilot(len(t.tips))
            human = np.array((WRIST, *t.human_tips))
            self.human_origin, self.human_task = human[vs.origin], human[vs.task]
        elif t.kind == "vector":
            links = tuple(dict.fromkeys(t.origin_links + t.task_links))
            vs = VectorSet.fixed([links.index(n) for n in t.origin_links], [links.index(n) for n in t.task_links], False)
            self.human_origin, self.human_task = np.array(t.human_origin), np.array(t.human_task)
        else:  # position: wrist (F's origin) → each link
            links = t.tips
            vs = VectorSet.fixed(np.zeros(len(links), int), np.arange(1, len(links) + 1), True)
            self.human_origin, self.human_task = np.zeros(len(links), int), np.array(t.human_tips)
        self.model = HandKinematics(robot, links)
        self.solver = DexPilotSolver(self.model, p, vs)
        self._n_thumb = vs.n_thumb
        self._scale = p.scale * robot.hand.hand_scale
        self._pinky = (tuple(p.pinky_extension_range_m), tuple(p.pinky_gamma_range))
        self._home = np.asarray(robot.home_ee, dtype=float)
        self._human_tips = tuple(t.human_tips) if t.kind == "dexpilot" else ()
        self._finger_scales = None
        if p.finger_scales is not None:
            if t.kind != "dexpilot" or len(p.finger_scales) != len(t.human_tips):
                raise ParamsError(f"hand.finger_scales has {len(p.finger_scales)} values, but {robot.name}'s hand "
                                  f"matches {len(t.human_tips) if t.kind == 'dexpilot' else 'no'} fingers by DexPilot")
            self._finger_scales = np.asarray(p.finger_scales, dtype=float)
        e = p.one_euro
        self._one_euro = OneEuro(e.min_cutoff_hz, e.beta, e.d_cutoff_hz) if e is not None else None
        lim, order = robot.ee_limits, self.model.from_ee
        self._limiter = RateLimiter(lim.v_max[order], lim.a_max[order]) if p.within_limits else None
        self.reset()

    def reset(self) -> None:
        self.solver.reset()
        for f in (self._one_euro, self._limiter):
            if f is not None:
                f.reset()
        self._q_filt: np.ndarray | None = None  # solver order
        self._q_raw: np.ndarray | None = None

    def _pinky_for(self, pinky_shifted: bool) -> tuple | None:
        mode = self.p.pinky_compensation
        return self._pinky if mode == "on" or (mode == "auto" and pinky_shifted) else None

    def step(self, landmarks_unity: np.ndarray, pinky_shifted: bool, t_s: float = 0.0) -> HandOutput:
        """`t_s`: the frame's time in seconds (since the stream began: only differences matter), for the
        time-aware filters."""
        P = preprocess(landmarks_unity, side=self.side, scale=self._scale, wrist_frame=self.p.wrist_frame,
                       pinky=self._pinky_for(pinky_shifted))
        if self._finger_scales is not None:
            P = scale_fingers(P, self._human_tips, self._finger_scales)
        v_human = human_vectors(P, self.human_origin, self.human_task)
        res = self.solver.solve(v_human)
        if not res.ok:
            return self.hold(pb.HOLD_OPTIMIZER_FAILED)
        proj = self.solver.references.projected
        nt = self._n_thumb
        q = res.q
        c = self.p.pinch_closure
        if c is not None and proj[:nt].any():
            m = self.model
            q = close_pinches(q, proj[:nt], m.tips_and_jacobians, m.lower, m.upper, c.iterations, c.weight_pose)
        if self._one_euro is not None:
            q_filt = self._one_euro(q, t_s)
        else:
            a = self.p.filter_alpha
            q_filt = q.copy() if self._q_filt is None else a * q + (1.0 - a) * self._q_filt
        if self._limiter is not None:
            q_filt = self._limiter(q_filt, t_s)
        self._q_filt, self._q_raw = q_filt, res.q
        # Quality of what is commanded (the filtered pose), against what the human did.
        V = self.solver.objective.robot_vectors(q_filt)
        err = np.sqrt(((V - v_human) ** 2).sum(axis=1))
        d_robot = np.sqrt((V[:nt] ** 2).sum(axis=1))
        d_target = np.where(proj[:nt], self.p.eta1_m, np.sqrt((v_human[:nt] ** 2).sum(axis=1)))
        m = self.p.limit_margin_rad
        hits = int(((q_filt - self.model.lower < m) | (self.model.upper - q_filt < m)).sum())
        to_ee = self.model.to_ee
        return HandOutput(q_filt[to_ee], res.q[to_ee], pb.HOLD_NONE, res.objective, res.evaluations,
                          float(err.mean()) * 1e3, tuple((d_robot - d_target) * 1e3), int(proj.sum()), hits,
                          tuple(d_robot * 1e3), tuple(bool(b) for b in proj[:nt]))

    def hold(self, reason: int) -> HandOutput:
        """Repeat the last targets (the hand's home pose before the first frame) — never zeros."""
        to_ee = self.model.to_ee
        q = self._home.copy() if self._q_filt is None else self._q_filt[to_ee]
        q_raw = q if self._q_raw is None else self._q_raw[to_ee]
        return HandOutput(q, q_raw, reason)
