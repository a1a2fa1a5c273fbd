"""Achieved against commanded positions per joint, and how long the actuators sit at their force limit.

Tracking compares the achieved position with the command *as the modelled servo loop follows it*: a
pure-P position loop trails a target moving at ``v`` by ``lag * v`` (``lag = b / kp``, the back-EMF
damping over the stiffness), i.e. it plays the command ``lag`` seconds late, which changes neither the
gesture's shape nor its timing perceptibly (tens of ms). The check therefore measures against the
command delayed by each joint's residual lag (what the velocity feedforward, if any, does not remove)
and reports the absolute error too. A joint that cannot follow (force limit, contact, resonance) still
shows its full error: a delay is never fitted to the data, it comes from the model.
"""

from __future__ import annotations

import numpy as np

from sim.checks import CheckResult, bad_frames, threshold_check


def delayed(commanded: np.ndarray, fps: float, lag_s: np.ndarray | None) -> np.ndarray:
    """(F, n) the command as a loop with ``lag_s`` (n,) seconds of ramp lag follows it (frame 0 held)."""
    if lag_s is None or not np.any(lag_s):
        return commanded
    t = np.arange(len(commanded)) / fps
    out = np.empty_like(commanded)
    for j in range(commanded.shape[1]):
        out[:, j] = np.interp(t - float(lag_s[j]), t, commanded[:, j])
    return out


def tracking(
    commanded: np.ndarray, achieved: np.ndarray, names: list[str], max_deg: float, rms_deg: float,
    *, fps: float = 30.0, lag_s: np.ndarray | None = None,
) -> list[CheckResult]:
    ref = delayed(commanded, fps, lag_s)
    err = np.degrees(np.abs(achieved - ref))
    abs_err = np.degrees(np.abs(achieved - commanded))
    per_joint_max = err.max(axis=0)
    per_joint_rms = np.sqrt((err**2).mean(axis=0))
    lag_ms = {n: round(float(v) * 1000.0, 2) for n, v in
              zip(names, np.zeros(len(names)) if lag_s is None else lag_s, strict=True)}
    worst = threshold_check(
        "tracking_max", err.max(axis=1), max_deg, "deg", joint_of_frame=err.argmax(axis=1), names=names,
        per_joint_max_deg={n: round(float(v), 3) for n, v in zip(names, per_joint_max, strict=True)},
        absolute_max_deg=round(float(abs_err.max()) if abs_err.size else 0.0, 3), lag_ms=lag_ms,
    )
    j = int(np.argmax(per_joint_rms))
    rms_ok = bool(per_joint_rms[j] <= rms_deg)
    first = None
    if not rms_ok:
        first, _, _ = bad_frames(err[:, j] > rms_deg)
    abs_rms = np.sqrt((abs_err**2).mean(axis=0))
    rms = CheckResult(
        "tracking_rms", rms_ok, round(float(per_joint_rms[j]), 6), rms_deg, "deg", first, [], True,
        {"worst_joint": names[j],
         "per_joint_rms_deg": {n: round(float(v), 3) for n, v in zip(names, per_joint_rms, strict=True)},
         "absolute_rms_deg": round(float(abs_rms.max()), 3), "lag_ms": lag_ms},
    )
    return [worst, rms]


def sustained(mask: np.ndarray, min_steps: int) -> np.ndarray:
    """``mask`` with runs of consecutive True shorter than ``min_steps`` cleared."""
    mask = np.asarray(mask, dtype=bool)
    if min_steps <= 1 or not mask.any():
        return mask.copy()
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out = np.zeros_like(mask)
    for a, b in zip(starts, ends, strict=True):
        if b - a >= min_steps:
            out[a:b] = True
    return out


def saturation(saturated_steps: np.ndarray | None, frame_of_step: np.ndarray, n_frames: int,
               share_max: float, hard: bool, *, timestep: float = 0.0,
               sustained_s: float = 0.0) -> CheckResult:
    """Share of steps with an actuator at its force limit for at least ``sustained_s`` in a row.

    A position loop uses its full torque for a moment at every hard acceleration, by design (the servo
    firmware does the same at 100 % PWM); only saturation that lasts means the servo cannot keep up and
    its error grows. The momentary share is reported too."""
    if saturated_steps is None:
        return CheckResult("saturation", True, None, share_max, "share of steps", hard=hard,
                           details={"note": "actuators are not affine position servos; not measured"})
    min_steps = max(int(round(sustained_s / timestep)), 1) if timestep > 0 and sustained_s > 0 else 1
    held = sustained(saturated_steps, min_steps)
    share = float(held.mean()) if held.size else 0.0
    per_frame = np.zeros(n_frames, dtype=bool)
    np.logical_or.at(per_frame, frame_of_step, held)
    first, frames, count = bad_frames(per_frame)
    momentary = float(np.mean(saturated_steps)) if saturated_steps.size else 0.0
    return CheckResult("saturation", share <= share_max, round(share, 6), share_max, "share of steps",
                       first, frames, hard, {"n_bad_frames": count, "momentary_share": round(momentary, 6),
                                             "sustained_s": min_steps * timestep if timestep else 0.0})
