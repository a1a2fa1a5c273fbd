"""Vectorised forward kinematics: global joint positions and rotations for every frame at once.

Joints are processed one tree level at a time, each level as one batched matrix product over all
frames and all joints of that depth, so the Python loop runs ~depth times, not frames x joints.
"""

from __future__ import annotations

import numpy as np

from embody.motion.motion import Motion


def forward_kinematics(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Global positions (T, J, 3) metres and rotation matrices (T, J, 3, 3) of every joint (Y up)."""
    sk = motion.skeleton
    local_r = motion.matrices()
    local_t = motion.local_translations()
    return fk_arrays(sk.parents, local_r, local_t, sk.depth())


def fk_arrays(
    parents: np.ndarray, local_r: np.ndarray, local_t: np.ndarray, depth: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """FK on raw arrays: ``local_r`` (T, J, 3, 3), ``local_t`` (T, J, 3) -> global (positions, rotations)."""
    parents = np.asarray(parents)
    if depth is None:
        depth = np.zeros(len(parents), dtype=np.int64)
        for j in range(1, len(parents)):
            depth[j] = depth[parents[j]] + 1
    glob_r = np.empty_like(local_r)
    glob_p = np.empty_like(local_t)
    roots = np.nonzero(depth == 0)[0]
    glob_r[:, roots] = local_r[:, roots]
    glob_p[:, roots] = local_t[:, roots]
    for d in range(1, int(depth.max(initial=0)) + 1):
        idx = np.nonzero(depth == d)[0]
        par = parents[idx]
        pr = glob_r[:, par]
        glob_r[:, idx] = pr @ local_r[:, idx]
        glob_p[:, idx] = glob_p[:, par] + (pr @ local_t[:, idx, :, None])[..., 0]
    return glob_p, glob_r
