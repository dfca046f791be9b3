"""The XHand as the hand optimiser sees it: fingertip positions and Jacobians (pinocchio).

Loaded from the authored `urdf/xhand_right.urdf`; the model's frame is `right_hand_base_link`,
whose axes are the MANO frame the human vectors are expressed in. Pinocchio orders joints by the
kinematic tree (alphabetical here), not like `levr_log.models.xhand.JOINT_NAMES`: everything
leaving this module is mapped by joint name.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from levr_log.models import paths, xhand


class XHandModel:
    def __init__(self, urdf_name: str = "xhand_right.urdf") -> None:
        self.model = pin.buildModelFromUrdf(str(paths.model_path(urdf_name)))
        self.data = self.model.createData()
        self.joint_names: tuple[str, ...] = tuple(
            name for i, name in enumerate(self.model.names) if self.model.nqs[i] > 0
        )
        missing = set(xhand.JOINT_NAMES) - set(self.joint_names)
        if missing or self.model.nq != len(xhand.JOINT_NAMES):
            raise ValueError(f"{urdf_name} does not have the XHand joints {sorted(missing)}")
        # solver order → levr order (xhand.JOINT_NAMES) and back
        self.to_levr = np.array([self.joint_names.index(n) for n in xhand.JOINT_NAMES])
        self.from_levr = np.argsort(self.to_levr)
        self.lower = np.array(self.model.lowerPositionLimit)
        self.upper = np.array(self.model.upperPositionLimit)
        self.tip_ids = [self.model.getFrameId(n) for n in xhand.FINGERTIP_LINKS]
        self.base_id = self.model.getFrameId(xhand.BASE_LINK)
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        self.p_base = np.array(self.data.oMf[self.base_id].translation)

    @property
    def nq(self) -> int:
        return self.model.nq

    def tips(self, q: np.ndarray) -> np.ndarray:
        """Fingertip positions (5×3, thumb..little) in the base frame, metres."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q)
        return np.array([pin.updateFramePlacement(m, d, f).translation for f in self.tip_ids])

    def tips_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertip positions (5×3) and their position Jacobians (5×3×nq) in the base frame."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        # updateFramePlacement (one frame, returned) is twice as fast as reading data.oMf, and it
        # refreshes the placement getFrameJacobian needs for LOCAL_WORLD_ALIGNED.
        P = np.array([pin.updateFramePlacement(m, d, f).translation for f in self.tip_ids])
        J = np.array([pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in self.tip_ids])
        return P, J
