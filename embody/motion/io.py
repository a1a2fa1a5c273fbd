"""Motion files: ``.bvh`` and the motion ``.npz`` (lossless, numpy-only, no pickle).

Motion ``.npz`` keys (format tag ``embody.motion/1``): ``format``, ``names`` (J,), ``parents`` (J,),
``offsets`` (J, 3) m, ``channels`` (J,) space-joined BVH channel names, ``scale`` (metres per BVH
unit), ``end_site_parents`` (E,), ``end_site_offsets`` (E, 3) m, ``fps``, ``root_translation`` (T, 3) m,
``rotations`` (T, J, 3) exp-maps, and when present ``translations`` (T, J, 3) m and ``euler_hint``
(T, J, 3) degrees (which Euler solution to write back).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from embody.motion.bvh import read_bvh, write_bvh
from embody.motion.errors import MotionFormatError
from embody.motion.motion import Motion
from embody.motion.skeleton import Skeleton

FORMAT = "embody.motion/1"
_REQUIRED = ("names", "parents", "offsets", "channels", "fps", "root_translation", "rotations")


def load_motion(path: str | Path) -> Motion:
    """A ``Motion`` from a ``.bvh`` or motion ``.npz``; anything else is a ``MotionFormatError``."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return read_bvh(path)
    if suffix == ".npz":
        return load_motion_npz(path)
    raise MotionFormatError(
        f"{path}: unsupported motion file type {path.suffix or '(none)'!r}; expected a .bvh or motion .npz"
    )


def save_motion(motion: Motion, path: str | Path) -> None:
    """Write ``motion`` as ``.bvh`` or motion ``.npz`` according to the suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        write_bvh(motion, path)
    elif suffix == ".npz":
        save_motion_npz(motion, path)
    else:
        raise MotionFormatError(
            f"{path}: cannot write motion as {path.suffix or '(none)'!r}; expected .bvh or .npz"
        )


def save_motion_npz(motion: Motion, path: str | Path) -> None:
    sk = motion.skeleton
    arrays = {
        "format": np.array(FORMAT),
        "names": np.array(sk.names, dtype=str),
        "parents": sk.parents.astype(np.int64),
        "offsets": sk.offsets,
        "channels": np.array([" ".join(c) for c in sk.channels], dtype=str),
        "scale": np.array(sk.scale),
        "end_site_parents": np.array([p for p, _ in sk.end_sites], dtype=np.int64),
        "end_site_offsets": np.array([o for _, o in sk.end_sites], dtype=np.float64).reshape(-1, 3),
        "fps": np.array(motion.fps),
        "root_translation": motion.root_translation,
        "rotations": motion.rotations,
    }
    if motion.translations is not None:
        arrays["translations"] = motion.translations
    if motion.euler_hint is not None:
        arrays["euler_hint"] = motion.euler_hint
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def load_motion_npz(path: str | Path) -> Motion:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            files = set(data.files)
            if {"names", "positions", "fps"} <= files and "rotations" not in files:
                raise MotionFormatError(
                    f"{path}: this is a robot trajectory .npz (names, positions, fps), not a motion .npz; "
                    f"expected keys {', '.join(_REQUIRED)}"
                )
            missing = [k for k in _REQUIRED if k not in files]
            if missing:
                raise MotionFormatError(
                    f"{path}: motion .npz lacks {', '.join(missing)}; expected {FORMAT} keys"
                )
            d = {k: data[k] for k in files}
    except MotionFormatError:
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        if isinstance(exc, FileNotFoundError | IsADirectoryError | PermissionError):
            raise
        raise MotionFormatError(
            f"{path}: not a readable .npz archive ({exc}); expected a motion .npz"
        ) from None
    try:
        end_parents = d.get("end_site_parents", np.zeros(0, np.int64))
        end_offsets = d.get("end_site_offsets", np.zeros((0, 3)))
        skeleton = Skeleton(
            [str(n) for n in d["names"]],
            d["parents"],
            d["offsets"],
            [tuple(str(c).split()) for c in d["channels"]],
            [(int(p), o) for p, o in zip(end_parents, end_offsets, strict=True)],
            float(d.get("scale", 0.01)),
        )
        motion = Motion(
            skeleton,
            float(d["fps"]),
            d["root_translation"],
            d["rotations"],
            d.get("translations"),
            d.get("euler_hint"),
        )
    except MotionFormatError as exc:
        raise MotionFormatError(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise MotionFormatError(f"{path}: malformed motion .npz ({exc}); expected {FORMAT} arrays") from None
    if motion.n_frames == 0:
        raise MotionFormatError(f"{path}: motion has zero frames; expected at least one")
    for key in ("root_translation", "rotations", "translations"):
        arr = getattr(motion, key)
        if arr is not None and not np.isfinite(arr).all():
            frame = int(np.argwhere(~np.isfinite(arr))[0][0])
            raise MotionFormatError(f"{path}: frame {frame}: non-finite {key}; expected finite numbers")
    return motion
