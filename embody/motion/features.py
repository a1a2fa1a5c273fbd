"""The LDA motion feature vector (Alexanderson et al. 2023, as used for GENEA 2023) and its inverse.

One row per frame:

    [ exp-map (3) of each selected joint ... | local translation (3) of each translation joint ... |
      root height | reference dX | reference dZ | reference dYaw ]

as pymo's ``JointSelector -> RootTransformer('pos_rot_deltas') -> MocapParameterizer('expmap')``
produces with smoothing 0: the root is split into a ground-projected reference (its X/Z position and
its heading, the yaw of its forward +Z axis about Y) and what is left. The root's exp-map is its
rotation with that heading removed; dX/dZ are the reference's per-frame displacement expressed in the
current heading frame; dYaw is the per-frame heading change (radians, wrapped to (-pi, pi]); frame 0's
deltas are zero. Translation joints carry non-root position channels that move (TWH's ``b_root``
holds the hip height), which pymo keeps as ``*_position`` columns.

The inverse integrates dX/dZ/dYaw from ``origin`` (x, z, yaw), by default the origin with identity
heading as LDA does, and fills every joint that is not in the features from a stated reference pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from embody.motion.errors import MotionFormatError
from embody.motion.motion import Motion
from embody.motion.rotations import unroll_rotvecs
from embody.motion.skeleton import Skeleton

#: TWH/GENEA 2023 body joints (no face, no fingers), root first; the hands' wrists are kept.
TWH_BODY_JOINTS: tuple[str, ...] = (
    "body_world", "b_root", "b_spine0", "b_spine1", "b_spine2", "b_spine3", "b_neck0", "b_head",
    "b_r_shoulder", "p_r_scap", "b_r_arm", "b_r_arm_twist", "b_r_forearm", "b_r_wrist_twist", "b_r_wrist",
    "b_l_shoulder", "p_l_scap", "b_l_arm", "b_l_arm_twist", "b_l_forearm", "b_l_wrist_twist", "b_l_wrist",
    "b_r_upleg", "b_r_leg", "b_r_foot_twist", "b_r_foot",
    "b_l_upleg", "b_l_leg", "b_l_foot_twist", "b_l_foot",
)  # fmt: skip
TWH_TRANSLATION_JOINTS: tuple[str, ...] = ("b_root",)

_Y = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class FeatureSpec:
    """Which joints the feature vector carries. The skeleton root must be the first of ``joints``."""

    joints: tuple[str, ...]
    translation_joints: tuple[str, ...] = ()

    @classmethod
    def twh_body(cls) -> FeatureSpec:
        """Upper body, arms to the wrists, legs, plus ``b_root``'s translation: 30 joints, 97 dims."""
        return cls(TWH_BODY_JOINTS, TWH_TRANSLATION_JOINTS)

    @classmethod
    def all_joints(cls, skeleton: Skeleton, translation_joints: tuple[str, ...] = ()) -> FeatureSpec:
        return cls(tuple(skeleton.names), tuple(translation_joints))

    @property
    def dim(self) -> int:
        return 3 * len(self.joints) + 3 * len(self.translation_joints) + 4

    def names(self) -> list[str]:
        """Column names in pymo's style (``<joint>_alpha/_beta/_gamma``, ``reference_dXposition``...)."""
        cols = [f"{j}_{c}" for j in self.joints for c in ("alpha", "beta", "gamma")]
        cols += [f"{j}_{a}position" for j in self.translation_joints for a in "XYZ"]
        return cols + [
            "root_Yposition",
            "reference_dXposition",
            "reference_dZposition",
            "reference_dYrotation",
        ]

    def indices(self, skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
        joints = np.array([skeleton.index(n) for n in self.joints], dtype=np.int64)
        trans = np.array([skeleton.index(n) for n in self.translation_joints], dtype=np.int64)
        if len(joints) == 0 or joints[0] != 0:
            raise MotionFormatError(
                f"feature spec: the first joint must be the skeleton root {skeleton.names[0]!r}, "
                f"got {self.joints[:1]}"
            )
        if len(set(joints.tolist())) != len(joints):
            raise MotionFormatError("feature spec: a joint is listed twice")
        if (trans == 0).any():
            raise MotionFormatError("feature spec: the root's translation is already in the features")
        return joints, trans


def _heading(rot: Rotation) -> np.ndarray:
    """Yaw (T,) of each rotation's forward (+Z) axis about +Y, radians."""
    fwd = rot.apply([0.0, 0.0, 1.0])
    return np.arctan2(fwd[:, 0], fwd[:, 2])


def _yaw(angle: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(np.asarray(angle)[:, None] * _Y)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def feature_origin(motion: Motion) -> tuple[float, float, float]:
    """(x, z, yaw) of the reference at frame 0: pass it to ``features_to_motion`` to put the
    reconstruction back where the original stood (the features themselves are translation and
    heading invariant)."""
    yaw0 = float(_heading(Rotation.from_rotvec(motion.rotations[:1, 0]))[0])
    return float(motion.root_translation[0, 0]), float(motion.root_translation[0, 2]), yaw0


def motion_to_features(motion: Motion, spec: FeatureSpec) -> np.ndarray:
    """(T, spec.dim) feature rows for ``motion`` (see the module docstring for the layout)."""
    joints, trans = spec.indices(motion.skeleton)
    T = motion.n_frames
    root_rot = Rotation.from_rotvec(motion.rotations[:, 0])
    yaw = _heading(root_rot)
    root_local = unroll_rotvecs((_yaw(-yaw) * root_rot).as_rotvec())
    expmaps = motion.rotations[:, joints].copy()
    expmaps[:, 0] = root_local
    p = motion.root_translation
    step = np.zeros((T, 3))
    step[1:] = p[1:] - p[:-1]
    step[:, 1] = 0.0
    local_step = _yaw(-yaw).apply(step)
    dyaw = np.zeros(T)
    dyaw[1:] = _wrap(np.diff(yaw))
    parts = [expmaps.reshape(T, -1)]
    if len(trans):
        parts.append(motion.local_translations()[:, trans].reshape(T, -1))
    parts.append(np.stack([p[:, 1], local_step[:, 0], local_step[:, 2], dyaw], axis=1))
    return np.concatenate(parts, axis=1)


def features_to_motion(
    features: np.ndarray,
    spec: FeatureSpec,
    skeleton: Skeleton,
    fps: float,
    reference: Motion | None = None,
    reference_frame: int = 0,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Motion:
    """Invert ``motion_to_features``.

    Joints (and position channels) that the features do not carry are held at ``reference``'s frame
    ``reference_frame`` (LDA freezes them at the first frame of its first training file); without a
    reference they are at the rest pose (zero rotation, rest offsets). The root's X/Z and heading are
    integrated from ``origin`` = (x, z, yaw).
    """
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != spec.dim:
        raise MotionFormatError(
            f"features have shape {f.shape}; expected (frames, {spec.dim}) for {len(spec.joints)} joints and "
            f"{len(spec.translation_joints)} translation joints"
        )
    if f.shape[0] == 0:
        raise MotionFormatError("features have zero frames; expected at least one")
    if not np.isfinite(f).all():
        frame, col = np.argwhere(~np.isfinite(f))[0]
        raise MotionFormatError(
            f"features: frame {frame}, column {spec.names()[col]!r} is not finite; expected a finite number"
        )
    joints, trans = spec.indices(skeleton)
    T, J = f.shape[0], skeleton.n_joints
    if reference is not None:
        if reference.skeleton.names != skeleton.names:
            raise MotionFormatError("features: the reference motion's joints differ from the skeleton's")
        if not 0 <= reference_frame < reference.n_frames:
            raise MotionFormatError(
                f"features: reference frame {reference_frame} is outside the reference's "
                f"{reference.n_frames} frames"
            )
        rot0 = reference.rotations[reference_frame]
        tr0 = reference.local_translations()[reference_frame]
    else:
        rot0 = np.zeros((J, 3))
        tr0 = skeleton.offsets.copy()
    rot = np.repeat(rot0[None], T, axis=0)
    k = 3 * len(joints)
    expmaps = f[:, :k].reshape(T, len(joints), 3)
    rot[:, joints] = expmaps
    col = k
    translations = np.repeat(tr0[None], T, axis=0)
    if len(trans):
        translations[:, trans] = f[:, col : col + 3 * len(trans)].reshape(T, len(trans), 3)
        col += 3 * len(trans)
    height, dx, dz, dyaw = f[:, col], f[:, col + 1], f[:, col + 2], f[:, col + 3]
    yaw = origin[2] + np.cumsum(dyaw)
    step = _yaw(yaw).apply(np.stack([dx, np.zeros(T), dz], axis=1))
    root = np.empty((T, 3))
    root[:, 0] = origin[0] + np.cumsum(step[:, 0])
    root[:, 2] = origin[1] + np.cumsum(step[:, 2])
    root[:, 1] = height
    rot[:, 0] = unroll_rotvecs((_yaw(yaw) * Rotation.from_rotvec(expmaps[:, 0])).as_rotvec())
    has_extra = skeleton.has_position[1:].any() or len(trans) > 0
    return Motion(skeleton, fps, root, rot, translations if has_extra else None)
