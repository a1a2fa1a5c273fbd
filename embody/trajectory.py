"""Robot joint trajectories: the file that passes from retargeting to validation and streaming.

A trajectory ``.npz`` holds ``names`` (n,) joint names, ``positions`` (T, n) float64 radians and ``fps``
(a scalar). Loading checks everything a servo-side consumer relies on, so a bad file is refused with
one line naming the file and the problem before any simulation or servo sees it.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from embody.errors import EmbodyError


class TrajectoryError(EmbodyError, ValueError):
    """A trajectory file or array that cannot be used (exit 2)."""


@dataclass(frozen=True)
class Trajectory:
    """Joint positions over time: ``positions[t, i]`` is joint ``names[i]`` at time ``t / fps`` (rad)."""

    names: tuple[str, ...]
    positions: np.ndarray
    fps: float

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, dtype=np.float64)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "fps", float(self.fps))

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    def column(self, name: str) -> np.ndarray:
        """Positions (T,) of one joint."""
        return self.positions[:, self.names.index(name)]

    def validate(self, source: str = "trajectory") -> Trajectory:
        """Raise ``TrajectoryError`` naming ``source`` for any structural problem; return self."""
        pos = self.positions
        if pos.ndim != 2:
            raise TrajectoryError(f"{source}: positions must be (frames, joints), got shape {pos.shape}")
        if pos.shape[0] == 0:
            raise TrajectoryError(f"{source}: trajectory has zero frames")
        if pos.shape[1] != len(self.names):
            raise TrajectoryError(
                f"{source}: {len(self.names)} joint names but positions have {pos.shape[1]} columns"
            )
        if len(set(self.names)) != len(self.names):
            dup = sorted({n for n in self.names if self.names.count(n) > 1})
            raise TrajectoryError(f"{source}: duplicate joint names {dup}")
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise TrajectoryError(f"{source}: fps must be a positive number, got {self.fps}")
        bad = ~np.isfinite(pos)
        if bad.any():
            frame, col = np.argwhere(bad)[0]
            raise TrajectoryError(
                f"{source}: non-finite value {pos[frame, col]} at frame {frame}, joint {self.names[col]!r}"
            )
        return self


def load_trajectory(path: str | Path) -> Trajectory:
    """Read and validate a trajectory ``.npz``; every problem is a ``TrajectoryError`` naming the file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ("names", "positions", "fps") if k not in data.files]
            if missing:
                raise TrajectoryError(f"{path}: not a trajectory file, missing {', '.join(missing)}")
            names, positions, fps = data["names"], data["positions"], data["fps"]
    except FileNotFoundError:
        raise TrajectoryError(f"{path}: no such file") from None
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        if isinstance(exc, TrajectoryError):
            raise
        raise TrajectoryError(f"{path}: not a readable .npz trajectory ({exc})") from None
    if np.ndim(fps) != 0:
        raise TrajectoryError(f"{path}: fps must be a scalar, got shape {np.shape(fps)}")
    if names.ndim != 1:
        raise TrajectoryError(f"{path}: names must be 1-D, got shape {names.shape}")
    if not np.issubdtype(positions.dtype, np.number):
        raise TrajectoryError(f"{path}: positions must be numeric, got dtype {positions.dtype}")
    return Trajectory(tuple(names.tolist()), positions, float(fps)).validate(str(path))


def save_trajectory(traj: Trajectory, path: str | Path) -> Path:
    """Write ``traj`` (validated first, so no bad file is ever produced) to ``path``."""
    path = Path(path)
    traj.validate(str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        np.savez(fh, names=np.array(traj.names), positions=traj.positions, fps=np.float64(traj.fps))
    return path
