"""The hand as its optimiser sees it: fingertip (or any target link) positions and Jacobians in
the operator frame F (MANO axes at the robot's wrist point), from the embodiment's hand chain.

The solver works in Pinocchio's joint order (the kinematic tree's), so nothing is permuted on the
hot path; everything leaving this module is mapped by joint name to the embodiment's order
(`to_ee`). The model is re-rooted at F once (for the XHand, whose root is already MANO-aligned,
not at all), so no transform is applied per evaluation.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from levr_log.embodiment import HandModel, Robot
from levr_log.embodiment.kinematics import Chain, rooted_at


class HandKinematics:
    def __init__(self, robot: Robot, links: Sequence[str]) -> None:
        hand: HandModel = robot.hand
        src = hand.chain
        model = src.model
        # Driven joints in the tree's order (Pinocchio's q order).
        order = sorted(src.joints, key=lambda n: model.joints[model.getJointId(n)].idx_q)
        self.chain = Chain(src.urdf, order, _locked(robot)) if tuple(order) != src.joints else src
        self.joint_names: tuple[str, ...] = self.chain.joints
        self.to_ee = np.array([self.joint_names.index(n) for n in robot.ee_joints])  # solver → embodiment order
        self.from_ee = np.argsort(self.to_ee)
        lim = robot.ee_limits
        self.lower = lim.q_min[self.from_ee].copy()
        self.upper = lim.q_max[self.from_ee].copy()
        self.model = rooted_at(self.chain.model, np.linalg.inv(hand.T_root_F))
        self.data = self.model.createData()
        self.link_ids = [self.chain.frame_id(n) for n in links]
        self._plain = bool(np.array_equal(self.chain.A, np.eye(self.chain.dof)) and not self.chain.b.any())
        self.p_base = np.zeros(3)  # the wrist point: F's origin, in F

    @property
    def nq(self) -> int:
        return self.chain.dof

    def _q(self, q: np.ndarray) -> np.ndarray:
        return q if self._plain else self.chain.full_q(q)

    def tips(self, q: np.ndarray) -> np.ndarray:
        """Target link positions [k, 3] in F, metres."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, self._q(q))
        return np.array([pin.updateFramePlacement(m, d, f).translation for f in self.link_ids])

    def tips_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target link positions [k, 3] and position Jacobians [k, 3, nq] in F."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, self._q(q))
        # updateFramePlacement (one frame, returned) is twice as fast as reading data.oMf, and it
        # refreshes the placement getFrameJacobian needs for LOCAL_WORLD_ALIGNED.
        P = np.array([pin.updateFramePlacement(m, d, f).translation for f in self.link_ids])
        J = np.array([pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in self.link_ids])
        if not self._plain:
            J = J @ self.chain.A
        return P, J


def _locked(robot: Robot) -> dict[str, float] | None:
    """An end effector in the arm's URDF is posed with the arm at home (F moves with it, and the
    target positions are taken relative to F)."""
    if robot.ee_urdf is not None and robot.ee_urdf.path == robot.arm_urdf.path:
        return dict(zip(robot.arm_joints, robot.home_arm, strict=True))
    return None
