"""The skeleton: joint tree, rest offsets (metres), BVH channel layout and rotation order per joint.

Offsets are metres whatever unit the file used; ``scale`` remembers metres per file unit so a BVH is
written back in its own unit. Parents always precede their children (BVH order), which lets forward
kinematics walk the joints in index order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from embody.motion.errors import MotionFormatError

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
KNOWN_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS

#: Metres per unit for the units ``read_bvh(units=...)`` accepts.
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


def rotation_order_of(channels: tuple[str, ...]) -> str:
    """Intrinsic rotation order ('ZXY', ...) from a joint's channel names; 'XYZ' if it has none."""
    order = "".join(c[0].upper() for c in channels if c in ROTATION_CHANNELS)
    return order if len(order) == 3 else "XYZ"


def default_channels(n_joints: int, order: str = "ZXY") -> list[tuple[str, ...]]:
    """Root with positions + rotations, every other joint rotations only (the common BVH layout)."""
    rot = tuple(f"{a}rotation" for a in order)
    return [POSITION_CHANNELS + rot] + [rot] * (n_joints - 1)


@dataclass(eq=False)
class Skeleton:
    """A joint tree in metres.

    ``channels[j]`` are joint j's BVH channel names in file order (empty tuple: none); the rotation
    order follows from them. ``end_sites`` are (parent joint index, offset (3,) metres) pairs, kept so
    a written BVH keeps its leaf bones. ``scale`` is metres per file unit (0.01 for centimetres).
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]] | None = None
    end_sites: list[tuple[int, np.ndarray]] = field(default_factory=list)
    scale: float = 0.01

    def __post_init__(self) -> None:
        self.names = [str(n) for n in self.names]
        self.parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        n = len(self.names)
        if self.channels is None:
            self.channels = default_channels(n)
        self.channels = [tuple(c) for c in self.channels]
        if not (len(self.parents) == len(self.offsets) == len(self.channels) == n):
            raise MotionFormatError(
                f"skeleton: {n} names, {len(self.parents)} parents, {len(self.offsets)} offsets and "
                f"{len(self.channels)} channel lists; expected one of each per joint"
            )
        if n == 0:
            raise MotionFormatError("skeleton: no joints; expected at least a root")
        if self.parents[0] != -1:
            raise MotionFormatError("skeleton: joint 0 must be the root (parent -1)")
        for j in range(1, n):
            if not 0 <= self.parents[j] < j:
                raise MotionFormatError(
                    f"skeleton: joint {self.names[j]!r} has parent {self.parents[j]}; expected a joint "
                    f"listed before it"
                )
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise MotionFormatError(f"skeleton: duplicate joint names {dup}")
        for j, ch in enumerate(self.channels):
            bad = [c for c in ch if c not in KNOWN_CHANNELS]
            if bad:
                raise MotionFormatError(
                    f"skeleton: joint {self.names[j]!r} has unknown channels {bad}; expected {KNOWN_CHANNELS}"
                )
        self.end_sites = [(int(p), np.asarray(o, dtype=np.float64).reshape(3)) for p, o in self.end_sites]
        self._index = {name: j for j, name in enumerate(self.names)}

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def rotation_orders(self) -> list[str]:
        return [rotation_order_of(ch) for ch in self.channels]

    @property
    def has_position(self) -> np.ndarray:
        """(J,) bool: joint j has position channels (their values replace its offset)."""
        return np.array([any(c in POSITION_CHANNELS for c in ch) for ch in self.channels], dtype=bool)

    @property
    def n_channels(self) -> int:
        return sum(len(ch) for ch in self.channels)

    def index(self, name: str) -> int:
        """Index of joint ``name``; a ``MotionFormatError`` listing a few names if it is not there."""
        try:
            return self._index[name]
        except KeyError:
            raise MotionFormatError(
                f"skeleton has no joint {name!r}; joints include {self.names[:6]}"
            ) from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.nonzero(self.parents == j)[0]]

    def depth(self) -> np.ndarray:
        """(J,) number of ancestors of each joint."""
        d = np.zeros(self.n_joints, dtype=np.int64)
        for j in range(1, self.n_joints):
            d[j] = d[self.parents[j]] + 1
        return d

    def rest_positions(self) -> np.ndarray:
        """(J, 3) global joint positions in metres with every rotation zero (the BVH rest pose)."""
        pos = np.zeros((self.n_joints, 3))
        pos[0] = self.offsets[0]
        for j in range(1, self.n_joints):
            pos[j] = pos[self.parents[j]] + self.offsets[j]
        return pos

    def copy(self) -> Skeleton:
        return Skeleton(
            list(self.names),
            self.parents.copy(),
            self.offsets.copy(),
            list(self.channels),
            [(p, o.copy()) for p, o in self.end_sites],
            self.scale,
        )


def detect_units(
    offsets_file_units: np.ndarray,
    parents: np.ndarray,
    end_sites: list[tuple[int, np.ndarray]] = (),
    root_position: np.ndarray | None = None,
) -> str:
    """Guess a BVH file's length unit from the height of the figure it describes.

    BVH files do not state their unit. The height is measured on the rest pose (End Sites included)
    placed at the root's first-frame position, from the floor (or the lowest joint, if below it) to
    the top. A standing human is 1-2.5 tall in metres, 40-100 in inches (CMU-style files and the PyMO
    walk sample), 100-250 in centimetres (TWH/GENEA, ZEGGS) and above 800 in millimetres. When the
    root stands on the floor with nothing below it (TWH's ``body_world``, an upper-body-only rig at
    the origin) the figure may be half a human, so inches are not guessed: up to 3 is metres, from
    400 millimetres, otherwise centimetres, the most common BVH unit.
    """
    offsets = np.asarray(offsets_file_units, dtype=np.float64)
    pos = np.zeros_like(offsets)
    for j in range(len(parents)):
        pos[j] = offsets[j] + (pos[parents[j]] if parents[j] >= 0 else 0.0)
    if root_position is not None:
        pos += np.asarray(root_position, dtype=np.float64) - pos[0]
    tips = [pos[p] + np.asarray(o, dtype=np.float64) for p, o in end_sites]
    ys = np.concatenate([pos[:, 1], np.array([t[1] for t in tips])])
    bottom = min(float(ys.min()), 0.0)
    height = float(ys.max() - bottom) if len(ys) > 1 else 0.0
    below_root = float(pos[0, 1] - bottom)
    if height <= 0.0:
        return "cm"
    if below_root > 0.3 * height:  # a root high above the floor: a whole standing figure
        if 0.5 <= height <= 3.0:
            return "m"
        if 30.0 <= height < 100.0:
            return "in"
        if height >= 800.0:
            return "mm"
        return "cm"
    if height <= 3.0:
        return "m"
    if height >= 400.0:
        return "mm"
    return "cm"
