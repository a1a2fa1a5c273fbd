"""Rotation helpers on top of scipy: exp-map unrolling and choosing among equivalent Euler angles.

All conversions go through ``scipy.spatial.transform.Rotation``; the only arithmetic here is picking,
among representations scipy says are the same rotation, the one closest to a neighbour, which is what
keeps exp-map sequences continuous and makes a BVH write back the angles it was read with.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

TWO_PI = 2.0 * np.pi


def unroll_rotvecs(rotvecs: np.ndarray) -> np.ndarray:
    """Make a (T, ..., 3) exp-map sequence continuous in time (no 2π jumps between frames).

    A rotation by angle θ about axis a is also a·(θ + 2πk) for any integer k (negative k flips the
    axis). Frame by frame, the k closest to the previous unrolled vector is ``round((a·prev - θ)/2π)``.
    """
    r = np.array(rotvecs, dtype=np.float64, copy=True)
    if r.shape[0] < 2:
        return r
    theta = np.linalg.norm(r, axis=-1)
    safe = theta > 1e-12
    axis = np.where(safe[..., None], r / np.where(safe, theta, 1.0)[..., None], 0.0)
    # Work in canonical angles [0, π] so frame 0 starts from scipy's own representation.
    for t in range(1, r.shape[0]):
        prev = r[t - 1]
        proj = np.einsum("...i,...i->...", axis[t], prev)
        k = np.round((proj - theta[t]) / TWO_PI)
        r[t] = axis[t] * (theta[t] + TWO_PI * k)[..., None]
        if not safe[t].all():
            # Identity: any axis works, so the nearest equivalent is 2*pi*n along the previous axis.
            norm = np.linalg.norm(prev, axis=-1)
            turns = np.round(norm / TWO_PI)
            ident = prev * np.where(norm > 0, TWO_PI * turns / np.where(norm > 0, norm, 1.0), 0.0)[..., None]
            r[t] = np.where(safe[t][..., None], r[t], ident)
    return r


def _alternative_euler(angles: np.ndarray, order: str) -> np.ndarray:
    """The second Euler solution of the same rotation (radians)."""
    a, b, c = angles[..., 0], angles[..., 1], angles[..., 2]
    if order[0].upper() == order[2].upper():  # proper Euler (ZXZ...): (a+π, -b, c+π)
        return np.stack([a + np.pi, -b, c + np.pi], axis=-1)
    return np.stack([a + np.pi, np.pi - b, c + np.pi], axis=-1)  # Tait-Bryan


def _nearest_wrap(angles: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return angles + TWO_PI * np.round((ref - angles) / TWO_PI)


def euler_near(rot: Rotation, order: str, reference: np.ndarray | None) -> np.ndarray:
    """Euler angles (N, 3) radians of ``rot`` in ``order``, choosing the equivalent solution nearest
    ``reference`` (N, 3) radians: each angle wrapped by 2π and the two Euler solutions compared.

    Without a reference, the canonical scipy angles are returned.
    """
    canon = rot.as_euler(order)
    if reference is None:
        return canon
    ref = np.asarray(reference, dtype=np.float64).reshape(canon.shape)
    s1 = _nearest_wrap(canon, ref)
    s2 = _nearest_wrap(_alternative_euler(canon, order), ref)
    d1 = np.sum((s1 - ref) ** 2, axis=-1)
    d2 = np.sum((s2 - ref) ** 2, axis=-1)
    return np.where((d2 < d1)[..., None], s2, s1)


def euler_continuous(rot_seq: list[Rotation] | Rotation, order: str, n_frames: int) -> np.ndarray:
    """Euler angles (T, N, 3) radians for a (T*N) rotation stack, each frame's solution chosen
    nearest the previous frame's, so angle curves do not jump by 360° or flip between solutions."""
    canon = rot_seq.as_euler(order).reshape(n_frames, -1, 3)
    out = np.empty_like(canon)
    out[0] = canon[0]
    alt = _alternative_euler(canon, order)
    for t in range(1, n_frames):
        ref = out[t - 1]
        s1 = _nearest_wrap(canon[t], ref)
        s2 = _nearest_wrap(alt[t], ref)
        d1 = np.sum((s1 - ref) ** 2, axis=-1)
        d2 = np.sum((s2 - ref) ** 2, axis=-1)
        out[t] = np.where((d2 < d1)[..., None], s2, s1)
    return out
