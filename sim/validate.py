"""Validate a joint trajectory for a robot in MuJoCo before any servo moves.

``validate(spec, traj)`` checks the input (exit 2 on names the robot does not have, missing joints,
NaN, empty, wrong fps), replays it (``sim.replay``), runs every check of ``sim.checks`` with the
thresholds of the robot YAML's ``validation:`` section, and returns a ``ValidationReport``: ``passed``
is true when every *hard* check passed. ``format_table`` gives the short table the CLI prints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from embody.errors import EmbodyError
from embody.robot import RobotSpec
from embody.robot_settings import ValidationSettings
from embody.trajectory import Trajectory, TrajectoryError
from sim import replay as replay_mod
from sim.checks import CheckResult, balance, collision, dynamics, limits, threshold_check, tracking
from sim.model import SimModel, build

#: The thresholds' defaults (one place: ``embody.robot_settings.ValidationSettings``).
DEFAULTS: dict[str, Any] = ValidationSettings().to_dict()


class ValidationInputError(TrajectoryError):
    """A trajectory that cannot be validated for this robot (exit 2)."""


@dataclass
class ValidationReport:
    robot: str
    source: str
    fps: float
    n_frames: int
    timestep: float
    checks: list[CheckResult]
    replay: replay_mod.Replay | None = field(default=None, repr=False)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks if c.hard)

    def check(self, name: str) -> CheckResult:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        return {
            "passed": self.passed,
            "robot": self.robot,
            "trajectory": self.source,
            "fps": self.fps,
            "frames": self.n_frames,
            "duration_s": round(self.n_frames / self.fps, 6),
            "timestep": self.timestep,
            "checks": {c.name: c.to_dict() for c in self.checks},
        }


def thresholds(spec: RobotSpec) -> ValidationSettings:
    """The robot's checked ``validation:`` settings (parsed once by the robot loader)."""
    return spec.validation


def commanded_matrix(spec: RobotSpec, traj: Trajectory, source: str, cfg: ValidationSettings) -> np.ndarray:
    """(F, n) positions in the spec's joint order; raises ``ValidationInputError`` for bad input."""
    try:
        traj.validate(source)
    except TrajectoryError as exc:
        raise ValidationInputError(str(exc)) from None
    unknown = [n for n in traj.names if n not in spec.joint_names]
    if unknown:
        raise ValidationInputError(
            f"{source}: joint(s) {', '.join(unknown)} not in robot {spec.name!r} "
            f"(its joints: {', '.join(spec.joint_names)})"
        )
    missing = [n for n in spec.joint_names if n not in traj.names and n not in spec.standing_pose]
    if missing:
        raise ValidationInputError(
            f"{source}: missing joint(s) {', '.join(missing)} of robot {spec.name!r} "
            "(only joints held by the standing pose may be left out)"
        )
    if abs(traj.fps - spec.rate_hz) > cfg.fps_tolerance * spec.rate_hz:
        raise ValidationInputError(
            f"{source}: fps {traj.fps:g} but robot {spec.name!r} streams at {spec.rate_hz:g} Hz; "
            "resample first"
        )
    q = np.empty((traj.n_frames, len(spec.joints)))
    pose = spec.pose()
    for i, name in enumerate(spec.joint_names):
        q[:, i] = traj.column(name) if name in traj.names else pose[name]
    return q


def validate(
    spec: RobotSpec, traj: Trajectory, *, source: str = "trajectory", sim: SimModel | None = None,
) -> ValidationReport:
    cfg = thresholds(spec)
    raw = commanded_matrix(spec, traj, source, cfg)
    names = spec.joint_names
    held = np.array([n in spec.standing_pose for n in names])
    stand = np.array([spec.standing_pose.get(n, 0.0) for n in names])
    soft = set(cfg.soft_checks)

    checks: list[CheckResult] = []
    # What the file asks for (the streamer sends this): limits, speed, acceleration, held joints.
    checks.append(limits.commanded(raw, spec.lower, spec.upper, names))
    checks.append(dynamics.velocity(raw, traj.fps, spec.max_velocity, names, cfg.velocity_factor))
    checks.append(dynamics.acceleration(raw, traj.fps, spec.max_acceleration, names,
                                        cfg.acceleration_factor))
    if held.any():
        dev = np.degrees(np.abs(raw[:, held] - stand[held]))
        checks.append(_per_frame("held_joints", dev, cfg.held_tolerance_deg, "deg from standing pose",
                                 [n for n, h in zip(names, held, strict=True) if h]))

    # What the robot does: replay with the held joints at the standing pose.
    commanded = raw.copy()
    commanded[:, held] = stand[held]
    sim = sim or build(spec)
    lead, lag = servo_timing(sim, cfg)
    rep = replay_mod.run(sim, commanded, traj.fps, settle_s=cfg.settle_s if sim.floating else 0.0,
                         lead=lead)

    checks.append(_stability(rep))
    if rep.unstable_step is None:
        checks.append(limits.achieved(rep.step_q, rep.step_frame, rep.achieved, spec.lower, spec.upper, names,
                                      cfg.achieved_limit_tolerance_deg))
        # Commanded poses at every frame and half-way between frames (a fast swing can pass through a
        # capsule between two frames); a half-way pose counts for the later frame.
        cmd = rep.commanded_qpos()
        between = (cmd[1:] + cmd[:-1]) / 2
        checks.append(collision.check(
            sim.model, {"commanded": cmd, "commanded_between": between, "achieved": rep.qpos},
            sim.floor_geom, cfg.penetration_tolerance_mm, n_frames=rep.n_frames,
            frames_of={"commanded_between": np.arange(1, rep.n_frames)}))
        active = ~held
        checks.extend(tracking.tracking(commanded[:, active], rep.achieved[:, active],
                                        [n for n, a in zip(names, active, strict=True) if a],
                                        cfg.tracking_max_deg, cfg.tracking_rms_deg, fps=traj.fps,
                                        lag_s=lag[active]))
        checks.append(tracking.saturation(rep.saturated, rep.step_frame, rep.n_frames,
                                          cfg.saturation_share_max, hard="saturation" not in soft,
                                          timestep=rep.timestep,
                                          sustained_s=cfg.saturation_sustained_s))
        if sim.floating:
            checks.extend(balance.check(sim.model, rep.qpos, sim.root_body, sim.floor_geom,
                                        tilt_max_deg=cfg.tilt_max_deg,
                                        slide_max_mm=cfg.foot_slide_max_mm,
                                        contact_min_share=cfg.feet_contact_min_share))
    for c in checks:
        if c.name in soft:
            c.hard = False
    return ValidationReport(spec.name, source, traj.fps, traj.n_frames, rep.timestep, checks, rep)


