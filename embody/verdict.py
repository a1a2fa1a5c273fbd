"""The validation verdict: what `embody validate` leaves for `embody stream` to check.

A verdict binds one result (passed, and which hard checks failed) to three hashes: the resolved robot
(``RobotSpec.to_dict()`` without its file paths, plus the MJCF's bytes), the trajectory's content
(names, positions as float64, fps) and the settings it was validated with (gains, tick rate). The
streamer recomputes the three and plays only a trajectory with a passing verdict for all of them.

The verdicts live *beside* the trajectory, in ``<name>.verdict.json`` (format in docs/formats.md), not
inside it: validation then never rewrites the user's motion file (a read-only file, a file shared with
another robot, an interrupted write), and the content hash already detects a trajectory that changed
since. One file holds a verdict per (robot, settings): validating the same trajectory for two robots
keeps both; an entry whose trajectory hash no longer matches is dropped on the next write.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from embody.errors import EmbodyError

FORMAT = "embody-verdict/1"


class VerdictError(EmbodyError):
    """No passing verdict for this trajectory, robot and settings (exit 2): nothing was streamed."""


def verdict_path(trajectory: str | os.PathLike) -> Path:
    """``walk.npz`` -> ``walk.verdict.json`` in the same folder."""
    p = Path(trajectory)
    return p.with_name(p.stem + ".verdict.json")


def _sha256_json(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def robot_digest(spec) -> str:
    """Hash of the resolved robot: every setting of ``to_dict()`` (per-joint gains included) but where
    its files lie and the one-off ``--gains`` override (a run setting), plus the MJCF file's bytes (the
    model validation replayed). Moving a checkout keeps it; editing the YAML or the MJCF changes it."""
    data = dict(spec.to_dict())
    data.pop("path", None)
    data.pop("mjcf", None)
    data.pop("gains_override", None)  # a run setting (``--gains``): compared in ``settings``, by name
    try:
        data["mjcf_sha256"] = hashlib.sha256(Path(spec.mjcf).read_bytes()).hexdigest()
    except OSError:
        data["mjcf_sha256"] = None
    return _sha256_json(data)


def trajectory_digest(traj) -> str:
    """Hash of what a trajectory asks for: joint names, positions (float64, little endian) and fps."""
    h = hashlib.sha256()
    h.update("\0".join(traj.names).encode() + b"\0\0")
    pos = np.ascontiguousarray(np.asarray(traj.positions, dtype="<f8"))
    h.update(str(pos.shape).encode())
    h.update(pos.tobytes())
    h.update(np.float64(traj.fps).astype("<f8").tobytes())
    return h.hexdigest()


def settings(gains: Sequence[int] | None = None, rate_hz: float = 30.0) -> dict[str, Any]:
    """The run settings a verdict holds for: ``gains`` raw (P, I, D) for every servo, or None for the
    robot's own; ``rate_hz`` the tick rate."""
    return {"gains": None if gains is None else [int(g) for g in gains], "rate_hz": float(rate_hz)}


def describe_settings(s: dict[str, Any]) -> str:
    gains = "the robot's gains" if s.get("gains") is None else "gains " + ",".join(map(str, s["gains"]))
    return f"{gains} at {s.get('rate_hz', 0):g} Hz"


@dataclass
class Verdict:
    robot: str
    robot_sha256: str
    trajectory_sha256: str
    settings: dict[str, Any]
    passed: bool
    failed_checks: list[str] = field(default_factory=list)
    validated_at: str = ""
    embody_version: str = ""

    def key(self) -> tuple[str, str]:
        return self.robot_sha256, _sha256_json(self.settings)


def from_report(spec, traj, report) -> Verdict:
    """The verdict of a ``sim.validate.ValidationReport`` for this robot (with its ``--gains``
    override, ``RobotSpec.with_gains``, as validated), trajectory and settings."""
    from embody import __version__

    gains = getattr(spec, "gains_override", None)
    failed = [c.name for c in report.checks if c.hard and not c.passed]
    return Verdict(
        robot=spec.name, robot_sha256=robot_digest(spec), trajectory_sha256=trajectory_digest(traj),
        settings=settings(gains, spec.rate_hz), passed=bool(report.passed), failed_checks=failed,
        validated_at=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"), embody_version=__version__,
    )  # fmt: skip


def read_verdicts(path: Path) -> list[Verdict]:
    """The verdicts in ``path``; [] when it does not exist. VerdictError when it is not a verdict file."""
    if not path.exists():
        return []
    try:
        doc = json.loads(path.read_text())
        if doc.get("format") != FORMAT:
            raise ValueError(f"format {doc.get('format')!r}, expected {FORMAT!r}")
        return [Verdict(**v) for v in doc["verdicts"]]
    except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
        raise VerdictError(
            f"{path}: not a readable verdict file ({exc}); run `embody validate` again"
        ) from None


def write_verdict(trajectory: str | os.PathLike, verdict: Verdict) -> Path:
    """Add ``verdict`` to the trajectory's verdict file (replacing one for the same robot and settings,
    dropping those of older contents); written atomically, so a crash never leaves half a file."""
    path = verdict_path(trajectory)
    try:
        old = read_verdicts(path)
    except VerdictError:
        old = []  # an unreadable file holds nothing worth keeping: it is replaced
    keep = [v for v in old if v.trajectory_sha256 == verdict.trajectory_sha256 and v.key() != verdict.key()]
    doc = {"format": FORMAT, "verdicts": [asdict(v) for v in [*keep, verdict]]}
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(json.dumps(doc, indent=2) + "\n")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def check_verdict(trajectory: str | os.PathLike, spec, traj, run_settings: dict[str, Any]) -> Verdict:
    """The passing verdict for this trajectory file's content, robot and settings; else VerdictError
    saying what is missing and what to run."""
    path = verdict_path(trajectory)
    todo = f"run `embody validate {trajectory} --robot {spec.name}` first (or stream with --unvalidated)"
    verdicts = read_verdicts(path)
    if not verdicts:
        raise VerdictError(f"{trajectory}: not validated (no {path.name}); {todo}")
    content = trajectory_digest(traj)
    same_traj = [v for v in verdicts if v.trajectory_sha256 == content]
    if not same_traj:
        raise VerdictError(f"{trajectory}: changed since it was validated (content hash differs); {todo}")
    robot = robot_digest(spec)
    same_robot = [v for v in same_traj if v.robot_sha256 == robot]
    if not same_robot:
        names = ", ".join(sorted({v.robot for v in same_traj}))
        raise VerdictError(
            f"{trajectory}: validated for {names}, not for this {spec.name} description (its YAML or MJCF "
            f"differs); {todo}"
        )
    key = _sha256_json(run_settings)
    match = [v for v in same_robot if _sha256_json(v.settings) == key]
    if not match:
        had = "; ".join(describe_settings(v.settings) for v in same_robot)
        raise VerdictError(
            f"{trajectory}: validated with {had}, not with {describe_settings(run_settings)}; validate "
            "with these settings, or stream with the validated ones (or --unvalidated)"
        )
    verdict = match[-1]
    if not verdict.passed:
        raise VerdictError(
            f"{trajectory}: FAILED validation for {spec.name} ({', '.join(verdict.failed_checks) or '?'}); "
            "nothing was streamed: fix the trajectory (or --unvalidated to stream it through the gate anyway)"
        )
    return verdict
