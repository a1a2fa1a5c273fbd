"""Absolute monotonic deadlines: tick ``k`` is due at ``t0 + k * dt``, so timing errors never add up.

The loop sleeps (``time.sleep`` -> ``clock_nanosleep``) until each deadline; it never spins. A tick that
starts more than one period late is skipped (counted as missed) rather than sent in a burst, so the
motion stays on the shared clock that the audio follows.

The clock is injectable (``StreamOptions.clock``; else ``CLOCK``): ``MonotonicClock`` is the real one;
``SimulatedClock`` (tests) moves only when the loop sleeps, to the deadline at once, so seconds of motion
cost only their computing time and a loaded host cannot make a tick late. Sinks and the bus keep the real
monotonic clock (their reply deadlines are real waits); the streamer converts with ``to_monotonic`` /
``from_monotonic``.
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
    """The streaming loop's clock: ``time.monotonic``, sleeping in ``time.sleep``."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, deadline: float) -> None:
        sleep_until(deadline)

    def from_wall(self, wall_time: float) -> float:
        """A ``time.time()`` instant on this clock."""
        return self.now() + (wall_time - time.time())

    def to_monotonic(self, t: float) -> float:
        """An instant of this clock on ``time.monotonic`` (what sinks and the bus read)."""
        return t

    def from_monotonic(self, t: float) -> float:
        return t


class SimulatedClock(MonotonicClock):
    """A test clock that stands still while the loop computes and jumps to each deadline it sleeps to.
    Real waits (a servo that does not answer) take real time but no simulated time."""

    def __init__(self, start: float | None = None) -> None:
        self.t = time.monotonic() if start is None else float(start)

    def now(self) -> float:
        return self.t

    def sleep_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline)

    def to_monotonic(self, t: float) -> float:
        return time.monotonic() + (t - self.t)

    def from_monotonic(self, t: float) -> float:
        return self.t + (t - time.monotonic())


CLOCK = MonotonicClock()  # the clock of every Streamer whose options name none


@dataclass
class Schedule:
    """Deadlines ``t0 + k * dt`` for k = 0, 1, ... on ``clock``."""

    t0: float
    dt: float
    clock: MonotonicClock = field(default=CLOCK, repr=False)

    def at(self, k: int) -> float:
        return self.t0 + k * self.dt

    def wait(self, k: int) -> None:
        """Sleep until tick ``k`` is due."""
        self.clock.sleep_until(self.at(k))

    def first_due_after(self, t: float) -> int:
        """Smallest k whose deadline is at or after ``t``."""
        return max(0, math.ceil((t - self.t0) / self.dt - 1e-9))
