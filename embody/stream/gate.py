"""The last-stage safety gate: every goal the streamer sends passes here, whatever produced it.

Three rules, applied in this order to each joint: a non-finite target holds the previous goal; the
target is clamped to the joint's position limits; the step from the previous goal is limited to
``max_velocity * dt``. The previous goal starts at the robot's present pose, which must itself lie
within the limits (a robot outside them cannot be commanded without breaking one of the rules, so the
streamer refuses to start). Each rule that changes a value is counted per joint and logged.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

log = logging.getLogger(__name__)

KINDS = ("nan", "position", "velocity")


class SafetyGate:
    """Clamp positions, limit velocity, reject NaN. ``gate(target) -> goal``, arrays (n,) in rad."""

    def __init__(
        self,
        names: Sequence[str],
        lower: np.ndarray,
        upper: np.ndarray,
        max_velocity: np.ndarray,
        dt: float,
    ) -> None:
        self.names = tuple(names)
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.max_step = np.asarray(max_velocity, dtype=np.float64) * float(dt)
        if not (self.lower <= self.upper).all():
            bad = self.names[int(np.argmax(self.lower > self.upper))]
            raise ValueError(f"safety gate: joint {bad!r} has lower > upper")
        if not (self.max_step > 0).all():
            bad = self.names[int(np.argmax(~(self.max_step > 0)))]
            raise ValueError(f"safety gate: joint {bad!r} needs a positive max_velocity")
        self.dt = float(dt)
        self.last: np.ndarray | None = None
        self.counts = {k: np.zeros(len(self.names), dtype=np.int64) for k in KINDS}

    @property
    def clamps(self) -> int:
        """Total (tick, joint) values the gate changed."""
        return int(sum(int(c.sum()) for c in self.counts.values()))

    def outside_limits(self, q: np.ndarray, tol: float = 1e-9) -> list[str]:
        q = np.asarray(q, dtype=np.float64)
        bad = ~np.isfinite(q) | (q < self.lower - tol) | (q > self.upper + tol)
        return [self.names[i] for i in np.flatnonzero(bad)]

    def reset(self, present: np.ndarray) -> None:
        """Start from the robot's present pose (must be finite and within limits: see module docstring)."""
        present = np.asarray(present, dtype=np.float64)
        bad = self.outside_limits(present)
        if bad:
            raise ValueError(f"present pose outside limits or unknown for {', '.join(bad)}")
        self.last = present.copy()

    def _count(self, kind: str, mask: np.ndarray, before: np.ndarray, after: np.ndarray) -> None:
        if not mask.any():
            return
        for i in np.flatnonzero(mask):
            if self.counts[kind][i] == 0:
                log.warning(
                    "safety gate: %s clamp on %s (%.4f -> %.4f rad); further ones counted",
                    kind,
                    self.names[i],
                    before[i],
                    after[i],
                )
            else:
                log.debug(
                    "safety gate: %s clamp on %s (%.4f -> %.4f rad)", kind, self.names[i], before[i], after[i]
                )
        self.counts[kind] += mask

    def __call__(self, target: np.ndarray) -> np.ndarray:
        if self.last is None:
            raise RuntimeError("safety gate used before reset(present)")
        t = np.array(target, dtype=np.float64, copy=True)
        if t.shape != self.last.shape:
            raise ValueError(f"safety gate: expected {self.last.shape[0]} joint values, got shape {t.shape}")
        nan = ~np.isfinite(t)
        self._count("nan", nan, t, self.last)
        t[nan] = self.last[nan]
        clipped = np.clip(t, self.lower, self.upper)
        self._count("position", clipped != t, t, clipped)
        delta = clipped - self.last
        fast = np.abs(delta) > self.max_step
        goal = np.where(fast, self.last + np.clip(delta, -self.max_step, self.max_step), clipped)
        self._count("velocity", fast, clipped, goal)
        # Guard the arithmetic too: the result is within limits by construction, clip for float safety.
        goal = np.clip(goal, self.lower, self.upper)
        self.last = goal
        return goal.copy()
