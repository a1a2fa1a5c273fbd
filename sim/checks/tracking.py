"""Achieved against commanded positions per joint, and how often the actuators hit their force limit."""

from __future__ import annotations

import numpy as np

from sim.checks import CheckResult, bad_frames, threshold_check


def tracking(
    commanded: np.ndarray, achieved: np.ndarray, names: list[str], max_deg: float, rms_deg: float
) -> list[CheckResult]:
    err = np.degrees(np.abs(achieved - commanded))
    per_joint_max = err.max(axis=0)
    per_joint_rms = np.sqrt((err**2).mean(axis=0))
    worst = threshold_check(
        "tracking_max", err.max(axis=1), max_deg, "deg", joint_of_frame=err.argmax(axis=1), names=names,
        per_joint_max_deg={n: round(float(v), 3) for n, v in zip(names, per_joint_max, strict=True)},
    )
    j = int(np.argmax(per_joint_rms))
    rms_ok = bool(per_joint_rms[j] <= rms_deg)
    first = None
    if not rms_ok:
        first, _, _ = bad_frames(err[:, j] > rms_deg)
    rms = CheckResult(
        "tracking_rms", rms_ok, round(float(per_joint_rms[j]), 6), rms_deg, "deg", first, [], True,
        {"worst_joint": names[j],
         "per_joint_rms_deg": {n: round(float(v), 3) for n, v in zip(names, per_joint_rms, strict=True)}},
    )
    return [worst, rms]


def saturation(saturated_steps: np.ndarray | None, frame_of_step: np.ndarray, n_frames: int,
               share_max: float, hard: bool) -> CheckResult:
    if saturated_steps is None:
        return CheckResult("saturation", True, None, share_max, "share of steps", hard=hard,
                           details={"note": "actuators are not affine position servos; not measured"})
    share = float(saturated_steps.mean()) if saturated_steps.size else 0.0
    per_frame = np.zeros(n_frames, dtype=bool)
    np.logical_or.at(per_frame, frame_of_step, saturated_steps)
    first, frames, count = bad_frames(per_frame)
    return CheckResult("saturation", share <= share_max, round(share, 6), share_max, "share of steps",
                       first, frames, hard, {"n_bad_frames": count})
