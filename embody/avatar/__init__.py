"""Avatars: human motion -> VRM humanoid bones -> the VMC protocol (OSC over UDP).

``vrm`` maps a BVH skeleton to the VRM humanoid and turns its motion into per-bone local rotations
relative to the VRM T-pose; ``handedness`` converts them to the left-handed Unity frame every VMC
receiver uses; ``vmc`` is the sink the streamer drives (one bundle per frame); ``mouth`` turns speech
audio into the mouth blend value; ``receiver`` records a VMC stream (tests, troubleshooting).
"""

from embody.avatar.errors import AvatarError, AvatarTargetError
from embody.avatar.vrm import VRMAnimation, VRMMapping, load_vrm_mapping, mapping_for_skeleton, retarget_vrm

__all__ = [
    "AvatarError",
    "AvatarTargetError",
    "VRMAnimation",
    "VRMMapping",
    "load_vrm_mapping",
    "mapping_for_skeleton",
    "retarget_vrm",
]
