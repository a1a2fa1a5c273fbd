"""BVH / ``embody.motion`` frame -> Unity's left-handed frame, the one VMC carries.

The BVH frame is right-handed, Y up, the character facing +Z with its left hand along +X. Unity is
left-handed, Y up, +Z forward, +X to the *right*: a VRM avatar in Unity faces +Z with its left hand
along -X. So the change is the mirror ``x -> -x`` (S = diag(-1, 1, 1)): positions become S p and a
rotation matrix R becomes S R S, which for a quaternion (x, y, z, w) is (x, -y, -z, w). A left bone
stays the avatar's left bone (its T-pose direction +X becomes Unity's -X, the avatar's left side).
"""

from __future__ import annotations

import numpy as np

MIRROR = np.array([-1.0, 1.0, 1.0])
_QUAT_SIGNS = np.array([1.0, -1.0, -1.0, 1.0])


def to_unity_position(p: np.ndarray) -> np.ndarray:
    """(..., 3) metres, BVH frame -> Unity frame."""
    return np.asarray(p, dtype=np.float64) * MIRROR


def to_unity_quaternion(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w), BVH frame -> Unity frame (the same physical rotation)."""
    return np.asarray(q, dtype=np.float64) * _QUAT_SIGNS


# The mirror is its own inverse.
from_unity_position = to_unity_position
from_unity_quaternion = to_unity_quaternion
