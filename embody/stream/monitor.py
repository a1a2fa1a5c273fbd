"""Monitoring: each reading is checked against the robot's thresholds; a breach becomes an abort reason.

Thresholds come from the robot YAML's ``monitoring`` section, checked and parsed once by the robot loader
(``embody.robot_settings.parse_monitoring``: unknown keys and out-of-range values are errors; see
docs/robots.md). The tracking error of a joint is the distance from its present
position to the nearest of the last ``tracking_window_ticks`` goals: servos lag their goals by a few
periods when moving fast, and that is not a fault; a servo that stalls or is pushed away is.
Missed replies and tracking error must persist for a number of consecutive ticks before they abort:
one lost packet is retried by the next tick's read, a servo that stays silent is not.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from embody.robot_settings import Thresholds
from embody.stream.sinks import Reading

__all__ = ["Monitor", "Thresholds"]

log = logging.getLogger(__name__)


class Monitor:
    """Stateful checks over the stream of readings; :meth:`check` returns an abort reason or None."""

    def __init__(self, names: Sequence[str], servo_ids: Sequence[int], thresholds: Thresholds,
                 buses: Sequence[str] | None = None) -> None:
        """``buses``: each joint's bus name (``JointSpec.bus``); where there is more than one, a message
        names the bus beside the id, since ids repeat across buses."""
        self.names = tuple(names)
        self.ids = tuple(servo_ids)
        self.buses = tuple(buses) if buses is not None and len(set(buses)) > 1 else None
        self.th = thresholds
        self.missed = np.zeros(len(self.names), dtype=np.int64)
        self.over = np.zeros(len(self.names), dtype=np.int64)
        self.total_missed = 0
        self.incomplete = 0  # readings that lacked at least one servo
        self.corrupt = 0
        self.warned: set[int] = set()
        self.recent: deque[np.ndarray] = deque(maxlen=max(1, thresholds.tracking_window_ticks))

    def _who(self, i: int) -> str:
        on = "" if self.buses is None else f" on bus {self.buses[i]}"
        return f"servo {self.ids[i]}{on} ({self.names[i]})"

    def sent(self, goal: np.ndarray) -> None:
        """Record a goal put on the bus (the tracking error looks at the last few)."""
        self.recent.append(np.asarray(goal, dtype=np.float64))

    def check(self, reading: Reading | None) -> str | None:
        th = self.th
        if reading is None:
            self.missed += 1
            self.total_missed += len(self.names)
            self.incomplete += 1
        else:
            miss = np.zeros(len(self.names), dtype=bool)
            miss[list(reading.missing)] = True
            self.missed = np.where(miss, self.missed + 1, 0)
            self.total_missed += int(miss.sum())
            self.incomplete += int(miss.any())
            self.corrupt += int(reading.corrupt)
            if reading.hw_errors and th.abort_on_hardware_error:
                i, what = sorted(reading.hw_errors.items())[0]
                return f"hardware error on {self._who(i)}: {what}"
            if reading.temperature is not None:
                temp = np.nan_to_num(reading.temperature, nan=-math.inf)
                for i in np.flatnonzero(temp > th.warn_temperature):
                    if int(i) not in self.warned:
                        self.warned.add(int(i))
                        log.warning(
                            "%s at %.0f C (warning at %.0f C)",
                            self._who(int(i)),
                            temp[i],
                            th.warn_temperature,
                        )
                hot = np.flatnonzero(temp > th.max_temperature)
                if hot.size:
                    i = int(hot[0])
                    return (
                        f"{self._who(i)} at {temp[i]:.0f} C, above max_temperature {th.max_temperature:.0f} C"
                    )
            if reading.voltage is not None:
                volts = reading.voltage
                bad = np.flatnonzero(
                    np.isfinite(volts) & ((volts < th.min_voltage) | (volts > th.max_voltage))
                )
                if bad.size:
                    i = int(bad[0])
                    return (
                        f"{self._who(i)} supply at {volts[i]:.1f} V, outside "
                        f"[{th.min_voltage:.1f}, {th.max_voltage:.1f}] V"
                    )
            if self.recent:
                # A servo follows its goals with some lag: measure the distance to the nearest of the
                # last few goals, so a servo that keeps up scores ~0 and one that is stuck grows.
                diffs = np.abs(np.stack(self.recent) - reading.position[None, :])
                err = np.nan_to_num(diffs.min(axis=0), nan=0.0)
                self.over = np.where(err > th.max_tracking_error, self.over + 1, 0)
                bad = np.flatnonzero(self.over >= th.tracking_error_ticks)
                if bad.size:
                    i = int(bad[0])
                    return (
                        f"tracking error on {self._who(i)}: {err[i]:.3f} rad for {self.over[i]} ticks "
                        f"(max_tracking_error {th.max_tracking_error} rad)"
                    )
        gone = np.flatnonzero(self.missed >= th.max_missed_replies)
        if gone.size:
            who = ", ".join(self._who(int(i)) for i in gone)
            n = int(self.missed[gone[0]])
            return f"no valid reply from {who} for {n} consecutive reads (stopped answering)"
        return None
