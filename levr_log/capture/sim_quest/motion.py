"""Synthetic operator motions: what a stand-in Quest streams.

A motion is a timeline of keyframes (wrist displacement, wrist yaw, hand pose) blended with a
smoothstep, plus deterministic tracking noise. Displacements are written in the *robot base*
frame (x forward, y left, z up) because that is how a task is thought about, and converted to the
Unity world the headset reports with the reference's VR→base matrix M (Unity Δ = Mᵀ · robot Δ).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from levr_log.capture.sim_quest import hand as H
from levr_log.retarget.frames import quat_mul

# p_robot = M · p_unity (spec/quest-protocol.md): Unity z → robot x, −x → y, y → z.
M_UNITY_TO_ROBOT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

# Where the operator's hands rest in the headset's world frame (metres, Unity axes).
RIGHT_WRIST_HOME_UNITY = np.array([0.18, 1.05, 0.32])
LEFT_WRIST_HOME_UNITY = np.array([-0.22, 0.95, 0.28])


@dataclass(frozen=True)
class SyntheticFrame:
    t_s: float
    side: str  # "left" | "right"
    p_wrist: np.ndarray  # (3,) wrist position, Unity world, metres
    q_wrist: np.ndarray  # (4,) wrist orientation (x, y, z, w), Unity world
    landmarks: np.ndarray  # (21, 3) wrist-local Unity frame, metres
    left_fist: str  # legacy clutch gesture of the left hand: "open" | "closed"


@dataclass(frozen=True)
class Keyframe:
    t_s: float
    d_robot: tuple[float, float, float]  # wrist displacement from home, robot base axes, metres
    yaw_deg: float  # rotation about the vertical axis (robot z / Unity y)
    pose: H.HandPose
    roll_deg: float = 0.0  # pronation about the forearm axis (robot x / Unity z)
    # The operator holds this pose until the robot has caught up, then goes on (lockstep collection,
    # which sees the robot; a free-running stand-in streams on): a grasp or a release starts from
    # where the robot is, not from where the script says it should be by now.
    wait: bool = False


def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def _quat_unity(yaw_deg: float, roll_deg: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of yaw about Unity +y then roll about Unity +z.

    Unity is left-handed: a positive angle about +y turns +z towards +x (clockwise seen from
    above), which is what its Quaternion.Euler would report.
    """
    y, r = np.radians(yaw_deg) / 2, np.radians(roll_deg) / 2
    qy = np.array([0.0, np.sin(y), 0.0, np.cos(y)])
    qr = np.array([0.0, 0.0, np.sin(r), np.cos(r)])
    return quat_mul(qy, qr)


