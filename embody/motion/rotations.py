"""Rotation helpers on top of scipy: exp-map unrolling and choosing among equivalent Euler angles.

All conversions go through ``scipy.spatial.transform.Rotation``; the only arithmetic here is picking,
among representations scipy says are the same rotation, the one closest to a neighbour, which is what
keeps exp-map sequences continuous and makes a BVH write back the angles it was read with.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

TWO_PI = 2.0 * np.pi


def _nd_rotations() -> bool:
    """scipy >= 1.17 accepts (T, J, 3) stacks, and its vectorised N-D path is 2-4x faster than the
    1-D one for Euler conversion, rotvec output and composition; older scipy needs flat stacks."""
    try:
        Rotation.from_rotvec(np.zeros((1, 1, 3)))
    except ValueError:
        return False
    return True


ND = _nd_rotations()


def _nd(values: np.ndarray, width: int) -> np.ndarray:
    return values if ND or values.ndim <= 2 else values.reshape(-1, width)


def euler_to_rotvec(order: str, angles: np.ndarray, degrees: bool) -> np.ndarray:
    """(..., 3) Euler angles in intrinsic ``order`` -> (..., 3) rotation vectors, through scipy."""
    angles = np.asarray(angles, dtype=np.float64)
    rot = Rotation.from_euler(order, _nd(angles, 3), degrees=degrees)
    return rot.as_rotvec().reshape(angles.shape)


def rotvec_rotation(rotvecs: np.ndarray) -> Rotation:
    """A scipy ``Rotation`` of a (..., 3) stack: N-D where scipy supports it, else flattened."""
    return Rotation.from_rotvec(_nd(np.asarray(rotvecs, dtype=np.float64), 3))


def quat_rotation(quats: np.ndarray) -> Rotation:
    return Rotation.from_quat(_nd(np.asarray(quats, dtype=np.float64), 4))


def unroll_rotvecs(rotvecs: np.ndarray) -> np.ndarray:
    """Make a (T, ..., 3) exp-map sequence continuous in time (no 2π jumps between frames).

    A rotation by angle θ about axis a is also a·(θ + 2πk) for any integer k (negative k flips the
    axis). Frame by frame, the k closest to the previous unrolled vector is ``round((a·prev - θ)/2π)``;
    at the identity (no axis) it is 2π·n along the previous vector. Frame 0 is kept as given.

    The frame-by-frame pass only runs for the joints, and from the frame, where the input is not
    already continuous in this sense; most joints of real motion never come near an angle of π.
    """
    r = np.array(rotvecs, dtype=np.float64, copy=True)
    if r.shape[0] < 2:
        return r
    shape = r.shape
    r = r.reshape(shape[0], -1, 3)
    theta = np.linalg.norm(r, axis=-1)
    safe = theta > 1e-12
    axis = np.where(safe[..., None], r / np.where(safe, theta, 1.0)[..., None], 0.0)
    # Which (frame, joint) would the greedy step change, taking the input's previous frame as given?
    k = np.round((np.sum(axis[1:] * r[:-1], axis=-1) - theta[1:]) / TWO_PI)
    turns = np.round(theta[:-1] / TWO_PI)
    change = np.where(safe[1:], k != 0, turns != 0)
    cols = np.nonzero(change.any(axis=0))[0]
    if cols.size == 0:
        return r.reshape(shape)
    start = int(np.argmax(change[:, cols].any(axis=1))) + 1
    sub, ax, th, ok = r[:, cols], axis[:, cols], theta[:, cols], safe[:, cols]
    for t in range(start, shape[0]):
        prev = sub[t - 1]
        kt = np.round((np.sum(ax[t] * prev, axis=-1) - th[t]) / TWO_PI)
        sub[t] = ax[t] * (th[t] + TWO_PI * kt)[:, None]
        if not ok[t].all():
            norm = np.linalg.norm(prev, axis=-1)
            n = np.round(norm / TWO_PI)
            ident = prev * np.where(norm > 0, TWO_PI * n / np.where(norm > 0, norm, 1.0), 0.0)[:, None]
            sub[t] = np.where(ok[t][:, None], sub[t], ident)
    r[:, cols] = sub
    return r.reshape(shape)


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
