"""Joint radians <-> servo ticks, per joint: zero offset, direction and the 0/4095 seam.

Convention (also in docs/hardware.md): the servo's own angle is ``servo = zero_offset + direction * q``
radians from the model's centre tick (2048 on X/MX, 512 on AX-12A), so ``zero_offset`` is what the servo
reads when the joint is in its zero pose (``embody calibrate`` records it) and ``direction`` (+1/-1)
says whether joint and servo turn the same way.

In position mode a servo can only reach ticks ``position_min..position_max`` (0..4095): the part of a
joint's range that maps across that seam cannot be driven at all, so :meth:`JointCodec.narrowed` cuts
the limits to the reachable part (the driver warns) and :meth:`JointCodec.check_range` refuses a range
that lies wholly beyond it. Present positions near the seam are unwrapped to the representation nearest
the joint's range, so a reading of 4095 and one of 0 do not look like a full-turn jump.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from embody.errors import EmbodyError
from embody.servo.tables import ControlTable


class JointRangeError(EmbodyError, ValueError):
    """A joint's limits cannot be reached by its servo in position mode (exit 2)."""


def _wrap(x: float) -> float:
    """Wrap to [-pi, pi)."""
    return (x + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class JointCodec:
    """Converts one joint's angle (rad) to its servo's goal ticks and back."""

    name: str
    servo_id: int
    table: ControlTable
    direction: int = 1
    zero_offset: float = 0.0
    lower: float = -math.pi
    upper: float = math.pi

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise JointRangeError(f"joint {self.name!r} (servo {self.servo_id}): direction must be +1 or -1")

    @property
    def mid(self) -> float:
        return 0.5 * (self.lower + self.upper)

    def servo_angle(self, q: float) -> float:
        return self.zero_offset + self.direction * float(q)

    def to_ticks(self, q: float) -> int:
        """Goal ticks for joint angle ``q`` (rad), clipped to the servo's position range as a last resort."""
        return self.table.rad_to_tick(self.servo_angle(q), clip=True)

    def unclipped_ticks(self, q: float) -> int:
        return self.table.rad_to_tick(self.servo_angle(q), clip=False)

    def from_ticks(self, ticks: int) -> float:
        """Joint angle (rad) for a present position, unwrapped to lie nearest the joint's range."""
        q = self.direction * (self.table.tick_to_rad(ticks) - self.zero_offset)
        span = self.table.ticks_per_rev * self.table.rad_per_tick
        if span >= 2.0 * math.pi - 1e-9:  # a full-turn encoder: the seam is a wrap, not a wall
            q = self.mid + _wrap(q - self.mid)
        return q

    def reachable(self) -> tuple[float, float]:
        """The joint-angle interval the servo can reach in position mode (its ticks, through the offset)."""
        t = self.table
        a = self.direction * (t.tick_to_rad(t.position_min) - self.zero_offset)
        b = self.direction * (t.tick_to_rad(t.position_max) - self.zero_offset)
        return min(a, b), max(a, b)

    def narrowed(self) -> JointCodec:
        """This joint with its limits cut to what the servo can reach (the seam is a wall in position
        mode); raises JointRangeError if nothing of the range is reachable."""
        lo, hi = self.reachable()
        new_lo, new_hi = max(self.lower, lo), min(self.upper, hi)
        if new_lo >= new_hi:
            self.check_range()
        if (new_lo, new_hi) == (self.lower, self.upper):
            return self
        return dataclasses.replace(self, lower=new_lo, upper=new_hi)

    def check_range(self) -> None:
        """Refuse joints whose [lower, upper] maps outside the servo's reachable ticks (the seam)."""
        lo_t, hi_t = sorted((self.unclipped_ticks(self.lower), self.unclipped_ticks(self.upper)))
        t = self.table
        if lo_t < t.position_min or hi_t > t.position_max:
            raise JointRangeError(
                f"joint {self.name!r} (servo {self.servo_id}): limits "
                f"[{self.lower:.3f}, {self.upper:.3f}] rad "
                f"map to ticks [{lo_t}, {hi_t}], outside {t.position_min}..{t.position_max} of position mode "
                f"(the range crosses the servo's seam); re-zero with `embody calibrate` or narrow the limits"
            )


def encode(codecs: list[JointCodec], q: np.ndarray) -> dict[int, int]:
    """Goal ticks by servo id for joint angles ``q`` (n,) in codec order."""
    return {c.servo_id: c.to_ticks(v) for c, v in zip(codecs, q, strict=True)}


def decode(codecs: list[JointCodec], ticks: dict[int, int]) -> np.ndarray:
    """Joint angles (n,) from present ticks by servo id; NaN where a servo gave no reading."""
    return np.array(
        [c.from_ticks(ticks[c.servo_id]) if c.servo_id in ticks else math.nan for c in codecs],
        dtype=np.float64,
    )
