"""``retarget_motion``: a whole motion to a robot trajectory plus its quality report."""

from __future__ import annotations

from embody.trajectory import Trajectory
from retarget.pipeline import check_motion, motion_targets, prepare, retarget_targets
from retarget.report import quality_report
from retarget.smoothing import causal_lag_frames


def retarget_motion(motion, spec, skeleton_map: str | None = None, smoothing_hz: float | None = None,
                    online_smoothing: bool = False, source: str = "motion") -> tuple[Trajectory, dict]:
    """Retarget ``motion`` (an ``embody.motion.Motion``) to the robot ``spec`` (a ``RobotSpec``).

    A motion at another frame rate than the robot's stream rate is resampled first (the report's
    ``notes`` say so). ``smoothing_hz`` (default: the mapping's ``smoothing_hz``, usually none) low-passes
    the joint trajectories before the limits: zero-phase, or causal with ``online_smoothing`` (what
    ``OnlineRetargeter`` does). Raises ``RetargetError`` (exit 2) for unusable input.
    """
    check_motion(motion, source)
    notes = []
    rate = float(spec.rate_hz)
    resampled_from = None
    if abs(motion.fps - rate) > 1e-6:
        resampled_from = motion.fps
        motion = motion.resample(rate)
        notes.append(f"{source}: resampled from {resampled_from:g} fps to the robot's {rate:g} Hz "
                     f"({motion.n_frames} frames)")
        check_motion(motion, source)
    prep = prepare(spec, motion.skeleton, skeleton_map, source)
    notes += prep.notes
    if smoothing_hz is None:
        smoothing_hz = prep.mapping.smoothing_hz
    targets = motion_targets(prep, motion)
    ideal, final, active = retarget_targets(prep, targets, rate, smoothing_hz, online=online_smoothing)
    traj = Trajectory(tuple(prep.names), final, rate).validate(source)
    report = {
        "robot": spec.name,
        "source": source,
        "skeleton": prep.skmap.name,
        "frames": int(final.shape[0]),
        "fps": rate,
        "resampled_from_fps": resampled_from,
        "smoothing": None if not smoothing_hz else {
            "cutoff_hz": smoothing_hz,
            "mode": "causal" if online_smoothing else "zero-phase",
            "lag_frames": causal_lag_frames(smoothing_hz, rate) if online_smoothing else 0.0,
        },
        "solved_joints": list(prep.mapping.joints),
        "notes": notes,
    }
    report.update(quality_report(prep, targets, ideal, final, active, rate))
    return traj, report