class Motion:
    """A looping keyframe motion of the right hand, with an idle left hand."""

    def __init__(
        self,
        keyframes: Sequence[Keyframe],
        *,
        seed: int = 0,
        noise_m: float = 0.0008,
        pinky_shifted: bool = False,
        loop: bool = True,
        clutch: Sequence[tuple[float, float]] = (),
    ) -> None:
        if len(keyframes) < 2 or any(b.t_s <= a.t_s for a, b in zip(keyframes, keyframes[1:], strict=False)):
            raise ValueError("a motion needs at least two keyframes with increasing times")
        self.keyframes = tuple(keyframes)
        self.seed = seed
        self.noise_m = noise_m
        self.pinky_shifted = pinky_shifted
        self.loop = loop
        self.clutch = tuple(clutch)  # (start, end) seconds with the left fist closed

    @property
    def duration_s(self) -> float:
        return self.keyframes[-1].t_s

    @property
    def waits_s(self) -> tuple[float, ...]:
        """The script times the operator waits at for the robot (keyframes with `wait`)."""
        return tuple(k.t_s for k in self.keyframes if k.wait)

    def _blend(self, t: float) -> tuple[np.ndarray, float, float, H.HandPose]:
        if self.loop:
            t = t % self.duration_s
        kf = self.keyframes
        if t <= kf[0].t_s:
            k = kf[0]
            return np.array(k.d_robot), k.yaw_deg, k.roll_deg, k.pose
        for a, b in zip(kf, kf[1:], strict=False):
            if t <= b.t_s:
                s = _smoothstep((t - a.t_s) / (b.t_s - a.t_s))
                d = np.array(a.d_robot) + (np.array(b.d_robot) - np.array(a.d_robot)) * s
                return (d, a.yaw_deg + (b.yaw_deg - a.yaw_deg) * s, a.roll_deg + (b.roll_deg - a.roll_deg) * s,
                        a.pose.lerp(b.pose, s))
        k = kf[-1]
        return np.array(k.d_robot), k.yaw_deg, k.roll_deg, k.pose

    def _rng(self, t_s: float, side: str) -> np.random.Generator:
        return np.random.default_rng([self.seed, int(round(t_s * 1e6)), 0 if side == "left" else 1])

    def frame(self, t_s: float, side: str = "right") -> SyntheticFrame:
        """The frame at time `t_s` (deterministic: same t → same numbers)."""
        rng = self._rng(t_s, side)
        fist = "closed" if any(a <= t_s < b for a, b in self.clutch) else "open"
        if side == "right":
            d_robot, yaw, roll, pose = self._blend(t_s)
            p = RIGHT_WRIST_HOME_UNITY + M_UNITY_TO_ROBOT.T @ d_robot
            q = _quat_unity(yaw, roll)
        elif side == "left":
            # The left hand idles near the body, breathing slightly; it can make a fist (clutch).
            p = LEFT_WRIST_HOME_UNITY + np.array([0.0, 0.01 * np.sin(0.8 * t_s), 0.0])
            q = _quat_unity(-10.0, 0.0)
            pose = H.fist_pose() if fist == "closed" else H.RELAXED
        else:
            raise ValueError(f"side must be 'left' or 'right', not {side!r}")
        pts = H.landmarks(pose, side=side, pinky_shifted=self.pinky_shifted)
        if self.noise_m > 0:
            p = p + rng.normal(0.0, self.noise_m, 3)
            pts = pts + rng.normal(0.0, self.noise_m, pts.shape)
            pts[0] = 0.0  # landmark 0 is the wrist-local origin by definition
            q = q + rng.normal(0.0, 0.002, 4)
            q = q / np.linalg.norm(q)
        return SyntheticFrame(t_s=t_s, side=side, p_wrist=p, q_wrist=q, landmarks=pts, left_fist=fist)


def orange_cube(**kwargs) -> Motion:
    """The orange-cube task as a gesture (≈12 s): reach, close, carry, open — the stand-in's script that the
    protocol, retargeting and embodiment tests share. Its hand stops above the cube and never lifts it:
    `pick_cube` is the one that does.

    Displacements assume the robot starts at the XHand home pose with the cube ahead and below
    the palm and the bin to the robot's right (−y).
    """
    op, re, gr = H.OPEN, H.RELAXED, H.grasp_pose()
    k = [
        Keyframe(0.0, (0.0, 0.0, 0.0), 0.0, re),
        Keyframe(1.0, (0.0, 0.0, 0.0), 0.0, re),
        Keyframe(3.0, (0.16, 0.0, -0.12), 0.0, op),  # reach over the cube, hand opening
        Keyframe(4.2, (0.16, 0.0, -0.26), 0.0, op),  # descend around it
        Keyframe(5.2, (0.16, 0.0, -0.26), 0.0, gr),  # close the grasp
        Keyframe(6.2, (0.16, 0.0, -0.10), 0.0, gr),  # lift
        Keyframe(8.2, (0.10, -0.25, -0.08), -25.0, gr, 10.0),  # carry to the bin
        Keyframe(9.0, (0.10, -0.25, -0.12), -25.0, gr, 10.0),
        Keyframe(9.8, (0.10, -0.25, -0.12), -25.0, op, 10.0),  # release
        Keyframe(11.8, (0.0, 0.0, 0.0), 0.0, re),  # back home
        Keyframe(12.5, (0.0, 0.0, 0.0), 0.0, re),
    ]
    return Motion(k, **kwargs)


FREE_HOLD_S = 1.5  # a stand-in that cannot see the robot holds this long at each wait (lockstep: 0.5–2 s)


