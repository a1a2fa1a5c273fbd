"""One module per validation check; each returns ``CheckResult``s computed from a ``Replay``.

Frames are trajectory frame indices (0-based). ``worst`` is the worst value found, ``limit`` the
threshold it is compared with (same unit), ``first_bad_frame`` the first frame over it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

MAX_FRAMES_LISTED = 200


@dataclass
class CheckResult:
    name: str
    passed: bool
    worst: float | None
    limit: float | None
    unit: str
    first_bad_frame: int | None = None
    frames: list[int] = field(default_factory=list)
    hard: bool = True
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "passed": self.passed,
            "hard": self.hard,
            "worst": self.worst,
            "limit": self.limit,
            "unit": self.unit,
            "first_bad_frame": self.first_bad_frame,
            "n_bad_frames": self.details.get("n_bad_frames", len(self.frames)),
            "frames": self.frames,
            **{k: v for k, v in self.details.items() if k != "n_bad_frames"},
        }


def bad_frames(mask: np.ndarray) -> tuple[int | None, list[int], int]:
    """(first bad frame, up to MAX_FRAMES_LISTED bad frames, count) of a per-frame boolean mask."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None, [], 0
    return int(idx[0]), [int(i) for i in idx[:MAX_FRAMES_LISTED]], int(idx.size)


def threshold_check(
    name: str, per_frame: np.ndarray, limit: float, unit: str, *, joint_of_frame: np.ndarray | None = None,
    names: list[str] | None = None, hard: bool = True, **details: Any,
) -> CheckResult:
    """A check that fails on frames where ``per_frame`` (worst over joints) exceeds ``limit``."""
    per_frame = np.asarray(per_frame, dtype=np.float64)
    worst = float(np.max(per_frame)) if per_frame.size else 0.0
    first, frames, count = bad_frames(per_frame > limit)
    info: dict[str, Any] = {"n_bad_frames": count, **details}
    if first is not None and joint_of_frame is not None and names is not None:
        info["first_bad_joint"] = names[int(joint_of_frame[first])]
    if per_frame.size and joint_of_frame is not None and names is not None:
        info["worst_joint"] = names[int(joint_of_frame[int(np.argmax(per_frame))])]
        info["worst_frame"] = int(np.argmax(per_frame))
    return CheckResult(name, first is None, round(worst, 6), limit, unit, first, frames, hard, info)
