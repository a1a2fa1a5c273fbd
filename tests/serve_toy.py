"""A tiny gesture checkpoint on embody's TWH-layout skeleton (so its motion retargets to OP3), for the
serve/perform tests: synthetic-corpus gestures (``motion_for_words``) as motion, toy speech features,
tiny random data2vec models, a few training steps of ``configs/model/tiny.yaml``."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TINY = str(REPO / "configs" / "model" / "tiny.yaml")


def _toy():
    """The gesture tests' toy helpers (moving from tests/gesture_toy.py to embody.gesture.toy)."""
    try:
        from embody.gesture import toy
    except ImportError:
        import gesture_toy as toy  # type: ignore[no-redef]
    return toy


def skeleton_bvh_text(motion) -> str:
    from embody.motion import write_bvh

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "s.bvh"
        write_bvh(motion.slice(0, 1), p)
        return p.read_text()


def make_twh_cache(root: Path, n_takes: int = 3, n_frames: int = 240, feature_dim: int = 32) -> Path:
    toy_features = _toy().toy_features
    from embody.data import synthetic_gestures as sg
    from embody.data.synthetic import motion_for_words
    from embody.gesture import dataset
    from embody.motion import FeatureSpec, motion_to_features

    spec = FeatureSpec.twh_body()
    rng = np.random.default_rng(0)
    sr = 16000
    for k in range(n_takes):
        words = [sg.Word(s, s + 0.5, w) for s, w in zip(np.arange(0.3, n_frames / 30 - 1, 1.1),
                                                         ["hello", "robots", "wonderful", "gestures",
                                                          "everywhere", "moving", "speaking"], strict=False)]
        audio = (0.1 * rng.standard_normal(int(n_frames / 30 * sr))).astype(np.float32)
        motion = motion_for_words(words, audio, sr, n_frames / 30, seed=k)
        if k == 0:
            dataset.write_meta(root, motion_dim=spec.dim, feature_dim=feature_dim,
                               skeleton_bvh_text=skeleton_bvh_text(motion),
                               motion_features={"joints": list(spec.joints),
                                                "translation_joints": list(spec.translation_joints)})
        speaking = np.zeros(n_frames, dtype=np.float32)
        for w in words:
            speaking[int(w.start * 30) : int(w.end * 30)] = 1.0
        feats = motion_to_features(motion, spec).astype(np.float32)
        dataset.write_take(
            root, f"take{k}",
            speaker_audio=toy_features(n_frames, feature_dim, rng, speaking),
            speaker_text=toy_features(n_frames, feature_dim, rng, speaking),
            interlocutor_audio=toy_features(n_frames, feature_dim, rng, 1 - speaking),
            interlocutor_text=toy_features(n_frames, feature_dim, rng, 1 - speaking),
            motion=feats, interlocutor_motion=feats[::-1].copy(),
        )  # fmt: skip
    return root


def tiny_twh_checkpoint(root: Path, models: tuple[Path, Path] | None = None) -> dict:
    """Train the tiny model for a few steps; returns paths of the checkpoint and data2vec folders.
    ``models``: (audio, text) tiny data2vec folders already made; made under ``root`` when absent."""
    import torch

    from embody.cli import main

    torch.set_num_threads(1)
    audio_model, text_model = models or _toy().make_tiny_data2vec(root / "hf")
    data = make_twh_cache(root / "data")
    out = root / "runs"
    for kind, steps in (("csmp", "3"), ("gesture", "5")):
        code = main(["train", kind, "--config", TINY, "--data", str(data), "--out", str(out),
                     "--max-steps", steps, "--no-progress", "--device", "cpu"])  # fmt: skip
        assert code == 0
    return {"checkpoint": out / "gesture.pt", "audio_model": audio_model, "text_model": text_model}


def speech_clip(root: Path, seconds: float = 3.0) -> tuple[Path, Path]:
    """A generated clip (noise bursts on words) and its word timings."""
    import soundfile as sf

    sr = 16000
    rng = np.random.default_rng(1)
    x = 0.02 * rng.standard_normal(int(seconds * sr))
    words = [(0.2, 0.6, "hello"), (0.8, 1.4, "robots"), (1.7, 2.4, "gestures")]
    for a, b, _ in words:
        if b < seconds:
            n = int(b * sr) - int(a * sr)
            x[int(a * sr) : int(a * sr) + n] += 0.3 * np.sin(2 * np.pi * 180 * np.arange(n) / sr)
    wav, tsv = root / "speech.wav", root / "speech.tsv"
    sf.write(str(wav), x.astype(np.float32), sr)
    tsv.write_text("".join(f"{a}\t{b}\t{w}\n" for a, b, w in words if b < seconds))
    return wav, tsv


def calm_checkpoint(src: Path, dst: Path, std: float = 0.0003) -> Path:
    """``src`` with its motion de-standardisation narrowed to ``std``: a few-step model's output is far
    from the data (tens of standard deviations), and that times the data's spread swings arms through
    the head; narrowed, the output stays within a few degrees of the data's mean pose, so it passes
    validation (a robot that speaks with small movements)."""
    import torch

    ckpt = torch.load(src, map_location="cpu", weights_only=False)
    norm = ckpt["normalisers"]["motion"]
    norm["std"] = [std] * len(norm["std"])
    torch.save(ckpt, dst)
    return dst


def strict_robot(tmp: Path) -> Path:
    """op3.yaml with a tracking threshold no trajectory meets: validation always fails."""
    import re

    text = (REPO / "configs" / "robots" / "op3.yaml").read_text()
    robots = REPO / "configs" / "robots"
    text = re.sub(r"(?m)^mjcf:\s*(\S+)", lambda m: f"mjcf: {(robots / m.group(1)).resolve()}", text)
    text = re.sub(r"(?m)^(\s*tracking_max_deg:)\s*[0-9.]+", r"\1 0.0001", text)
    p = tmp / "op3_strict.yaml"
    p.write_text(text)
    return p


def cached_checkpoint(tmp_path_factory) -> dict:
    """One tiny checkpoint per test session (the serve and perform modules share it; under scripts/test.sh
    also its two passes and their workers: ``_shared_artifacts.built_once``)."""
    import json

    from _shared_artifacts import built_once, tiny_data2vec

    def build(root: Path) -> None:
        info = tiny_twh_checkpoint(root, tiny_data2vec(tmp_path_factory))
        info["calm"] = calm_checkpoint(info["checkpoint"], root / "calm.pt")
        (root / "paths.json").write_text(json.dumps({k: str(v) for k, v in info.items()}))

    root = built_once(tmp_path_factory, "serve_toy", build)
    return {k: Path(v) for k, v in json.loads((root / "paths.json").read_text()).items()}
