"""Absolute monotonic deadlines: tick ``k`` is due at ``t0 + k * dt``, so timing errors never add up.

The loop sleeps (``time.sleep`` -> ``clock_nanosleep``) until each deadline; it never spins. A tick that
starts more than one period late is skipped (counted as missed) rather than sent in a burst, so the
motion stays on the shared clock that the audio follows.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

now = time.monotonic


def sleep_until(deadline: float) -> None:
    """Sleep until the monotonic clock reaches ``deadline`` (returns at once if it has)."""
    while True:
        left = deadline - now()
        if left <= 0:
            return
        time.sleep(left)


def wall_to_monotonic(wall_time: float) -> float:
    """A ``time.time()`` instant (shared between processes/hosts by NTP) on this process's monotonic clock."""
    return now() + (wall_time - time.time())


@dataclass
class Schedule:
    """Deadlines ``t0 + k * dt`` for k = 0, 1, ..."""

    t0: float
    dt: float

    def at(self, k: int) -> float:
        return self.t0 + k * self.dt

    def first_due_after(self, t: float) -> int:
        """Smallest k whose deadline is at or after ``t``."""
        import math

        return max(0, math.ceil((t - self.t0) / self.dt - 1e-9))
