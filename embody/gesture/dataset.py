"""The training-data cache that ``embody prepare`` writes and ``embody train`` reads, and its windows.

Why a cache: data2vec features and motion features are expensive to compute and are the same for every
training run, so they are computed once per take and stored as plain numpy arrays.

Cache layout (format ``embody-gesture-cache/1``)::

    DIR/meta.json          {"format": "embody-gesture-cache/1", "fps": 30.0, "feature_dim": 768,
                            "motion_dim": D, "audio_model": "<hf id>", "text_model": "<hf id>",
                            "skeleton": "skeleton.bvh",            # BVH of the training skeleton
                            "motion_features": {"joints": [...], "translation_joints": [...]}}
                                               # = embody.motion.features.FeatureSpec
    DIR/skeleton.bvh       the training skeleton; its first frame is the reference pose that the
                           motion feature inverse uses for joints outside the feature vector
    DIR/trn/<take>.npz     one file per take (and DIR/val/, DIR/tst/ likewise; a cache without split
                           folders keeps its takes directly in DIR)

Each take ``.npz`` holds float32 arrays on the same 30 fps grid, all with the same T:

    speaker_audio        (T, 768)  data2vec audio of the main agent
    speaker_text         (T, 768)  data2vec text of the main agent (zero where silent)
    interlocutor_audio   (T, 768)  the same for the interlocutor
    interlocutor_text    (T, 768)
    motion               (T, D)    the main agent's motion feature vector (absent for test takes)
    interlocutor_motion  (T, D)    optional: the interlocutor's motion (CSMP trains on both agents)
    fps                  ()        30.0

``write_meta`` and ``write_take`` write exactly this; ``load_cache`` reads and checks it. Non-finite
values are set to 0 on load, as LDA's pipeline does.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from embody.gesture.config import DEFAULT_AUDIO_MODEL, DEFAULT_TEXT_MODEL
from embody.gesture.errors import GestureError

CACHE_FORMAT = "embody-gesture-cache/1"
STREAMS = ("speaker_audio", "speaker_text", "interlocutor_audio", "interlocutor_text")


class DataCacheError(GestureError):
    """A training cache that is missing, or whose arrays do not fit together."""


@dataclass
class CacheMeta:
    fps: float
    feature_dim: int
    motion_dim: int
    audio_model: str
    text_model: str
    skeleton_bvh: str | None  # the BVH text of the training skeleton, when the cache has one
    motion_features: dict[str, Any] = field(default_factory=dict)


@dataclass
class Take:
    """One take's arrays; ``motion`` is None for takes without mocap (test split)."""

    name: str
    speaker_audio: np.ndarray
    speaker_text: np.ndarray
    interlocutor_audio: np.ndarray
    interlocutor_text: np.ndarray
    motion: np.ndarray | None
    interlocutor_motion: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return int(self.speaker_audio.shape[0])


