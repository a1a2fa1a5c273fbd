"""Joint angles <-> servo angles: gears, reversed servos and coupled joints as one linear map.

``servo = A @ joint + offset`` (radians; a servo angle is measured from the servo's centre tick). ``A``
is block-diagonal: a joint with its own servo has the 1x1 block ``gear_ratio`` (servo turns per joint
turn, sign = direction), and a coupled group (ToddlerBot's waist differential: two servos drive two
joints together) has a square block ``servo_from_joint``. The way back from present positions,
``joint = A^-1 @ (servo - offset)``, inverts each block exactly (to float precision), so
``to_joint(to_servo(q)) == q`` to ~1e-15 rad.

The robot loader builds it (``RobotSpec.transmission``); the bus sink's codecs, the emulator's physics
and calibration use it. A leaf: imports nothing of the project.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Transmission:
    """The linear map of one robot, in the spec's joint (= servo) order."""

    matrix: np.ndarray  # (n, n) servo angle per joint angle
    offset: np.ndarray  # (n,) servo angle at joint angle 0 (zero_offset)
    groups: tuple[tuple[int, ...], ...]  # joint indices of every block (coupled groups have > 1)

    @classmethod
    def build(cls, ratios, offsets, couplings=()) -> Transmission:
        """``ratios``/``offsets`` per joint; ``couplings`` = [(joint indices, servo_from_joint block)].
        Raises ``ValueError`` for a zero ratio or a singular block (the loader reports it by key)."""
        n = len(ratios)
        a = np.diag(np.asarray(ratios, dtype=np.float64))
        coupled: set[int] = set()
        groups: list[tuple[int, ...]] = []
        for idx, block in couplings:
            idx = tuple(int(i) for i in idx)
            block = np.asarray(block, dtype=np.float64)
            if block.shape != (len(idx), len(idx)):
                raise ValueError(f"expected a {len(idx)}x{len(idx)} matrix, got shape {block.shape}")
            if coupled & set(idx):
                raise ValueError("a joint is in two couplings")
            coupled |= set(idx)
            sub = np.ix_(idx, idx)
            a[sub] = block
            groups.append(idx)
        groups += [(i,) for i in range(n) if i not in coupled]
        groups.sort()
        t = cls(a, np.asarray(offsets, dtype=np.float64), tuple(groups))
        t._inverse()  # refuse a singular map now, not on the first present position
        return t

    def _inverse(self) -> np.ndarray:
        inv = self.__dict__.get("_inv")
        if inv is None:
            inv = np.zeros_like(self.matrix)
            for g in self.groups:
                sub = np.ix_(g, g)
                block = self.matrix[sub]
                if len(g) == 1:
                    if block[0, 0] == 0.0:
                        raise ValueError("gear ratio 0: the servo does not move the joint")
                    inv[sub] = 1.0 / block
                    continue
                cond = np.linalg.cond(block)
                if not np.isfinite(cond) or cond > 1e8:
                    raise ValueError(f"singular coupling matrix {block.tolist()} "
                                     f"(condition number {cond:.3g})")
                inv[sub] = np.linalg.inv(block)
            object.__setattr__(self, "_inv", inv)
        return inv

    @property
    def inverse(self) -> np.ndarray:
        """(n, n) joint angle per servo angle."""
        return self._inverse()

    def coupled(self, i: int) -> bool:
        return any(i in g and len(g) > 1 for g in self.groups)

    def to_servo(self, q: np.ndarray) -> np.ndarray:
        """Servo angles (rad from centre) for joint angles ``q`` (..., n)."""
        return np.asarray(q, dtype=np.float64) @ self.matrix.T + self.offset

    def to_joint(self, s: np.ndarray) -> np.ndarray:
        """Joint angles for servo angles ``s`` (..., n): the exact inverse of :meth:`to_servo`."""
        return (np.asarray(s, dtype=np.float64) - self.offset) @ self.inverse.T

    def servo_velocity(self, v: np.ndarray) -> np.ndarray:
        return np.asarray(v, dtype=np.float64) @ self.matrix.T

    def joint_velocity(self, sv: np.ndarray) -> np.ndarray:
        return np.asarray(sv, dtype=np.float64) @ self.inverse.T

    def servo_bounds(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per servo, the interval its angle spans while every joint stays in [lower, upper] (the map
        is linear, so the extremes are at the box's corners: sum of each term's min / max)."""
        a = self.matrix
        lo = np.minimum(a * lower[None, :], a * upper[None, :]).sum(axis=1) + self.offset
        hi = np.maximum(a * lower[None, :], a * upper[None, :]).sum(axis=1) + self.offset
        return lo, hi

    def servo_speed(self, joint_speed: np.ndarray) -> np.ndarray:
        """Per servo, its fastest turn (rad/s) when every joint moves at up to ``joint_speed``."""
        return np.abs(self.matrix) @ np.asarray(joint_speed, dtype=np.float64)
