"""embody: a ROS-free runtime that makes humanoid robots and avatars gesture while they speak.

MuJoCo reads ``MUJOCO_GL`` once, at import; set a headless default here, before any submodule can
import mujoco, so offscreen rendering works on a machine without a display.
"""

import os as _os

if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"
