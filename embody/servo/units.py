"""Joint radians <-> servo ticks, per joint: zero offset, gear ratio (sign = direction), the 0/4095 seam,
and coupled joints (:class:`ServoMap`).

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
from embody.transmission import Transmission


class JointRangeError(EmbodyError, ValueError):
    """A joint's limits cannot be reached by its servo in position mode (exit 2)."""


def _wrap(x: float) -> float:
    """Wrap to [-pi, pi)."""
    return (x + math.pi) % (2.0 * math.pi) - math.pi


#: extended-position (multi-turn) mode: Goal_Position -1,048,575..1,048,575 (XM430 e-manual, Goal Position)
EXTENDED_TICKS = 1_048_575


@dataclass(frozen=True)
class JointCodec:
    """Converts one joint's angle (rad) to its servo's goal ticks and back.

    ``servo = zero_offset + direction * gear * q`` (``gear`` > 0: servo turns per joint turn). In
    ``extended`` (multi-turn) mode the encoder counts turns, so there is no seam and no unwrapping. A
    coupled joint's servo angle comes from :class:`ServoMap` instead (its codec has gear 1)."""

    name: str
    servo_id: int
    table: ControlTable
    direction: int = 1
    zero_offset: float = 0.0
    lower: float = -math.pi
    upper: float = math.pi
    gear: float = 1.0
    extended: bool = False

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise JointRangeError(f"joint {self.name!r} (servo {self.servo_id}): direction must be +1 or -1")
        if not self.gear > 0:
            raise JointRangeError(f"joint {self.name!r} (servo {self.servo_id}): gear must be > 0")

    @property
    def ratio(self) -> float:
        """Servo turns per joint turn, signed."""
        return self.direction * self.gear

    @property
    def mid(self) -> float:
        return 0.5 * (self.lower + self.upper)

    @property
    def tick_range(self) -> tuple[int, int]:
        """The ticks this servo's mode can reach."""
        if self.extended:
            return -EXTENDED_TICKS, EXTENDED_TICKS
        return self.table.position_min, self.table.position_max

    def servo_angle(self, q: float) -> float:
        return self.zero_offset + self.ratio * float(q)

    def angle_to_ticks(self, s: float, clip: bool = True) -> int:
        """Ticks for a servo angle (rad from centre), clipped to the mode's range when ``clip``."""
        tick = self.table.rad_to_tick(s, clip=False)
        if clip:
            lo, hi = self.tick_range
            tick = max(lo, min(hi, tick))
        return tick

    def to_ticks(self, q: float) -> int:
        """Goal ticks for joint angle ``q`` (rad), clipped to the servo's position range as a last resort."""
        return self.angle_to_ticks(self.servo_angle(q))

    def unclipped_ticks(self, q: float) -> int:
        return self.angle_to_ticks(self.servo_angle(q), clip=False)

    def from_ticks(self, ticks: int) -> float:
        """Joint angle (rad) for a present position, unwrapped to lie nearest the joint's range."""
        q = (self.table.tick_to_rad(ticks) - self.zero_offset) / self.ratio
        span = self.table.ticks_per_rev * self.table.rad_per_tick
        if not self.extended and span >= 2.0 * math.pi - 1e-9:  # a full-turn encoder: the seam is a wrap
            if self.gear == 1.0:
                q = self.mid + _wrap(q - self.mid)
            else:  # one servo turn is 1/gear of a joint turn
                q = self.mid + _wrap((q - self.mid) * self.gear) / self.gear
        return q

    def reachable(self) -> tuple[float, float]:
        """The joint-angle interval the servo can reach in its mode (its ticks, through the offset)."""
        t = self.table
        lo_t, hi_t = self.tick_range
        a = (t.tick_to_rad(lo_t) - self.zero_offset) / self.ratio
        b = (t.tick_to_rad(hi_t) - self.zero_offset) / self.ratio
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
        t_lo, t_hi = self.tick_range
        if lo_t < t_lo or hi_t > t_hi:
            raise JointRangeError(
                f"joint {self.name!r} (servo {self.servo_id}): limits "
                f"[{self.lower:.3f}, {self.upper:.3f}] rad "
                f"map to ticks [{lo_t}, {hi_t}], outside {t_lo}..{t_hi} of "
                f"{'extended-' if self.extended else ''}position mode "
                f"(the range crosses the servo's seam); re-zero with `embody calibrate` or narrow the limits"
            )


