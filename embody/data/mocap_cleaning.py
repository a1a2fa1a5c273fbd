"""Mocap cleaning: find frames where a joint "pops" (the TWH data has occasional wrist glitches).

Joint positions -> per-frame speeds of the wrists and the hip -> a one-sided Hampel test on each speed
series: a sample is a pop when it lies more than ``n_sigmas`` robust standard deviations (1.4826 x the
median absolute deviation) *above* the median of its window. Real gestures are smooth, so their speed
changes gradually and stays near the running median; a pop is a one- or few-frame jump that does not.

Why one-sided, and why the window never leaves the series: a pop is a spike of speed. A dip (a wrist
slowing down to rest) is ordinary motion, and reflecting the series at its ends turns a deceleration
into the last frame of a dip (every 300-frame cut of a TWH sample was flagged at its last frame that
way), while shifting the window inward at the ends turns the start of a stroke into a spike. So only
frames whose whole centred window lies inside the take are judged (the first and last
``half_window`` frames, 0.1 s at 30 fps, are not), and only speeds far above the local median flag.

A frame is flagged when the speed *arriving* at it (from the previous frame) is a spike: a joint that
pops away at frame k and back at k+1 flags k and k+1. Takes with flagged frames are proposed for the
exclusion list, which the user reviews (``review.html``) and edits before training.

A minimum deviation (``min_deviation``, m/s) keeps perfectly still stretches (MAD = 0) from flagging
sensor noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from embody.errors import EmbodyError

# Wrists and hip of the GENEA 2023 / TWH skeleton.
DEFAULT_JOINTS = ("b_l_wrist", "b_r_wrist", "b_root")


class MocapCleaningError(EmbodyError, ValueError):
    """Motion that cannot be checked (exit 2)."""


@dataclass(frozen=True)
class HampelSettings:
    # 3 frames each side: a 0.23 s window at 30 fps. A gesture stroke fills most of such a window (so
    # the median and the MAD follow it); a one- or two-frame pop does not. Checked on TWH samples and on
    # the synthetic corpus: smooth strokes, even fast 5 m/s beat flicks, are not flagged; a one-frame
    # wrist jump of 10-15 cm (3-5 m/s off its neighbours) is.
    half_window: int = 3
    n_sigmas: float = 3.0  # the classic Hampel choice
    min_deviation: float = 1.0  # m/s: below this a speed change is never a pop


def joint_speeds(positions: np.ndarray, fps: float) -> np.ndarray:
    """(T, J, 3) metres -> (T, J) m/s, the speed arriving at each frame; frame 0 copies frame 1."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise MocapCleaningError(f"positions of shape {p.shape}: expected (frames, joints, 3)")
    if p.shape[0] < 2:
        return np.zeros(p.shape[:2])
    v = np.linalg.norm(np.diff(p, axis=0), axis=2) * float(fps)
    return np.concatenate([v[:1], v], axis=0)


def hampel_outliers(x: np.ndarray, settings: HampelSettings = HampelSettings()) -> np.ndarray:
    """Boolean mask of one-sided Hampel outliers (spikes) in a 1-D series; see the module docstring."""
    med, threshold = hampel_threshold(x, settings)
    with np.errstate(invalid="ignore"):
        return np.asarray(x, dtype=np.float64) - med > threshold  # NaN (not judged) compares False


def hampel_threshold(
    x: np.ndarray, settings: HampelSettings = HampelSettings()
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: the median of its centred window and the deviation above it that makes a spike.

    Only samples whose whole window (2*half_window+1) lies inside the series are judged; the first
    and last ``half_window`` samples get NaN. Nothing is mirrored or padded, so the ends of a take
    cannot invent a spike: without the frames after it, a speed rising at the last frame of a cut is
    the start of a stroke as often as a pop.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise MocapCleaningError(f"series of shape {x.shape}: expected 1-D")
    n, k = x.size, settings.half_window
    med, threshold = np.full(n, np.nan), np.full(n, np.nan)
    if n < 2 * k + 1:
        return med, threshold
    windows = sliding_window_view(x, 2 * k + 1)  # window i is centred on sample i + k
    m = np.median(windows, axis=1)
    mad = np.median(np.abs(windows - m[:, None]), axis=1)  # each window's own MAD, as Hampel defines it
    med[k : n - k] = m
    threshold[k : n - k] = np.maximum(settings.n_sigmas * 1.4826 * mad, settings.min_deviation)
    return med, threshold


def flag_pops(
    positions: np.ndarray,
    names: Sequence[str],
    fps: float,
    joints: Sequence[str] = DEFAULT_JOINTS,
    settings: HampelSettings = HampelSettings(),
) -> dict[str, list[int]]:
    """{joint name: sorted flagged frames} for the chosen joints (only joints with flags appear)."""
    names = list(names)
    missing = [j for j in joints if j not in names]
    if missing:
        raise MocapCleaningError(
            f"joints {', '.join(missing)} not in the skeleton (expected the GENEA 2023 / TWH joint names)"
        )
    idx = [names.index(j) for j in joints]
    speeds = joint_speeds(np.asarray(positions)[:, idx], fps)
    out: dict[str, list[int]] = {}
    for k, j in enumerate(joints):
        mask = hampel_outliers(speeds[:, k], settings)
        if speeds.shape[0] > 1:
            # Frame 0 has no incoming speed of its own (it copies frame 1): never flag it.
            mask[0] = False
        frames = np.flatnonzero(mask).tolist()
        if frames:
            out[j] = frames
    return out


def flagged_frames(per_joint: dict[str, list[int]]) -> list[int]:
    """Union of the per-joint flagged frames, sorted."""
    return sorted({f for frames in per_joint.values() for f in frames})


def check_motion(motion, joints: Sequence[str] = DEFAULT_JOINTS, settings: HampelSettings = HampelSettings()):
    """Run FK on an ``embody.motion.Motion`` and flag its pops; returns {joint: frames}."""
    from embody.motion import forward_kinematics

    positions, _ = forward_kinematics(motion)
    return flag_pops(positions, motion.skeleton.names, motion.fps, joints, settings)
