"""The operator's hand in the robot base frame, from Unity's left-handed world (spec/quest-protocol.md).

The frames are `levr_log.viz.geometry`'s, the same convention as `levr view`: `p_base = A · p_unity + t`
with `A = R_cal · M` (M the reference's VR→base matrix, det −1) and a calibration (R_cal, t) from
`/tf_static` (identity when the session has none); orientations `R_base = A · R_unity · Mᵀ` (det +1).
What is export's own: quaternions are read and written through scipy — the values the datasets hold,
bit for bit — and come out with w ≥ 0.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from levr_log.viz.geometry import landmarks_world_unity, points_to_base, rotations_to_base


def _matrices(q_xyzw: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(np.asarray(q_xyzw, np.float64).reshape(-1, 4)).as_matrix()  # normalises: the wire has 3 decimals


def q_base(q_unity_xyzw: np.ndarray, A: np.ndarray) -> np.ndarray:
    """[n, 4] Unity orientations (x, y, z, w) → base frame, normalised, w ≥ 0."""
    out = Rotation.from_matrix(rotations_to_base(_matrices(q_unity_xyzw), A)).as_quat()
    return np.where(out[:, 3:4] < 0, -out, out)


def landmarks_base(p_wrist_unity: np.ndarray, q_wrist_unity: np.ndarray, local_unity: np.ndarray,
                   A: np.ndarray, t_m: np.ndarray) -> np.ndarray:
    """[n, 21, 3] landmarks in the base frame from the wrist pose and wrist-local points (Unity)."""
    world = landmarks_world_unity(np.asarray(p_wrist_unity, np.float64), _matrices(q_wrist_unity), local_unity)
    return points_to_base(world, A, t_m)
