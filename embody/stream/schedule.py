"""Absolute monotonic deadlines: tick ``k`` is due at ``t0 + k * dt``, so timing errors never add up.

The loop sleeps (``time.sleep`` -> ``clock_nanosleep``) until each deadline; it never spins. A tick that
starts more than one period late is skipped (counted as missed) rather than sent in a burst, so the
motion stays on the shared clock that the audio follows.

The clock is injectable: ``MonotonicClock`` is the real one; ``SkippingClock`` (tests) runs with it but
jumps over every sleep instead of waiting, so a 6 s stream costs only its computing time while the work
in a tick still takes its real time (a slow tick is late exactly as on a real host). Sinks and the bus
keep the real monotonic clock; the streamer converts with ``to_monotonic`` / ``from_monotonic``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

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


class MonotonicClock:
    """The streaming loop's clock: ``time.monotonic`` plus ``offset`` (0 here, grown by SkippingClock)."""

    def __init__(self) -> None:
        self.offset = 0.0

    def now(self) -> float:
        return time.monotonic() + self.offset

    def sleep_until(self, deadline: float) -> None:
        sleep_until(self.to_monotonic(deadline))

    def from_wall(self, wall_time: float) -> float:
        """A ``time.time()`` instant on this clock."""
        return self.now() + (wall_time - time.time())

    def to_monotonic(self, t: float) -> float:
        """An instant of this clock on ``time.monotonic`` (what sinks and the bus read)."""
        return t - self.offset

    def from_monotonic(self, t: float) -> float:
        return t + self.offset


class SkippingClock(MonotonicClock):
    """A test clock: every sleep returns at once and moves this clock to the deadline instead."""

    def sleep_until(self, deadline: float) -> None:
        left = deadline - self.now()
        if left > 0:
            self.offset += left


MONOTONIC = MonotonicClock()


@dataclass
class Schedule:
    """Deadlines ``t0 + k * dt`` for k = 0, 1, ... on ``clock``."""

    t0: float
    dt: float
    clock: MonotonicClock = field(default=MONOTONIC, repr=False)

    def at(self, k: int) -> float:
        return self.t0 + k * self.dt

    def wait(self, k: int) -> None:
        """Sleep until tick ``k`` is due."""
        self.clock.sleep_until(self.at(k))

    def first_due_after(self, t: float) -> int:
        """Smallest k whose deadline is at or after ``t``."""
        return max(0, math.ceil((t - self.t0) / self.dt - 1e-9))