def write_meta(
    out_dir: str | os.PathLike,
    *,
    motion_dim: int,
    skeleton_bvh_text: str | None = None,
    motion_features: dict[str, Any] | None = None,
    audio_model: str = DEFAULT_AUDIO_MODEL,
    text_model: str = DEFAULT_TEXT_MODEL,
    fps: float = 30.0,
    feature_dim: int = 768,
) -> Path:
    """Write ``meta.json`` (and ``skeleton.bvh`` when given the skeleton's BVH text)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": CACHE_FORMAT,
        "fps": float(fps),
        "feature_dim": int(feature_dim),
        "motion_dim": int(motion_dim),
        "audio_model": audio_model,
        "text_model": text_model,
        "skeleton": None,
        "motion_features": motion_features or {},
    }
    if skeleton_bvh_text is not None:
        (out / "skeleton.bvh").write_text(skeleton_bvh_text)
        meta["skeleton"] = "skeleton.bvh"
    path = out / "meta.json"
    path.write_text(json.dumps(meta, indent=2) + "\n")
    return path


def write_take(
    out_dir: str | os.PathLike,
    name: str,
    *,
    speaker_audio: np.ndarray,
    speaker_text: np.ndarray,
    interlocutor_audio: np.ndarray,
    interlocutor_text: np.ndarray,
    motion: np.ndarray | None = None,
    interlocutor_motion: np.ndarray | None = None,
    fps: float = 30.0,
    split: str | None = "trn",
) -> Path:
    """Write one take as ``out_dir/<split>/<name>.npz`` (checked first, so a bad take never lands)."""
    arrays: dict[str, np.ndarray] = {
        "speaker_audio": speaker_audio,
        "speaker_text": speaker_text,
        "interlocutor_audio": interlocutor_audio,
        "interlocutor_text": interlocutor_text,
    }
    if motion is not None:
        arrays["motion"] = motion
    if interlocutor_motion is not None:
        arrays["interlocutor_motion"] = interlocutor_motion
    arrays = {k: np.asarray(v, dtype=np.float32) for k, v in arrays.items()}
    _check_take(Path(name), arrays)
    folder = Path(out_dir) / split if split else Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.npz"
    np.savez(path, fps=np.float32(fps), **arrays)
    return path


def _check_take(path: Path, arrays: dict[str, np.ndarray], feature_dim: int | None = None) -> None:
    missing = [k for k in STREAMS if k not in arrays]
    if missing:
        raise DataCacheError(f"{path}: missing arrays {missing}; a take needs {list(STREAMS)}")
    lengths = {}
    for k, v in arrays.items():
        if v.ndim != 2:
            raise DataCacheError(f"{path}: {k} has shape {v.shape}, expected (frames, dims)")
        lengths[k] = v.shape[0]
        if k in STREAMS and feature_dim is not None and v.shape[1] != feature_dim:
            raise DataCacheError(
                f"{path}: {k} has {v.shape[1]} dims, meta.json says feature_dim {feature_dim}"
            )
    if len(set(lengths.values())) != 1:
        raise DataCacheError(f"{path}: arrays have different frame counts {lengths}; all must be equal")
    if next(iter(lengths.values())) == 0:
        raise DataCacheError(f"{path}: take has 0 frames")


def read_meta(data_dir: str | os.PathLike) -> CacheMeta:
    root = Path(data_dir)
    path = root / "meta.json"
    if not root.is_dir():
        raise DataCacheError(f"{root}: data cache folder not found (make one with `embody prepare`)")
    if not path.is_file():
        raise DataCacheError(
            f"{path}: not found; a training cache needs meta.json (see embody.gesture.dataset)"
        )
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DataCacheError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg}") from None
    if meta.get("format") != CACHE_FORMAT:
        raise DataCacheError(f"{path}: format {meta.get('format')!r}, expected {CACHE_FORMAT!r}")
    for key in ("fps", "feature_dim", "motion_dim"):
        if not isinstance(meta.get(key), (int, float)):
            raise DataCacheError(f"{path}: '{key}' must be a number")
    skeleton = None
    if meta.get("skeleton"):
        sk = root / meta["skeleton"]
        if not sk.is_file():
            raise DataCacheError(f"{path}: skeleton file {sk} not found")
        skeleton = sk.read_text()
    return CacheMeta(
        fps=float(meta["fps"]),
        feature_dim=int(meta["feature_dim"]),
        motion_dim=int(meta["motion_dim"]),
        audio_model=str(meta.get("audio_model", "")),
        text_model=str(meta.get("text_model", "")),
        skeleton_bvh=skeleton,
        motion_features=dict(meta.get("motion_features") or {}),
    )


def take_files(data_dir: str | os.PathLike, split: str = "trn") -> list[Path]:
    root = Path(data_dir)
    folder = root / split
    files = sorted(folder.glob("*.npz")) if folder.is_dir() else []
    if not files and not any((root / s).is_dir() for s in ("trn", "val", "tst")):
        files = sorted(root.glob("*.npz"))
    return files


def load_take(path: Path, meta: CacheMeta, need_motion: bool = True, speech_dtype=np.float32) -> Take:
    """One take; speech streams in ``speech_dtype`` (float16 halves the memory of a large cache)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {
                k: np.asarray(z[k], dtype=speech_dtype if k in STREAMS else np.float32)
                for k in z.files
                if k != "fps"
            }
            fps = float(z["fps"]) if "fps" in z.files else meta.fps
    except (OSError, ValueError) as exc:
        raise DataCacheError(f"{path}: not a readable .npz take: {exc}") from None
    _check_take(path, arrays, meta.feature_dim)
    if abs(fps - meta.fps) > 1e-3:
        raise DataCacheError(f"{path}: fps {fps:g}, meta.json says {meta.fps:g}")
    for key in ("motion", "interlocutor_motion"):
        if key in arrays and arrays[key].shape[1] != meta.motion_dim:
            raise DataCacheError(
                f"{path}: {key} has {arrays[key].shape[1]} dims, meta.json says motion_dim {meta.motion_dim}"
            )
    if need_motion and "motion" not in arrays:
        raise DataCacheError(f"{path}: no 'motion' array; training needs the main agent's motion")
    for v in arrays.values():
        np.nan_to_num(v, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
    return Take(
        name=path.stem,
        speaker_audio=arrays["speaker_audio"],
        speaker_text=arrays["speaker_text"],
        interlocutor_audio=arrays["interlocutor_audio"],
        interlocutor_text=arrays["interlocutor_text"],
        motion=arrays.get("motion"),
        interlocutor_motion=arrays.get("interlocutor_motion"),
    )


def load_cache(
    data_dir: str | os.PathLike, split: str = "trn", need_motion: bool = True, speech_dtype=np.float32
) -> tuple[CacheMeta, list[Take]]:
    """Read ``meta.json`` and every take of ``split``; at least one take is required.

    A ``<name>_mirrored`` take whose speech equals ``<name>``'s (what ``embody prepare`` writes) shares
    that take's speech arrays instead of holding a second copy.
    """
    meta, files = _files(data_dir, split)
    takes: list[Take] = []
    by_name: dict[str, Take] = {}
    for f in files:
        tk = load_take(f, meta, need_motion, speech_dtype)
        twin = by_name.get(tk.name.removesuffix("_mirrored")) if tk.name.endswith("_mirrored") else None
        if twin is not None and all(np.array_equal(getattr(tk, k), getattr(twin, k)) for k in STREAMS):
            for k in STREAMS:
                setattr(tk, k, getattr(twin, k))
        by_name[tk.name] = tk
        takes.append(tk)
    return meta, takes


def iter_cache(data_dir: str | os.PathLike, split: str = "trn", need_motion: bool = True):
    """(meta, iterator over the takes) reading one take at a time: for passes that keep only a
    summary of each take (gesture training keeps motion + conditioning, not the speech)."""
    meta, files = _files(data_dir, split)
    return meta, (load_take(f, meta, need_motion) for f in files)


def _files(data_dir: str | os.PathLike, split: str) -> tuple[CacheMeta, list[Path]]:
    meta = read_meta(data_dir)
    files = take_files(data_dir, split)
    if not files:
        raise DataCacheError(f"{Path(data_dir)}: no takes (*.npz) in split '{split}'")
    return meta, files


# ------------------------------------------------------------------------------------------- windows
def sliding_windows(n_frames: int, window: int, hop: int) -> list[int]:
    """Start frames of windows of ``window`` frames every ``hop`` frames covering all of a take.

    The last window ends at the take's last frame (start ``n_frames - window``), as the paper's windows
    do, so no window but that of a take shorter than ``window`` holds padding (GestCLIP's chunking
    zero-pads the last window instead). Only a take shorter than a window is zero-padded by ``crop``.
    """
    if n_frames <= window:
        return [0]
    starts = list(range(0, n_frames - window + 1, hop))
    if starts[-1] + window < n_frames:
        starts.append(n_frames - window)
    return starts


def crop(x: np.ndarray, start: int, length: int) -> np.ndarray:
    """``x[start:start+length]`` zero-padded at the end to exactly ``length`` rows."""
    piece = x[start : start + length]
    if piece.shape[0] < length:
        piece = np.concatenate([piece, np.zeros((length - piece.shape[0],) + x.shape[1:], x.dtype)], axis=0)
    return piece
