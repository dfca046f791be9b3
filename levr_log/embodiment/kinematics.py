"""Kinematics of a URDF through Pinocchio, reduced to the joints levr drives.

`Chain` is a Pinocchio model of a URDF with every joint but the chosen ones locked, and with mimic
joints (which Pinocchio reads as independent) driven from their leaders: q_full = A·q + b, so a
Jacobian with respect to the driven joints is J_full·A. Joint vectors are in the caller's order
(by name), never Pinocchio's tree order. Continuous joints are read as revolute with a ±2π range
(one coordinate each, like every other joint here). Numpy in, numpy out; metres, radians.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from levr_log.embodiment.urdf import Urdf, UrdfError
from levr_log.models.description import transform

_CONTINUOUS = re.compile(r'type\s*=\s*"continuous"')


def _as_revolute(text: str) -> str:
    """Continuous joints as revolute over ±2π (Pinocchio gives continuous joints two coordinates)."""
    if not _CONTINUOUS.search(text):
        return text
    import xml.etree.ElementTree as ET

    root = ET.fromstring(text)
    for j in root.findall("joint"):
        if j.get("type") == "continuous":
            j.set("type", "revolute")
            lim = j.find("limit")
            if lim is None:
                lim = ET.SubElement(j, "limit", effort="0", velocity="0")
            lim.set("lower", repr(-2 * math.pi))
            lim.set("upper", repr(2 * math.pi))
    return ET.tostring(root, encoding="unicode")


class Chain:
    def __init__(self, urdf: Urdf, joints: Sequence[str], locked: dict[str, float] | None = None) -> None:
        try:
            full = pin.buildModelFromXML(_as_revolute(urdf.text))
        except Exception as e:  # noqa: BLE001 — Pinocchio raises RuntimeError/ValueError with C++ text
            raise UrdfError(f"{urdf.path}: Pinocchio cannot read it ({str(e).splitlines()[0][:120]})") from None
        self.urdf = urdf
        self.joints = tuple(joints)
        keep = set(self.joints)
        followers = {m.joint: m for m in urdf.mimic.values() if m.leader in keep or m.leader in urdf.mimic}
        keep |= set(followers)
        unknown = [n for n in self.joints if not full.existJointName(n)]
        if unknown:
            raise UrdfError(f"{urdf.path.name}: has no movable joint {unknown[0]!r}")
        q_ref = pin.neutral(full)
        for n, v in (locked or {}).items():
            if full.existJointName(n):
                q_ref[full.joints[full.getJointId(n)].idx_q] = v
        lock = [full.getJointId(full.names[i]) for i in range(1, full.njoints) if full.names[i] not in keep]
        self.model = pin.buildReducedModel(full, lock, q_ref) if lock else full
        self.data = self.model.createData()
        m = self.model
        names = [m.names[i] for i in range(1, m.njoints)]
        self._idx = {n: m.joints[m.getJointId(n)].idx_q for n in names}
        # q_full = A q + b over the kept joints (driven first-class, mimic followers from leaders)
        nq = m.nq
        self.A = np.zeros((nq, len(self.joints)))
        self.b = np.zeros(nq)
        col = {n: i for i, n in enumerate(self.joints)}
        for n in names:
            r = self._idx[n]
            if n in col:
                self.A[r, col[n]] = 1.0
            else:
                leader, mult, off = n, 1.0, 0.0
                while leader in followers:  # a chain of mimics resolves to a driven joint
                    mm = followers[leader]
                    mult, off = mult * mm.multiplier, off * mm.multiplier + mm.offset
                    leader = mm.leader
                if leader not in col:
                    raise UrdfError(f"{urdf.path.name}: joint {n} mimics {leader!r}, which levr does not drive")
                self.A[r, col[leader]] = mult
                self.b[r] = off
        self.lower = np.array([m.lowerPositionLimit[self._idx[n]] for n in self.joints])
        self.upper = np.array([m.upperPositionLimit[self._idx[n]] for n in self.joints])

    @property
    def dof(self) -> int:
        return len(self.joints)

    def full_q(self, q: np.ndarray) -> np.ndarray:
        return self.A @ np.asarray(q, dtype=float) + self.b

    def frame_id(self, link: str) -> int:
        if not self.model.existFrame(link):
            raise UrdfError(f"{self.urdf.path.name}: has no link {link!r}")
        return self.model.getFrameId(link)

    def placement(self, q: np.ndarray, frame: int) -> np.ndarray:
        """4×4 pose of a frame in the model's root frame."""
        pin.framesForwardKinematics(self.model, self.data, self.full_q(q))
        return np.array(self.data.oMf[frame].homogeneous)

    def placements(self, q: np.ndarray, frames: Sequence[int]) -> list[np.ndarray]:
        pin.forwardKinematics(self.model, self.data, self.full_q(q))
        return [np.array(pin.updateFramePlacement(self.model, self.data, f).homogeneous) for f in frames]

    def positions_and_jacobians(self, q: np.ndarray, frames: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Positions [k, 3] of frames in the root frame and their position Jacobians [k, 3, dof]
        with respect to the driven joints."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, self.full_q(q))
        P = np.array([pin.updateFramePlacement(m, d, f).translation for f in frames])
        J = np.array([pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)[:3] @ self.A for f in frames])
        return P, J

    def pose_and_jacobian(self, q: np.ndarray, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """4×4 pose of a frame and its 6×dof Jacobian (linear at the frame origin, then angular;
        world-aligned axes) with respect to the driven joints."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, self.full_q(q))
        T = np.array(pin.updateFramePlacement(m, d, frame).homogeneous)
        J = np.array(pin.getFrameJacobian(m, d, frame, pin.LOCAL_WORLD_ALIGNED)) @ self.A
        return T, J


def rooted_at(model: pin.Model, T_F_root: np.ndarray) -> pin.Model:
    """A copy of the model whose world frame is F: everything hung on the root is moved by T_F,root,
    so forward kinematics gives poses and Jacobians in F without a transform per call."""
    m = pin.Model(model)
    M = pin.SE3(T_F_root[:3, :3], T_F_root[:3, 3])
    for j in range(1, m.njoints):
        if m.parents[j] == 0:
            m.jointPlacements[j] = M * m.jointPlacements[j]
    for i in range(len(m.frames)):
        f = m.frames[i]
        if f.parentJoint == 0:
            f.placement = M * f.placement
            m.frames[i] = f
    return m


def pose(xyz, rpy) -> np.ndarray:
    return transform(tuple(float(v) for v in xyz), tuple(float(v) for v in rpy))
