"""``retarget_motion``: a whole motion to a robot trajectory plus its quality report."""

from __future__ import annotations

from embody.trajectory import Trajectory
from retarget.mapping import GENERATED_PROFILE
from retarget.optimise import OptimiseSettings
from retarget.pipeline import (
    check_motion,
    motion_targets,
    optimise_targets,
    prepare,
    retarget_targets,
    robot_mapping,
)
from retarget.report import constraint_costs, optimisation_record, quality_report
from retarget.smoothing import causal_lag_frames


def generated_profile(spec) -> str | None:
    """The profile for model-generated motion: ``generated`` where the robot's file defines it, else None
    (the section as written). Raises ``RetargetError`` for a bad section."""
    return GENERATED_PROFILE if GENERATED_PROFILE in robot_mapping(spec).profiles else None


def describe_playback(playback: dict) -> str:
    """One line for a terminal: what a ``playback`` record (report or ``playback_settings``) plays."""
    sm = playback.get("smoothing_hz")
    parts = [f"amplitude {playback['amplitude']:g}", f"smoothing {sm:g} Hz" if sm else "no smoothing",
             f"joints {playback['joint_margin_deg']:g} deg inside their limits",
             f"collision margin {playback['collision_margin_m'] * 100:g} cm"]
    name = playback.get("profile")
    return f"{'profile ' + name if name else 'retarget section'}: " + ", ".join(parts)


def playback_settings(spec, profile: str | None = None, amplitude: float | None = None,
                      smoothing_hz: float | None = None) -> dict:
    """What ``retarget_motion`` with these arguments will play (the report's ``playback``), checked
    without any motion: a command calls it first so a bad value fails before minutes of generation."""
    mapping = robot_mapping(spec, profile, amplitude)
    out = mapping.playback()
    if smoothing_hz is not None:
        out["smoothing_hz"] = smoothing_hz
    return out


def retarget_motion(motion, spec, skeleton_map: str | None = None, smoothing_hz: float | None = None,
                    online_smoothing: bool = False, source: str = "motion", profile: str | None = None,
                    amplitude: float | None = None, optimise: bool = True,
                    costs: bool = False) -> tuple[Trajectory, dict]:
    """Retarget ``motion`` (an ``embody.motion.Motion``) to the robot ``spec`` (a ``RobotSpec``).

    A motion at another frame rate than the robot's stream rate is resampled first (the report's
    ``notes`` say so). The playback settings (amplitude, smoothing, joint margin, collision margin) are
    the ``retarget:`` section's, or those of its ``profiles.<profile>``; ``amplitude`` and
    ``smoothing_hz`` given here override both (the report's ``playback`` records what was used).
    Smoothing low-passes the joint trajectories before the limits: zero-phase, or causal with
    ``online_smoothing`` (what ``OnlineRetargeter`` does). ``optimise`` (default) plans the whole
    trajectory under the limits and self-collision (``retarget.optimise``); ``optimise=False``, causal
    smoothing or the section's ``planner: causal`` give the causal per-frame limiter instead (what the
    online path does without look-ahead).
    ``costs`` adds what each constraint cost per term (the report's ``optimisation.constraint_cost``;
    two more optimisations, one without the velocity and acceleration limits, one without collision;
    a third without balance where the robot's section has ``balance``).
    Raises ``RetargetError`` (exit 2) for unusable input.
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
    prep = prepare(spec, motion.skeleton, skeleton_map, source, profile, amplitude)
    notes += prep.notes
    if smoothing_hz is None:
        smoothing_hz = prep.mapping.smoothing_hz
    targets = motion_targets(prep, motion)
    info = None
    if optimise and not online_smoothing and prep.mapping.planner == "optimise":
        ideal, final, active, info = optimise_targets(prep, targets, rate, smoothing_hz)
    else:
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
        "playback": {**prep.mapping.playback(), "smoothing_hz": smoothing_hz or None},
        "solved_joints": list(prep.mapping.joints),
        "notes": notes,
    }
    report.update(quality_report(prep, targets, ideal, final, active, rate))
    clearance = None if info is None else prep.self_collision().path_clearance(final[:, prep.solved])
    report["optimisation"] = optimisation_record(info, clearance)
    if costs and info is not None:
        without = {}
        dropped = [("velocity", OptimiseSettings(velocity=False)),
                   ("collision", OptimiseSettings(collision=False))]
        if prep.mapping.balance is not None:
            dropped.append(("balance", OptimiseSettings(balance=False)))
        for name, settings in dropped:
            without[name] = optimise_targets(prep, targets, rate, smoothing_hz, settings, guard=False)[1]
        report["optimisation"]["constraint_cost"] = constraint_costs(prep, targets, final, without)
    return traj, report
