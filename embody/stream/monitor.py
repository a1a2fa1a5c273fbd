"""Monitoring: each reading is checked against the robot's thresholds; a breach becomes an abort reason.

Thresholds come from the robot YAML's ``monitoring`` section (keys below, all optional; see
docs/hardware.md). Missed replies and tracking error must persist for a number of consecutive ticks
before they abort: one lost packet is retried by the next tick's read, a servo that stays silent is not.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np

from embody.stream.sinks import Reading


@dataclass(frozen=True)
class Thresholds:
    max_tracking_error: float = 0.5  # rad between the goal sent before a read and the position it returns
    tracking_error_ticks: int = 15  # consecutive ticks over max_tracking_error before aborting
    max_temperature: float = 70.0  # degrees C
    max_missed_replies: int = 5  # consecutive reads without a valid reply from one servo
    abort_on_hardware_error: bool = True

    @classmethod
    def from_mapping(cls, data: Mapping | None) -> Thresholds:
        """Read the YAML ``monitoring`` section; unknown keys are ignored (other parts may use them)."""
        data = dict(data or {})
        aliases = {
            "max_tracking_error_rad": "max_tracking_error",
            "max_temperature_c": "max_temperature",
            "max_missed": "max_missed_replies",
            "missed_replies": "max_missed_replies",
            "hardware_error": "abort_on_hardware_error",
        }
        for alias, name in aliases.items():
            if alias in data and name not in data:
                data[name] = data[alias]
        kwargs = {}
        for f in fields(cls):
            if f.name in data and data[f.name] is not None:
                kwargs[f.name] = type(f.default)(data[f.name])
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
        self.corrupt = 0

    def _who(self, i: int) -> str:
        return f"servo {self.ids[i]} ({self.names[i]})"

    def check(self, reading: Reading | None, goal_before: np.ndarray | None) -> str | None:
        th = self.th
        if reading is None:
            self.missed += 1
            self.total_missed += len(self.names)
        else:
            miss = np.zeros(len(self.names), dtype=bool)
            miss[list(reading.missing)] = True
            self.missed = np.where(miss, self.missed + 1, 0)
            self.total_missed += int(miss.sum())
            self.corrupt += int(reading.corrupt)
            if reading.hw_errors and th.abort_on_hardware_error:
                i, what = sorted(reading.hw_errors.items())[0]
                return f"hardware error on {self._who(i)}: {what}"
            if reading.temperature is not None:
                temp = np.nan_to_num(reading.temperature, nan=-math.inf)
                hot = np.flatnonzero(temp > th.max_temperature)
                if hot.size:
                    i = int(hot[0])
                    return (
                        f"{self._who(i)} at {temp[i]:.0f} C, above max_temperature {th.max_temperature:.0f} C"
                    )
            if goal_before is not None:
                err = np.abs(np.nan_to_num(reading.position - goal_before, nan=0.0))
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
            return f"{who} stopped answering: {int(self.missed[gone[0]])} consecutive missed replies"
        return None
