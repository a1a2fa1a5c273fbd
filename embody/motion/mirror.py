"""Left/right mirroring across the body's sagittal plane (X -> -X), for data augmentation.

LDA trained on mirrored copies of the GENEA data; pymo's ``Mirror`` pairs joints by the words
"Left"/"Right", which the TWH names (``b_l_*`` / ``b_r_*``, ``p_l_*`` / ``p_r_*``) do not use, so
pairs are found here by either convention. Reflecting a rotation R by S = diag(-1, 1, 1) gives
S R S, whose exp-map is (x, -y, -z); translations become (-x, y, z). Joints without a partner
(TWH's ``p_l_delt``) are reflected in place. The result is exact when the skeleton's rest offsets are
symmetric, or (TWH) when position channels carry every joint's translation.
"""

from __future__ import annotations

import re

import numpy as np

from embody.motion.motion import Motion
from embody.motion.skeleton import Skeleton

_PATTERNS = [
    (re.compile(r"(^|_)l_"), r"\1r_", re.compile(r"(^|_)r_"), r"\1l_"),
    (re.compile(r"Left"), "Right", re.compile(r"Right"), "Left"),
]


def mirror_partner(name: str) -> str | None:
    """The other side's joint name by the TWH (``b_l_``/``b_r_``) or Left/Right convention."""
    for left, to_right, right, to_left in _PATTERNS:
        if left.search(name):
            return left.sub(to_right, name, count=1)
        if right.search(name):
            return right.sub(to_left, name, count=1)
    return None


def mirror_permutation(skeleton: Skeleton) -> np.ndarray:
    """(J,) index of each joint's partner (itself for centre joints and unpaired ones)."""
    perm = np.arange(skeleton.n_joints)
    index = {n: j for j, n in enumerate(skeleton.names)}
    for j, name in enumerate(skeleton.names):
        other = mirror_partner(name)
        if other is not None and other in index:
            perm[j] = index[other]
    return perm


def mirror_motion(motion: Motion) -> Motion:
    """The left/right mirror image of ``motion`` on the same skeleton (an involution)."""
    perm = mirror_permutation(motion.skeleton)
    flip_rot = np.array([1.0, -1.0, -1.0])
    flip_pos = np.array([-1.0, 1.0, 1.0])
    rot = motion.rotations[:, perm] * flip_rot
    root = motion.root_translation * flip_pos
    trans = None if motion.translations is None else motion.translations[:, perm] * flip_pos
    return Motion(motion.skeleton, motion.fps, root, rot, trans)
