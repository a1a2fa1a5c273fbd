"""Telemetry: JSON lines (the format in docs/formats.md) and the summary figures shared with the bench.

``{"header": {...}}`` first, one ``{"tick": ...}`` line per goal put on the bus (soft start, trajectory
and ramps alike: the file records every command), and a last ``{"summary": {...}}`` line. Times are on the
monotonic clock, seconds. ``late_ms`` is ``t_sent - t_sched``; a *missed deadline* is a tick whose goal went
out after the next tick was due, or that was skipped because the loop fell a whole period behind.

Every ``status_every`` ticks (and on any tick whose reading reports a hardware error) the tick line also
carries ``status``: each servo's temperature, supply voltage, current and error bits from that tick's
state read. The state read already returns those registers every tick (one contiguous block), so this
costs one longer line per second, no bus traffic.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np


def _rounded(values: np.ndarray | None) -> list[float] | None:
    if values is None:
        return None
    return [round(float(v), 6) for v in values]


def _finite_or_none(values: np.ndarray | None, digits: int) -> list[float | None] | None:
    if values is None:
        return None
    return [round(v, digits) if math.isfinite(v) else None for v in np.asarray(values, dtype=float).tolist()]


def status_of(reading) -> dict:
    """A reading's servo status for the telemetry (joint order; null where a servo gave no value)."""
    return {
        "temperature_c": _finite_or_none(reading.temperature, 1),
        "voltage_v": _finite_or_none(reading.voltage, 2),
        "current_a": _finite_or_none(getattr(reading, "current", None), 3),
        "errors": {str(i): what for i, what in sorted(reading.hw_errors.items())},
    }


@dataclass
class Summary:
    ticks: int = 0
    missed_deadlines: int = 0
    late_ms: list[float] = field(default_factory=list)
    clamps: int = 0
    aborted: bool = False
    reason: str | None = None

    def jitter(self) -> dict[str, float]:
        if not self.late_ms:
            return {"p50": 0.0, "p99": 0.0, "max": 0.0}
        a = np.asarray(self.late_ms)
        return {
            "p50": round(float(np.percentile(a, 50)), 4),
            "p99": round(float(np.percentile(a, 99)), 4),
            "max": round(float(a.max()), 4),
        }

    def as_dict(self) -> dict:
        return {
            "ticks": self.ticks,
            "missed_deadlines": self.missed_deadlines,
            "jitter_ms": self.jitter(),
            "clamps": self.clamps,
            "aborted": self.aborted,
            "reason": self.reason,
        }

    def human(self, rate_hz: float) -> str:
        j = self.jitter()
        status = f"ABORTED: {self.reason}" if self.aborted else "completed"
        return (
            f"stream {status}; {self.ticks} ticks ({self.ticks / rate_hz:.1f} s at {rate_hz:g} Hz), "
            f"missed deadlines {self.missed_deadlines}, jitter p50 {j['p50']:.3f} ms p99 {j['p99']:.3f} ms "
            f"max {j['max']:.3f} ms, clamps {self.clamps}"
        )


class Telemetry:
    """Writes the JSONL file (or nothing, when no path is given) and keeps the summary figures."""

    def __init__(self, path: str | Path | None, header: dict, status_every: int = 30) -> None:
        self.summary = Summary()
        self._fh: IO[str] | None = None
        self.path = None if path is None else Path(path)
        self.status_every = max(1, int(status_every))
        if path is not None:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(path, "w", buffering=1 << 16)
            self._write({"header": header})
        self._since_flush = 0

    def _write(self, obj: dict) -> None:
        if self._fh is not None:
            self._fh.write(json.dumps(obj, separators=(",", ":")) + "\n")

    def tick(
        self,
        k: int,
        t_sched: float,
        t_sent: float,
        goal: np.ndarray,
        present: np.ndarray | None,
        period: float,
        reading=None,
    ) -> None:
        late = (t_sent - t_sched) * 1000.0
        s = self.summary
        s.ticks += 1
        s.late_ms.append(late)
        if t_sent > t_sched + period:
            s.missed_deadlines += 1
        if self._fh is not None:
            if present is not None and not np.isfinite(present).all():
                present = None
            line = {
                "tick": k,
                "t_sched": round(t_sched, 6),
                "t_sent": round(t_sent, 6),
                "late_ms": round(late, 4),
                "goal": _rounded(goal),
                "present": _rounded(present),
            }
            if reading is not None and (s.ticks % self.status_every == 0 or reading.hw_errors):
                line["status"] = status_of(reading)
            self._write(line)
            self._since_flush += 1
            if self._since_flush >= 30:
                self._fh.flush()
                self._since_flush = 0

    def discard(self) -> None:
        """Close and delete the file: the run never started (bad port or configuration, exit 2)."""
        self.close()
        if self.path is not None:
            self.path.unlink(missing_ok=True)

    def skipped(self) -> None:
        self.summary.missed_deadlines += 1

    def close(self) -> None:
        if self._fh is not None:
            self._write({"summary": self.summary.as_dict()})
            self._fh.close()
            self._fh = None
