"""Vectorised forward kinematics: global joint positions and rotations for every frame at once.

Joints are processed one tree level at a time, each level as one batched product over all frames and
all joints of that depth, so the Python loop runs ~depth times, not frames x joints. The 3x3 products
are written as three broadcast multiply-adds on a (joint, row, col, frame) layout: numpy's ``matmul``
on millions of tiny 3x3 stacks is several times slower than that.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from embody.motion.motion import Motion


def forward_kinematics(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Global positions (T, J, 3) metres and rotation matrices (T, J, 3, 3) of every joint (Y up)."""
    sk = motion.skeleton
    T, J = motion.n_frames, sk.n_joints
    # Rotation matrices straight into joint-major order: the per-joint (T, 9) -> (9, T) transposes
    # are cheaper than one (T, J, 3, 3) -> (J, 3, 3, T) shuffle.
    rv = np.ascontiguousarray(motion.rotations.transpose(1, 0, 2)).reshape(-1, 3)
    mats = Rotation.from_rotvec(rv).as_matrix().reshape(J, T, 9)
    lr = np.ascontiguousarray(mats.transpose(0, 2, 1)).reshape(J, 3, 3, T)
    lt = np.ascontiguousarray(np.moveaxis(motion.local_translations(), 0, -1))
    return _fk_soa(sk.parents, lr, lt, sk.depth())


def fk_arrays(
    parents: np.ndarray, local_r: np.ndarray, local_t: np.ndarray, depth: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """FK on raw arrays: ``local_r`` (T, J, 3, 3), ``local_t`` (T, J, 3) -> global (positions, rotations).

    ``parents[j] < j`` is not required, only that the parents form a tree; ``depth`` may be passed
    when already known.
    """
    parents = np.asarray(parents)
    if depth is None:
        depth = _depth(parents)
    lr = np.ascontiguousarray(np.moveaxis(local_r, 0, -1))
    lt = np.ascontiguousarray(np.moveaxis(local_t, 0, -1))
    return _fk_soa(parents, lr, lt, depth)


def _fk_soa(
    parents: np.ndarray, lr: np.ndarray, lt: np.ndarray, depth: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """FK on the (J, 3, 3, T) / (J, 3, T) layout: each level's gather is a block copy and the
    products run over contiguous frame vectors. The rotations come back as a (T, J, 3, 3) view."""
    gr = np.empty_like(lr)
    gt = np.empty_like(lt)
    roots = np.nonzero(depth == 0)[0]
    gr[roots] = lr[roots]
    gt[roots] = lt[roots]
    for d in range(1, int(depth.max(initial=0)) + 1):
        idx = np.nonzero(depth == d)[0]
        par = parents[idx]
        a = gr[par]  # (k, 3, 3, T) parent global rotation
        b = lr[idx]
        v = lt[idx]
        gr[idx] = (
            a[:, :, 0, None] * b[:, None, 0]
            + a[:, :, 1, None] * b[:, None, 1]
            + a[:, :, 2, None] * b[:, None, 2]
        )
        gt[idx] = (
            gt[par] + a[:, :, 0] * v[:, None, 0] + a[:, :, 1] * v[:, None, 1] + a[:, :, 2] * v[:, None, 2]
        )
    return np.ascontiguousarray(np.moveaxis(gt, -1, 0)), np.moveaxis(gr, -1, 0)


def _depth(parents: np.ndarray) -> np.ndarray:
    depth = np.full(len(parents), -1, dtype=np.int64)
    for j in range(len(parents)):
        chain = []
        k = j
        while k >= 0 and depth[k] < 0:
            chain.append(k)
            k = parents[k]
        base = -1 if k < 0 else depth[k]
        for i, node in enumerate(reversed(chain)):
            depth[node] = base + 1 + i
    return depth
