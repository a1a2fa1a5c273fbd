"""Synthetic motions on a TWH-named skeleton for the retargeting tests (no third-party data needed)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from embody.motion import Motion, Skeleton

#: (name, parent, offset in metres): a T-pose, Y up, facing +Z, the character's left along +X.
TWH_LIKE = [
    ("body_world", -1, (0.0, 0.0, 0.0)),
    ("b_root", 0, (0.0, 0.95, 0.0)),
    ("b_spine1", 1, (0.0, 0.12, 0.0)),
    ("b_spine3", 2, (0.0, 0.28, 0.0)),
    ("b_neck0", 3, (0.0, 0.13, 0.0)),
    ("b_head", 4, (0.0, 0.07, 0.02)),
    ("b_l_arm", 3, (0.17, 0.06, 0.0)),
    ("b_l_forearm", 6, (0.26, 0.0, 0.0)),
    ("b_l_wrist", 7, (0.25, 0.0, 0.0)),
    ("b_r_arm", 3, (-0.17, 0.06, 0.0)),
    ("b_r_forearm", 9, (-0.26, 0.0, 0.0)),
    ("b_r_wrist", 10, (-0.25, 0.0, 0.0)),
]


def twh_like_skeleton() -> Skeleton:
    names = [n for n, _, _ in TWH_LIKE]
    parents = np.array([p for _, p, _ in TWH_LIKE])
    offsets = np.array([o for _, _, o in TWH_LIKE], dtype=np.float64)
    return Skeleton(names, parents, offsets)


def arms_down(n_frames: int) -> np.ndarray:
    """(T, J, 3) exp-maps: both arms hanging (T-pose arms turned 80 degrees down about forward)."""
    sk = twh_like_skeleton()
    rot = np.zeros((n_frames, sk.n_joints, 3))
    rot[:, sk.index("b_l_arm")] = [0.0, 0.0, -np.radians(80)]
    rot[:, sk.index("b_r_arm")] = [0.0, 0.0, np.radians(80)]
    rot[:, sk.index("b_l_forearm")] = [0.0, -np.radians(20), 0.0]
    rot[:, sk.index("b_r_forearm")] = [0.0, np.radians(20), 0.0]
    return rot


def motion_from(rotations: np.ndarray, fps: float = 30.0, root: np.ndarray | None = None) -> Motion:
    sk = twh_like_skeleton()
    T = rotations.shape[0]
    if root is None:
        root = np.zeros((T, 3))
    return Motion(sk, fps, root, rotations)


def random_motion(seed: int, n_frames: int, amplitude: float, jumps: bool, fps: float = 30.0) -> Motion:
    """Random arm, spine and head rotations: smooth random walks, optionally with sudden jumps."""
    rng = np.random.default_rng(seed)
    sk = twh_like_skeleton()
    rot = arms_down(n_frames)
    moving = [sk.index(n) for n in ("b_spine1", "b_spine3", "b_head", "b_l_arm", "b_l_forearm", "b_r_arm",
                                    "b_r_forearm", "b_neck0")]
    walk = np.cumsum(rng.normal(0.0, amplitude, (n_frames, len(moving), 3)), axis=0)
    if jumps:
        mask = rng.random((n_frames, len(moving), 1)) < 0.1
        walk = walk + mask * rng.normal(0.0, 2.0, (n_frames, len(moving), 3))
    base = Rotation.from_rotvec(rot[:, moving].reshape(-1, 3))
    turned = Rotation.from_rotvec(walk.reshape(-1, 3)) * base
    rot[:, moving] = turned.as_rotvec().reshape(n_frames, len(moving), 3)
    root = np.cumsum(rng.normal(0.0, 0.01, (n_frames, 3)), axis=0) + [0.0, 0.0, 0.0]
    yaw = np.cumsum(rng.normal(0.0, amplitude, n_frames))
    root_rot = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0]))
    rot[:, sk.index("b_root")] = root_rot.as_rotvec()
    return Motion(sk, fps, root, rot)
