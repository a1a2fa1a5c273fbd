"""Human motion: skeletons, exp-map motion, BVH read/write, forward kinematics, LDA features.

Imports nothing of the project except ``embody.errors``. Units are metres, Y is up, rotations are
local exponential maps relative to the rest pose.
"""

from embody.motion.bvh import read_bvh, write_bvh
from embody.motion.errors import MotionFormatError
from embody.motion.fk import forward_kinematics
from embody.motion.io import load_motion, save_motion
from embody.motion.motion import Motion
from embody.motion.skeleton import Skeleton

__all__ = [
    "Motion",
    "MotionFormatError",
    "Skeleton",
    "forward_kinematics",
    "load_motion",
    "read_bvh",
    "save_motion",
    "write_bvh",
]
