"""Monitoring: each reading is checked against the robot's thresholds; a breach becomes an abort reason.

Thresholds come from the robot YAML's ``monitoring`` section (keys in ``Thresholds.from_mapping``, all
optional; see docs/hardware.md). The tracking error of a joint is the distance from its present
position to the nearest of the last ``tracking_window_ticks`` goals: servos lag their goals by a few
periods when moving fast, and that is not a fault; a servo that stalls or is pushed away is.
Missed replies and tracking error must persist for a number of consecutive ticks before they abort:
one lost packet is retried by the next tick's read, a servo that stays silent is not.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from embody.stream.sinks import Reading

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Thresholds:
    max_tracking_error: float = math.radians(20.0)  # rad between a goal and the position read after it
    tracking_error_ticks: int = 3  # consecutive ticks over max_tracking_error before aborting
    tracking_window_ticks: int = 4  # error = distance to the nearest of the last N goals (servo lag)
    warn_temperature: float = 65.0  # degrees C: logged once per servo
    max_temperature: float = 75.0  # degrees C: abort (the XM430's own Temperature_Limit is 80)
    min_voltage: float = 0.0  # volts, 0 = not checked
    max_voltage: float = math.inf
    max_missed_replies: int = 5  # consecutive reads without a valid reply from one servo
    abort_on_hardware_error: bool = True

    @classmethod
    def from_mapping(cls, data: Mapping | None) -> Thresholds:
        """Read the robot YAML's ``monitoring`` section (degrees, C, V as written there); unknown keys
        are ignored, absent ones keep the defaults above. Keys: see docs/hardware.md."""
        data = dict(data or {})
        conv = {
            "tracking_error_deg": ("max_tracking_error", math.radians),
            "tracking_error_ticks_abort": ("tracking_error_ticks", int),
            "temperature_warn_c": ("warn_temperature", float),
            "temperature_abort_c": ("max_temperature", float),
            "voltage_min_v": ("min_voltage", float),
            "voltage_max_v": ("max_voltage", float),
            "tracking_window_ticks": ("tracking_window_ticks", int),
            "max_missed_replies": ("max_missed_replies", int),
            "abort_on_hardware_error": ("abort_on_hardware_error", bool),
        }
        kwargs = {}
        for key, (name, fn) in conv.items():
            if data.get(key) is not None:
                kwargs[name] = fn(data[key])
        return cls(**kwargs)


class Monitor:
    """Stateful checks over the stream of readings; :meth:`check` returns an abort reason or None."""

    def __init__(self, names: Sequence[str], servo_ids: Sequence[int], thresholds: Thresholds) -> None:
        self.names = tuple(names)
        self.ids = tuple(servo_ids)
        self.th = thresholds
        self.missed = np.zeros(len(self.names), dtype=np.int64)
        self.over = np.zeros(len(self.names), dtype=np.int64)
        self.total_missed = 0
        self.incomplete = 0  # readings that lacked at least one servo
        self.corrupt = 0
        self.warned: set[int] = set()
        self.recent: deque[np.ndarray] = deque(maxlen=max(1, thresholds.tracking_window_ticks))

    def _who(self, i: int) -> str:
        return f"servo {self.ids[i]} ({self.names[i]})"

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
