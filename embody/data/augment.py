"""Mirroring augmentation for the TWH / GENEA 2023 skeleton (``b_l_*`` <-> ``b_r_*``).

LDA's GENEA model trained on mirrored copies of every training take; the speech features of a mirrored
take are the original's (speech has no left and right), so only the motion is recomputed. The mirror
itself (joint pairing by the TWH names, S R S for rotations, x -> -x for translations) is
``embody.motion.mirror``; this module applies it to takes.
"""

from __future__ import annotations

import numpy as np

from embody.motion import Motion
from embody.motion.mirror import mirror_motion

MIRROR_SUFFIX = "_mirrored"


def mirrored_name(take: str) -> str:
    """The cache name of a take's mirror image (LDA's ``*_mirrored`` convention)."""
    return take + MIRROR_SUFFIX


def mirrored(motion: Motion) -> Motion:
    """The left/right mirror image of a take's motion."""
    return mirror_motion(motion)


def mirrored_features(motion: Motion, spec) -> np.ndarray:
    """LDA feature rows of the mirrored motion (same frame grid as the original)."""
    from embody.motion.features import motion_to_features

    return motion_to_features(mirror_motion(motion), spec)
