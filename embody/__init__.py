"""embody: a ROS-free runtime that makes humanoid robots and avatars gesture while they speak.

MuJoCo reads ``MUJOCO_GL`` once, at import; set a headless default here, before any submodule can
import mujoco, so offscreen rendering works on a machine without a display.
"""

import os as _os

if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    # EGL (Mesa llvmpipe on a CPU) when its library is there, else OSMesa, else EGL's clear error later.
    import ctypes.util as _cu

    _osmesa_only = not _cu.find_library("EGL") and _cu.find_library("OSMesa")
    _os.environ["MUJOCO_GL"] = "osmesa" if _osmesa_only else "egl"

__version__ = "0.1.0"
