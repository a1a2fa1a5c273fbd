"""Commanded velocity and acceleration against what each servo can do.

Finite differences at the trajectory's frame rate; a value belongs to the *later* frame of its
difference, so a step at frame k is reported at frame k (the first frame the servo cannot reach).
"""

from __future__ import annotations

import numpy as np

from sim.checks import CheckResult, threshold_check


def speed(q: np.ndarray, fps: float) -> np.ndarray:
    """(F, n) |velocity| rad/s of positions ``q`` (F, n), 0 at frame 0."""
    v = np.zeros_like(q)
    v[1:] = np.abs(np.diff(q, axis=0)) * fps
    return v


def accel(q: np.ndarray, fps: float) -> np.ndarray:
    """(F, n) |acceleration| rad/s^2, 0 at frames 0 and 1."""
    a = np.zeros_like(q)
    if len(q) >= 3:
        a[2:] = np.abs(q[2:] - 2 * q[1:-1] + q[:-2]) * fps * fps
    return a


def velocity(q: np.ndarray, fps: float, vmax: np.ndarray, names: list[str], factor: float) -> CheckResult:
    v = speed(q, fps)
    ratio = v / (vmax * factor)
    return threshold_check(
        "velocity", ratio.max(axis=1), 1.0, "x max velocity", joint_of_frame=ratio.argmax(axis=1),
        names=names, worst_rad_s=round(float(v.max()), 4),
    )


def acceleration(q: np.ndarray, fps: float, amax: np.ndarray, names: list[str], factor: float) -> CheckResult:
    a = accel(q, fps)
    ratio = a / (amax * factor)
    return threshold_check(
        "acceleration", ratio.max(axis=1), 1.0, "x max acceleration", joint_of_frame=ratio.argmax(axis=1),
        names=names, worst_rad_s2=round(float(a.max()), 3),
    )