def pick_cube(*, cube_offset_m: tuple[float, float] = (0.0, 0.0), variation: int | None = None,
              hold_s: float = 0.0, **kwargs) -> Motion:
    """Pick the orange cube from the table and drop it into the blue bin, then come back (12.5 s) — the
    motion `levr collect` and the demo use, measured to succeed (docs/evaluation.md).

    Written for the Franka + XHand at its home pose with the cube at the scene's spot (ahead, to
    the left) and the bin to the right (−y): the palm turns down (pronation 90°) on the way, the
    hand comes down over the cube with its fingers pointing right, closes around it, lifts, carries
    it over the bin and opens. Over the cube, around it, with the grasp closed and over the bin the
    operator waits for the robot (in lockstep collection); `hold_s` instead holds a fixed time at each
    wait, for a stand-in that cannot see the robot (`levr sim-quest`, the demo). Measured in lockstep
    (`levr collect`): the cube ends in the bin.
    `cube_offset_m`: where the cube lies relative to the scene's spot (robot base x, y) — the
    operator sees it and reaches there. `variation`: a seed for how this operator differs from the
    script on this attempt (pace, aim, depth, drop point); None is the script itself.
    """
    op, re, gr = H.OPEN, H.RELAXED, H.grasp_pose()
    dx, dy = cube_offset_m
    pace, aim, depth, drop = 1.0, np.zeros(2), 0.0, np.zeros(2)
    if variation is not None:
        rng = np.random.default_rng([0x0BE7, int(variation)])
        pace = rng.uniform(0.92, 1.08)  # slower or quicker than the script
        aim = rng.normal(0.0, 0.004, 2)  # where the palm ends up over the cube (m)
        depth = rng.normal(0.0, 0.004)  # how far the hand comes down around it (m)
        drop = rng.uniform(-0.015, 0.015, 2)  # where over the bin the hand opens (m)
    gx, gy, gz = 0.168 + dx + aim[0], 0.209 + dy + aim[1], -0.467 + depth  # wrist over the cube
    bx, by, bz = 0.183 + drop[0], -0.131 + drop[1], -0.362  # wrist over the bin
    pro = 90.0  # palm down
    k = [
        Keyframe(0.0, (0.0, 0.0, 0.0), 0.0, re),
        Keyframe(0.5, (0.0, 0.0, 0.0), 0.0, re),
        Keyframe(2.5, (gx, gy, gz + 0.14), 0.0, op, pro, wait=True),  # high over the cube, palm down, hand open
        Keyframe(3.7, (gx, gy, gz), 0.0, op, pro, wait=True),  # down around it
        Keyframe(4.7, (gx, gy, gz), 0.0, gr, pro, wait=True),  # close the grasp
        Keyframe(5.7, (gx, gy, gz + 0.15), 0.0, gr, pro),  # lift
        Keyframe(6.5, (gx, gy, gz + 0.15), 0.0, gr, pro),
        Keyframe(8.5, (bx, by, bz), 0.0, gr, pro),  # carry over the bin
        Keyframe(9.3, (bx, by, bz), 0.0, gr, pro, wait=True),
        Keyframe(10.1, (bx, by, bz), 0.0, op, pro),  # release
        Keyframe(11.8, (0.0, 0.0, 0.0), 0.0, re),  # back home
        Keyframe(12.5, (0.0, 0.0, 0.0), 0.0, re),
    ]
    if pace != 1.0:
        k = [replace(f, t_s=f.t_s * pace) for f in k]
    if hold_s > 0:
        held, shift = [], 0.0
        for f in k:
            held.append(replace(f, t_s=f.t_s + shift))
            if f.wait:
                shift += hold_s
                held.append(replace(f, t_s=f.t_s + shift, wait=False))
        k = held
    return Motion(k, **kwargs)


def pinch_cycle(**kwargs) -> Motion:
    """The wrist still, the thumb touching each finger in turn, with open hand in between (≈9 s)."""
    k = [Keyframe(0.0, (0.0, 0.0, 0.0), 0.0, H.OPEN)]
    t = 0.0
    for f in H.FINGERS:
        k.append(Keyframe(t + 0.6, (0.0, 0.0, 0.0), 0.0, H.pinch_pose(f)))
        k.append(Keyframe(t + 1.2, (0.0, 0.0, 0.0), 0.0, H.pinch_pose(f)))
        k.append(Keyframe(t + 1.8, (0.0, 0.0, 0.0), 0.0, H.OPEN))
        t += 1.8
    k.append(Keyframe(t + 0.6, (0.0, 0.0, 0.0), 0.0, H.fist_pose()))
    k.append(Keyframe(t + 1.2, (0.0, 0.0, 0.0), 0.0, H.OPEN))
    return Motion(k, **kwargs)


def pick_cube_free(**kwargs) -> Motion:
    """`pick_cube` for a stand-in that streams on its own clock: a fixed hold at each wait."""
    return pick_cube(hold_s=FREE_HOLD_S, **kwargs)


MOTIONS = {"orange_cube": orange_cube, "pick_cube": pick_cube_free, "pinch_cycle": pinch_cycle}
