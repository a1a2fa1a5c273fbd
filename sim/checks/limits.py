"""Positions inside the joint limits: what the trajectory commands, and what the simulated robot reaches."""

from __future__ import annotations

import numpy as np

from sim.checks import CheckResult, threshold_check


def excess_deg(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(T, n) degrees by which each position lies outside [lower, upper] (0 inside)."""
    return np.degrees(np.maximum(lower - q, 0.0) + np.maximum(q - upper, 0.0))


def commanded(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, names: list[str]) -> CheckResult:
    ex = excess_deg(q, lower, upper)
    return threshold_check(
        "limits_commanded", ex.max(axis=1), 0.0, "deg over limit", joint_of_frame=ex.argmax(axis=1),
        names=names,
    )


def achieved(
    step_q: np.ndarray, step_frame: np.ndarray, frame_q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
    names: list[str], tolerance_deg: float,
) -> CheckResult:
    """Every physics step counts (an overshoot between frames is still an overshoot), reported per frame."""
    per_frame = excess_deg(frame_q, lower, upper)
    if len(step_q):
        np.maximum.at(per_frame, step_frame, excess_deg(step_q, lower, upper))
    return threshold_check(
        "limits_achieved", per_frame.max(axis=1), tolerance_deg, "deg over limit",
        joint_of_frame=per_frame.argmax(axis=1), names=names,
    )
