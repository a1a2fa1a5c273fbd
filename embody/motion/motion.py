"""``Motion``: a skeleton animated by a root translation and per-joint exp-maps.

Rotations are local exponential maps (axis * angle, radians) relative to the rest pose, which for a
BVH skeleton is all channels zero. Exp-maps are what the gesture model learns; Euler angles,
quaternions and matrices are derived on demand through ``scipy.spatial.transform.Rotation``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from embody.motion.errors import MotionFormatError
from embody.motion.rotations import (
    euler_continuous,
    euler_near,
    euler_to_rotvec,
    quat_rotation,
    rotvec_rotation,
    unroll_rotvecs,
)
from embody.motion.skeleton import Skeleton


@dataclass(eq=False)
class Motion:
    """``rotations[t, j]`` is joint j's local exp-map at time ``t / fps``; ``root_translation[t]`` is
    the root joint's position (metres, Y up).

    ``translations`` (T, J, 3) metres, optional: local translations of joints whose BVH position
    channels replace their offsets (GENEA/TWH put position channels on every joint); None means every
    non-root joint sits at its rest offset. ``euler_hint`` (T, J, 3) degrees, optional: the Euler angles
    a file was read with, used only to pick which of the equivalent Euler solutions to write back,
    so read -> write reproduces the file's own numbers.
    """

    skeleton: Skeleton
    fps: float
    root_translation: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray | None = None
    euler_hint: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.fps = float(self.fps)
        self.root_translation = np.asarray(self.root_translation, dtype=np.float64)
        self.rotations = np.asarray(self.rotations, dtype=np.float64)
        J = self.skeleton.n_joints
        if self.rotations.ndim != 3 or self.rotations.shape[1:] != (J, 3):
            raise MotionFormatError(
                f"motion: rotations have shape {self.rotations.shape}; expected (frames, {J}, 3) exp-maps"
            )
        T = self.rotations.shape[0]
        if self.root_translation.shape != (T, 3):
            raise MotionFormatError(
                f"motion: root_translation has shape {self.root_translation.shape}; expected ({T}, 3)"
            )
        if self.translations is not None:
            self.translations = np.asarray(self.translations, dtype=np.float64)
            if self.translations.shape != (T, J, 3):
                raise MotionFormatError(
                    f"motion: translations have shape {self.translations.shape}; expected ({T}, {J}, 3)"
                )
        if self.euler_hint is not None and np.shape(self.euler_hint) != (T, J, 3):
            self.euler_hint = None
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise MotionFormatError(f"motion: fps must be a positive number, got {self.fps}")

    # ------------------------------------------------------------------ basics
    @property
    def n_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    @property
    def n_joints(self) -> int:
        return self.skeleton.n_joints

    def local_translations(self) -> np.ndarray:
        """(T, J, 3) metres: each joint's translation from its parent (the root's from the origin).

        Position channels replace offsets (the TWH/GENEA convention, and what BVH means for the root).
        """
        sk = self.skeleton
        if self.translations is not None:
            out = np.where(sk.has_position[None, :, None], self.translations, sk.offsets[None])
        else:
            out = np.broadcast_to(sk.offsets, (self.n_frames, sk.n_joints, 3)).copy()
        out[:, 0] = self.root_translation
        return out

    def copy(self) -> Motion:
        return Motion(
            self.skeleton.copy(),
            self.fps,
            self.root_translation.copy(),
            self.rotations.copy(),
            None if self.translations is None else self.translations.copy(),
            None if self.euler_hint is None else self.euler_hint.copy(),
        )

    def slice(self, start: int = 0, stop: int | None = None) -> Motion:
        """Frames ``start:stop`` (same skeleton object)."""
        sl = np.s_[start:stop]
        return Motion(
            self.skeleton,
            self.fps,
            self.root_translation[sl],
            self.rotations[sl],
            None if self.translations is None else self.translations[sl],
            None if self.euler_hint is None else self.euler_hint[sl],
        )

    # ------------------------------------------------------------ conversions
    def as_rotation(self) -> Rotation:
        """All local rotations as one scipy ``Rotation`` of length T*J (frame-major)."""
        return Rotation.from_rotvec(self.rotations.reshape(-1, 3))

    def quaternions(self) -> np.ndarray:
        """(T, J, 4) unit quaternions, scalar last (scipy's x, y, z, w)."""
        return self.as_rotation().as_quat().reshape(self.n_frames, self.n_joints, 4)

    def matrices(self) -> np.ndarray:
        """(T, J, 3, 3) local rotation matrices."""
        return self.as_rotation().as_matrix().reshape(self.n_frames, self.n_joints, 3, 3)

    def euler(self, degrees: bool = True, order: str | None = None) -> np.ndarray:
        """(T, J, 3) Euler angles, joint j in its own BVH rotation order (or ``order`` for all).

        The solution is chosen nearest the file's angles when the motion came from a file (and
        ``order`` is None), otherwise nearest the previous frame, so curves stay continuous.
        """
        T, J = self.n_frames, self.n_joints
        out = np.empty((T, J, 3))
        orders = [order] * J if order else self.skeleton.rotation_orders
        hint = None if (order or self.euler_hint is None) else np.deg2rad(self.euler_hint)
        for o in sorted(set(orders)):
            idx = np.array([j for j in range(J) if orders[j] == o])
            rot = Rotation.from_rotvec(self.rotations[:, idx].reshape(-1, 3))
            if hint is not None:
                ang = euler_near(rot, o, hint[:, idx].reshape(-1, 3)).reshape(T, len(idx), 3)
            elif T > 0:
                ang = euler_continuous(rot, o, T)
            else:
                ang = np.zeros((0, len(idx), 3))
            out[:, idx] = ang
        return np.rad2deg(out) if degrees else out

    @classmethod
    def from_rotations(
        cls,
        skeleton: Skeleton,
        fps: float,
        root_translation: np.ndarray,
        rotations: Rotation | np.ndarray,
        translations: np.ndarray | None = None,
    ) -> Motion:
        """From a scipy ``Rotation`` of length T*J (frame-major) or rotvecs; exp-maps are unrolled."""
        rot = (
            rotations
            if isinstance(rotations, Rotation)
            else Rotation.from_rotvec(np.asarray(rotations).reshape(-1, 3))
        )
        rv = rot.as_rotvec().reshape(-1, skeleton.n_joints, 3)
        return cls(skeleton, fps, root_translation, unroll_rotvecs(rv), translations)

    @classmethod
    def from_euler(
        cls,
        skeleton: Skeleton,
        fps: float,
        root_translation: np.ndarray,
        angles: np.ndarray,
        degrees: bool = True,
        translations: np.ndarray | None = None,
    ) -> Motion:
        """From (T, J, 3) Euler angles, joint j in its own rotation order (as in its BVH channels)."""
        angles = np.asarray(angles, dtype=np.float64)
        T, J = angles.shape[0], skeleton.n_joints
        if angles.shape != (T, J, 3):
            raise MotionFormatError(f"motion: Euler angles have shape {angles.shape}; expected (T, {J}, 3)")
        rv = np.empty_like(angles)
        orders = skeleton.rotation_orders
        for o in sorted(set(orders)):
            idx = np.array([j for j in range(J) if orders[j] == o])
            rv[:, idx] = euler_to_rotvec(o, angles[:, idx], degrees)
        hint = angles if degrees else np.rad2deg(angles)
        return cls(skeleton, fps, root_translation, unroll_rotvecs(rv), translations, hint)

    @classmethod
    def from_quaternions(
        cls,
        skeleton: Skeleton,
        fps: float,
        root_translation: np.ndarray,
        quats: np.ndarray,
        translations: np.ndarray | None = None,
    ) -> Motion:
        """From (T, J, 4) quaternions, scalar last."""
        q = np.asarray(quats, dtype=np.float64)
        return cls.from_rotations(skeleton, fps, root_translation, quat_rotation(q), translations)

    @classmethod
    def from_matrices(
        cls,
        skeleton: Skeleton,
        fps: float,
        root_translation: np.ndarray,
        mats: np.ndarray,
        translations: np.ndarray | None = None,
    ) -> Motion:
        """From (T, J, 3, 3) rotation matrices."""
        m = np.asarray(mats, dtype=np.float64)
        return cls.from_rotations(
            skeleton, fps, root_translation, Rotation.from_matrix(m.reshape(-1, 3, 3)), translations
        )

    # -------------------------------------------------------------- resample
    def resample(self, fps: float) -> Motion:
        """The same motion sampled at ``fps``: rotations by slerp, translations linearly.

        Slerp is the right interpolant for rotations (constant angular speed along the shortest arc);
        at an integer ratio (60 -> 30 fps) the kept frames are the original ones exactly. The clip
        keeps its duration span: frames at k / fps for k*fps_old/fps <= n_frames - 1.
        """
        fps = float(fps)
        if not np.isfinite(fps) or fps <= 0:
            raise MotionFormatError(f"motion: resample fps must be a positive number, got {fps}")
        T, J = self.n_frames, self.n_joints
        if T == 0:
            raise MotionFormatError("motion: cannot resample a motion with zero frames")
        t_old = np.arange(T) / self.fps
        n_new = int(np.floor((T - 1) * fps / self.fps + 1e-9)) + 1
        t_new = np.arange(n_new) / fps
        t_new = np.minimum(t_new, t_old[-1])
        if T == 1:
            rv = np.repeat(self.rotations, n_new, axis=0)
        else:
            # Slerp between the bracketing frames, vectorised over all new frames and joints:
            # R(u) = R0 * exp(u * log(R0^-1 R1)), which is what scipy's Slerp computes per sequence.
            pos = t_new * self.fps
            i0 = np.minimum(np.floor(pos + 1e-9).astype(np.int64), T - 2)
            u = np.clip(pos - i0, 0.0, 1.0)
            r0 = rotvec_rotation(self.rotations[i0])
            r1 = rotvec_rotation(self.rotations[i0 + 1])
            step = (r0.inv() * r1).as_rotvec().reshape(n_new, J, 3)
            rot = r0 * rotvec_rotation(step * u[:, None, None])
            rv = unroll_rotvecs(rot.as_rotvec().reshape(n_new, J, 3))

        def lerp(x: np.ndarray) -> np.ndarray:
            flat = x.reshape(T, -1)
            out = np.stack([np.interp(t_new, t_old, flat[:, i]) for i in range(flat.shape[1])], axis=1)
            return out.reshape((n_new,) + x.shape[1:])

        root = lerp(self.root_translation)
        trans = None if self.translations is None else lerp(self.translations)
        return Motion(self.skeleton, fps, root, rv, trans)
