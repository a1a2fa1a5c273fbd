"""Human motion (exp-map skeleton) -> robot joint trajectories within the servos' limits.

``retarget_motion(motion, spec)`` is the whole job for a file; ``OnlineRetargeter`` does the same
frame by frame for live motion. Everything robot-specific comes from the robot's YAML ``retarget:``
section and its MJCF; everything skeleton-specific from ``configs/skeletons/*.yaml``. How a motion is
played (amplitude, smoothing, margins inside the joint limits and around the body) is part of that
section, and a named ``profiles.<name>`` overlay (e.g. ``generated`` for model output) may change it.
"""

import embody as _embody  # noqa: F401  (sets the headless MUJOCO_GL default before mujoco loads)
from retarget.api import describe_playback, generated_profile, playback_settings, retarget_motion
from retarget.errors import RetargetError
from retarget.online import OnlineRetargeter

__all__ = ["OnlineRetargeter", "RetargetError", "describe_playback", "generated_profile", "playback_settings",
           "retarget_motion"]