@dataclass(frozen=True, eq=False)
class ServoMap:
    """All of a robot's codecs plus its couplings: joint vector <-> servo ticks.

    Uncoupled joints go through their own codec; a coupled group's servo angles are
    ``servo_from_joint @ q + zero_offset`` and come back through the exact inverse (``Transmission``).
    Every goal is clipped to the servo's own limits (the ticks of its joints' limits through the map,
    which the sink writes as Min/Max_Position_Limit), so none can leave them."""

    codecs: tuple[JointCodec, ...]
    transmission: Transmission

    @classmethod
    def uncoupled(cls, codecs: list[JointCodec]) -> ServoMap:
        return cls(tuple(codecs),
                   Transmission.build([c.ratio for c in codecs], [c.zero_offset for c in codecs]))

    def __post_init__(self) -> None:
        for k, c in enumerate(self.codecs):
            if not self.transmission.coupled(k) and c.ratio != self.transmission.matrix[k, k]:
                raise ValueError(f"joint {c.name}: codec ratio {c.ratio:g} is not the transmission's "
                                 f"{self.transmission.matrix[k, k]:g}")
        lo, hi = self.transmission.servo_bounds(np.array([c.lower for c in self.codecs]),
                                                np.array([c.upper for c in self.codecs]))
        object.__setattr__(self, "_bounds", (lo, hi))
        limits = [tuple(sorted((c.angle_to_ticks(a, clip=False), c.angle_to_ticks(b, clip=False))))
                  for c, a, b in zip(self.codecs, lo, hi, strict=True)]
        object.__setattr__(self, "_limits", limits)
        coupled = [g for g in self.transmission.groups if len(g) > 1]
        object.__setattr__(self, "_coupled",
                           [(list(g), self.transmission.inverse[np.ix_(g, g)]) for g in coupled])

    @property
    def ids(self) -> list[int]:
        return [c.servo_id for c in self.codecs]

    def servo_tick_limits(self) -> list[tuple[int, int]]:
        """Per servo, (min, max) goal ticks: its joints' limits through the map."""
        return list(self._limits)  # type: ignore[attr-defined]

    def servo_angles(self, q: np.ndarray) -> np.ndarray:
        return self.transmission.to_servo(q)

    def encode(self, q: np.ndarray) -> dict[int, int]:
        """Goal ticks by servo id for joint angles ``q`` (n,), each within its servo's limits."""
        q = np.asarray(q, dtype=np.float64)
        if self._coupled:  # type: ignore[attr-defined]
            s = self.transmission.to_servo(q)
            ticks = [c.angle_to_ticks(float(v)) for c, v in zip(self.codecs, s, strict=True)]
        else:  # each joint through its own codec (the same arithmetic as before couplings existed)
            ticks = [c.to_ticks(v) for c, v in zip(self.codecs, q, strict=True)]
        return {c.servo_id: max(lo, min(hi, t))
                for c, t, (lo, hi) in zip(self.codecs, ticks, self._limits, strict=True)}  # type: ignore[attr-defined]

    def decode(self, ticks: dict[int, int]) -> np.ndarray:
        """Joint angles (n,) from present ticks by servo id; NaN where a servo of the joint gave none."""
        if not self._coupled:  # type: ignore[attr-defined]
            return decode(list(self.codecs), ticks)
        lo, hi = self._bounds  # type: ignore[attr-defined]
        s = np.full(len(self.codecs), math.nan)
        for k, c in enumerate(self.codecs):
            if c.servo_id not in ticks:
                continue
            a = c.table.tick_to_rad(ticks[c.servo_id])
            span = c.table.ticks_per_rev * c.table.rad_per_tick
            if not c.extended and span >= 2.0 * math.pi - 1e-9:  # unwrap nearest the servo's own range
                mid = 0.5 * (lo[k] + hi[k])
                a = mid + _wrap(a - mid)
            s[k] = a
        tr = self.transmission
        q = np.full(len(self.codecs), math.nan)
        for k, c in enumerate(self.codecs):  # uncoupled joints: their own codec, unwrapped as ever
            if c.servo_id in ticks and not tr.coupled(k):
                q[k] = c.from_ticks(ticks[c.servo_id])
        for idx, inv in self._coupled:  # type: ignore[attr-defined]
            if not np.isnan(s[idx]).any():
                q[idx] = inv @ (s[idx] - tr.offset[idx])
        return q

    def joint_velocity(self, servo_rad_s: np.ndarray) -> np.ndarray:
        """Joint velocities from servo velocities; a missing reading (NaN) spoils only its own joint, or
        its coupled group."""
        sv = np.asarray(servo_rad_s, dtype=np.float64)
        out = sv / np.array([c.ratio for c in self.codecs])
        for idx, inv in self._coupled:  # type: ignore[attr-defined]
            out[idx] = inv @ sv[idx]
        return out


def encode(codecs: list[JointCodec] | ServoMap, q: np.ndarray) -> dict[int, int]:
    """Goal ticks by servo id for joint angles ``q`` (n,) in codec order."""
    if isinstance(codecs, ServoMap):
        return codecs.encode(q)
    return {c.servo_id: c.to_ticks(v) for c, v in zip(codecs, q, strict=True)}


def decode(codecs: list[JointCodec] | ServoMap, ticks: dict[int, int]) -> np.ndarray:
    """Joint angles (n,) from present ticks by servo id; NaN where a servo gave no reading."""
    if isinstance(codecs, ServoMap):
        return codecs.decode(ticks)
    return np.array(
        [c.from_ticks(ticks[c.servo_id]) if c.servo_id in ticks else math.nan for c in codecs],
        dtype=np.float64,
    )
