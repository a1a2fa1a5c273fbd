"""Checkpoints: one ``torch.save`` file that alone is enough to generate (or to resume training).

Format ``embody-gesture-checkpoint/1``, a dict:

    format        "embody-gesture-checkpoint/1"
    kind          "csmp" | "gesture"
    config        ModelConfig.to_dict() (motion_dim set to the data's)
    model         state_dict of the CSMP (kind csmp) or of the denoiser (kind gesture)
    normalisers   {"speech": N, "motion": N} for csmp; {"cond": N, "motion": N} for gesture,
                  each N = {"mean": list[float], "std": list[float]} fitted on the training set
    csmp          (gesture only) the CSMP checkpoint dict it was trained with, minus optimiser state,
                  so speech -> conditioning travels with the denoiser
    skeleton_bvh  BVH text of the training skeleton (frame 0 = reference pose for joints outside the
                  features), or None
    motion_features  {"joints": [...], "translation_joints": [...]} (embody.motion.features.FeatureSpec)
    features      {"audio_model", "text_model", "dim", "fps"}: how speech features were computed
    step          optimiser steps taken
    train_state   {"optimizer", "scheduler", "generator"} for resuming (dropped by ``for_inference``)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from embody.gesture.config import ModelConfig, config_from_dict
from embody.gesture.errors import CheckpointError

CHECKPOINT_FORMAT = "embody-gesture-checkpoint/1"


@dataclass
class Normaliser:
    """Per-dimension standardisation (sklearn StandardScaler's job); constant dims get std 1."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, arrays) -> Normaliser:
        """Mean/std over the rows of all arrays (an iterable), in float64, one array at a time: the
        whole training set is never concatenated (GENEA's trn speech would be tens of GB)."""
        n, total, shift, sq = 0, None, None, None
        for a in arrays:
            a = np.asarray(a)
            if shift is None:  # shifted sums keep the variance accurate for large means
                shift = a[0].astype(np.float64)
                total = np.zeros_like(shift)
                sq = np.zeros_like(shift)
            for i in range(0, len(a), 65536):
                d = a[i : i + 65536].astype(np.float64) - shift
                total += d.sum(axis=0)
                sq += (d * d).sum(axis=0)
            n += len(a)
        if not n:
            raise ValueError("Normaliser.fit: no rows")
        mean = total / n
        std = np.sqrt(np.maximum(sq / n - mean**2, 0.0))
        std[~(std > 1e-8 * (1 + np.abs(mean + shift)))] = 1.0
        return cls((mean + shift).astype(np.float32), std.astype(np.float32))

    def encode(self, x):
        if isinstance(x, torch.Tensor):
            return (x - torch.as_tensor(self.mean, device=x.device)) / torch.as_tensor(
                self.std, device=x.device
            )
        return ((x - self.mean) / self.std).astype(np.float32)

    def decode(self, x):
        if isinstance(x, torch.Tensor):
            return x * torch.as_tensor(self.std, device=x.device) + torch.as_tensor(
                self.mean, device=x.device
            )
        return (x * self.std + self.mean).astype(np.float32)

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Normaliser:
        return cls(np.asarray(d["mean"], dtype=np.float32), np.asarray(d["std"], dtype=np.float32))


def save_checkpoint(ckpt: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write atomically (temp file + rename), so an interrupted save never leaves a broken file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": CHECKPOINT_FORMAT, **ckpt}, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | os.PathLike, kind: str | None = None) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    try:
        # weights_only: a checkpoint is plain data (tensors, numbers, strings), so no pickled code runs
        # when a checkpoint from elsewhere is loaded (embody serve loads what it is given)
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a truncated or foreign file
        # torch's own message advises weights_only=False, which would run the file's code: say instead
        # what the file is
        raise CheckpointError(f"{path}: not a readable checkpoint: {describe_file(path, exc)}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{path}: not an embody gesture checkpoint (expected format {CHECKPOINT_FORMAT})"
        )
    if kind is not None and ckpt.get("kind") != kind:
        raise CheckpointError(f"{path}: a {ckpt.get('kind')!r} checkpoint, expected a {kind!r} one")
    for key in ("config", "model", "normalisers"):
        if key not in ckpt:
            raise CheckpointError(f"{path}: checkpoint lacks '{key}'")
    return ckpt


_SIGNATURES = (
    (b"RIFF", "a RIFF file (WAV audio?), not a checkpoint"),
    (b"fLaC", "FLAC audio, not a checkpoint"),
    (b"OggS", "Ogg audio, not a checkpoint"),
    (b"ID3", "MP3 audio, not a checkpoint"),
    (b"\x89PNG", "a PNG image, not a checkpoint"),
    (b"%PDF", "a PDF document, not a checkpoint"),
)


def describe_file(path: Path, exc: Exception | None = None) -> str:
    """What a file that torch could not load as a checkpoint is, in words (from its first bytes)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError as err:
        return f"cannot be read ({err.strerror or err})"
    if not head:
        return "the file is empty"
    for magic, what in _SIGNATURES:
        if head.startswith(magic):
            return what
    if head.startswith(b"PK\x03\x04"):
        reason = str(exc or "")
        if "Unsupported global" in reason or "GLOBAL" in reason:
            name = reason.split("GLOBAL", 1)[-1].split()[0] if "GLOBAL" in reason else "a Python object"
            return (
                f"a torch file that holds pickled Python objects ({name}), which could run code when "
                "loaded; an embody checkpoint holds only tensors and plain data (embody train writes one)"
            )
        return "a zip archive that is not a complete torch checkpoint (truncated, or another kind of zip)"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        text = None
    if text is not None and "\x00" not in text:
        first = text.lstrip()
        if first.startswith("HIERARCHY"):
            return "a BVH motion file, not a checkpoint"
        if first.startswith(("{", "[")):
            return "a JSON text file, not a checkpoint"
        return "a text file, not a checkpoint"
    return "unrecognised binary data, not a torch checkpoint (truncated or corrupt?)"


def checkpoint_config(ckpt: dict[str, Any], source: str = "checkpoint") -> ModelConfig:
    return config_from_dict(ckpt["config"], source)


def for_inference(ckpt: dict[str, Any]) -> dict[str, Any]:
    """The checkpoint without its optimiser state (what a gesture checkpoint embeds of its CSMP)."""
    return {k: v for k, v in ckpt.items() if k != "train_state"}
