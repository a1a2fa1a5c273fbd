"""Human motion: skeletons, exp-map motion, BVH read/write, forward kinematics, LDA features.

Imports nothing of the project except ``embody.errors``. Units are metres, Y is up, rotations are
local exponential maps relative to the rest pose.
"""

from embody.motion.bvh import read_bvh, write_bvh
from embody.motion.errors import MotionFormatError
from embody.motion.features import (
    FeatureSpec,
    feature_origin,
    features_to_motion,
    motion_to_features,
)
from embody.motion.fk import forward_kinematics
from embody.motion.io import load_motion, save_motion
from embody.motion.mirror import mirror_motion, mirror_partner
from embody.motion.motion import Motion
from embody.motion.skeleton import Skeleton

__all__ = [
    "FeatureSpec",
    "Motion",
    "MotionFormatError",
    "Skeleton",
    "feature_origin",
    "features_to_motion",
    "forward_kinematics",
    "load_motion",
    "mirror_motion",
    "mirror_partner",
    "motion_to_features",
    "read_bvh",
    "save_motion",
    "write_bvh",
]
