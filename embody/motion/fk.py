"""Vectorised forward kinematics: global joint positions and rotations for every frame at once.

Joints are processed one tree level at a time, each level as one batched product over a block of frames
and all joints of that depth, so the Python loop runs ~depth x (frames / BLOCK) times, not frames x
joints. The 3x3 products are written as three broadcast multiply-adds on a (joint, row, col, frame)
layout: numpy's ``matmul`` on millions of tiny 3x3 stacks is several times slower than that.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from embody.motion.motion import Motion

#: Frames per block: a block's (J, 3, 3, block) working set (~1.5 MB for 83 joints) stays in cache, so the
#: level-by-level products do not stream the whole clip through memory once per tree level.
BLOCK = 256


def forward_kinematics(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Global positions (T, J, 3) metres and rotation matrices (T, J, 3, 3) of every joint (Y up)."""
    sk = motion.skeleton
    T, J = motion.n_frames, sk.n_joints
    # One scipy call for every frame and joint, in the motion's own (T, J) order: no copy before it.
    rv = np.ascontiguousarray(motion.rotations, dtype=np.float64).reshape(-1, 3)
    mats = Rotation.from_rotvec(rv).as_matrix().reshape(T, J, 3, 3)
    return _fk_blocks(np.asarray(sk.parents), mats, motion.local_translations(), sk.depth())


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
    return _fk_blocks(parents, np.asarray(local_r, dtype=np.float64), np.asarray(local_t, dtype=np.float64),
                      np.asarray(depth))


def _fk_blocks(
    parents: np.ndarray, local_r: np.ndarray, local_t: np.ndarray, depth: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(T, J, 3, 3) / (T, J, 3) local -> global, ``BLOCK`` frames at a time on the (J, 3, 3, frames)
    layout (each level's gather is a block copy and the products run over contiguous frame vectors)."""
    T, J = local_t.shape[:2]
    roots = np.nonzero(depth == 0)[0]
    levels = []
    for d in range(1, int(depth.max(initial=0)) + 1):
        idx = np.nonzero(depth == d)[0]
        levels.append((idx, parents[idx]))
    pos = np.empty((T, J, 3))
    # Rotations are stored (J, 3, 3, T) and returned as a (T, J, 3, 3) view, the layout callers have
    # always had (numpy's products take other code paths on other layouts, changing the last bits).
    rot = np.empty((J, 3, 3, T))
    for s in range(0, T, BLOCK):
        e = min(T, s + BLOCK)
        lr = np.ascontiguousarray(local_r[s:e].transpose(1, 2, 3, 0))
        lt = np.ascontiguousarray(local_t[s:e].transpose(1, 2, 0))
        gr, gt = _fk_soa(roots, levels, lr, lt)
        rot[..., s:e] = gr
        pos[s:e] = gt.transpose(2, 0, 1)
    return pos, np.moveaxis(rot, -1, 0)


def _fk_soa(
    roots: np.ndarray, levels: list[tuple[np.ndarray, np.ndarray]], lr: np.ndarray, lt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """FK on the (J, 3, 3, F) / (J, 3, F) layout, one batched product per tree level."""
    gr = np.empty_like(lr)
    gt = np.empty_like(lt)
    gr[roots] = lr[roots]
    gt[roots] = lt[roots]
    for idx, par in levels:
        a = gr[par]  # (k, 3, 3, F) parent global rotation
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
    return gr, gt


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


def fk_reference(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Joint by joint with scipy ``Rotation`` composition: slow and obviously right, the reference the
    vectorised ``forward_kinematics`` is tested and benchmarked against. Same outputs."""
    sk = motion.skeleton
    local_t = motion.local_translations()
    pos = np.zeros_like(local_t)
    rots: list[Rotation] = []
    for j in range(sk.n_joints):
        r = Rotation.from_rotvec(motion.rotations[:, j])
        p = sk.parents[j]
        if p < 0:
            rots.append(r)
            pos[:, j] = local_t[:, j]
        else:
            rots.append(rots[p] * r)
            pos[:, j] = pos[:, p] + rots[p].apply(local_t[:, j])
    return pos, np.stack([r.as_matrix() for r in rots], axis=1)