def servo_timing(sim: SimModel, cfg: ValidationSettings) -> tuple[np.ndarray, np.ndarray]:
    """(lead, residual lag) per spec joint, seconds. ``velocity_feedforward`` (0..1, per robot or a
    ``{joint: value}`` mapping) is the share of each loop's back-EMF lag ``b / kp`` that the servo's
    velocity feedforward removes; the rest is the lag the tracking check allows for."""
    names = sim.spec.joint_names
    ff = np.array([cfg.feedforward(n) for n in names])  # checked in [0, 1] by the robot loader
    lag = sim.loop_lag if len(sim.loop_lag) == len(names) else np.zeros(len(names))
    return ff * lag, (1.0 - ff) * lag


def _per_frame(name: str, values: np.ndarray, limit: float, unit: str, names: list[str]) -> CheckResult:
    return threshold_check(name, values.max(axis=1), limit, unit, joint_of_frame=values.argmax(axis=1),
                           names=names)


def _stability(rep: replay_mod.Replay) -> CheckResult:
    if rep.unstable_step is None:
        return CheckResult("stability", True, 0.0, 0.0, "diverged steps")
    frame = int(rep.step_frame[rep.unstable_step])
    return CheckResult("stability", False, 1.0, 0.0, "diverged steps", frame, [frame], True,
                       {"first_bad_step": rep.unstable_step,
                        "note": "simulation diverged (NaN or runaway velocity); other checks skipped"})


def _fmt(value: float | None) -> str:
    if value is None:
        return "-"
    if value != 0 and (abs(value) >= 1e4 or abs(value) < 1e-3):
        return f"{value:.3g}"
    return f"{value:.3f}".rstrip("0").rstrip(".") if not math.isnan(value) else "nan"


TABLE_HEADER = ("check", "worst", "limit", "unit", "first bad", "verdict")


def table_rows(report: ValidationReport) -> list[tuple[str, ...]]:
    """One row per check: name, worst value, limit, unit, first bad frame (and where), verdict."""
    rows = []
    for c in report.checks:
        verdict = "pass" if c.passed else ("FAIL" if c.hard else "warn")
        where = "-" if c.first_bad_frame is None else str(c.first_bad_frame)
        joint = c.details.get("first_bad_joint")
        if joint and c.first_bad_frame is not None:
            where += f" ({joint})"
        elif c.name == "self_collision" and c.details.get("pairs"):
            p = c.details["pairs"][0]
            where += f" ({p['bodies'][0]}/{p['bodies'][1]})"
        rows.append((c.name, _fmt(c.worst), _fmt(c.limit), c.unit, where, verdict))
    return rows


def format_table(report: ValidationReport) -> str:
    """The short table: check, worst value, limit, unit, first bad frame, verdict."""
    rows = [TABLE_HEADER, *table_rows(report)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.append(verdict_line(report))
    return "\n".join(lines)


def verdict_line(report: ValidationReport) -> str:
    verdict = "PASSED" if report.passed else "FAILED"
    return (f"{verdict}: {report.robot}, {report.n_frames} frames at {report.fps:g} fps "
            f"({report.n_frames / report.fps:.2f} s), replayed at {report.timestep * 1000:g} ms steps")


class ValidationFailed(EmbodyError):
    """Raised by callers that want an exception rather than a report (exit 1)."""

    exit_code = 1
