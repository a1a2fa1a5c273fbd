"""Toy data for tests and benchmarks: a 5-joint skeleton, a cache whose motion follows the speech, and
tiny random data2vec models (no downloads).

Why: the real data (GENEA 2023) and the pretrained data2vec weights cannot be fetched here, and the
model must still be shown to train, to follow its conditioning and to run end to end. In the toy
cache the arms swing with an amplitude that follows a "speaking" signal hidden in the speech
features, so a model that uses its conditioning moves more while its speaker speaks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

TOY_BVH = """HIERARCHY
ROOT hips
{
  OFFSET 0.0 90.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT spine
  {
    OFFSET 0.0 20.0 0.0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT head
    {
      OFFSET 0.0 30.0 0.0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0.0 10.0 0.0
      }
    }
    JOINT r_arm
    {
      OFFSET -15.0 25.0 0.0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET -25.0 0.0 0.0
      }
    }
    JOINT l_arm
    {
      OFFSET 15.0 25.0 0.0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 25.0 0.0 0.0
      }
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.0333333
0.0 90.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0
"""
TOY_JOINTS = ["hips", "spine", "r_arm", "l_arm"]  # head stays at the reference pose


def toy_features(n_frames: int, dim: int, rng: np.random.Generator, speaking: np.ndarray) -> np.ndarray:
    """Speech-like features: a smooth random pattern, loud where ``speaking``."""
    base = np.cumsum(rng.standard_normal((n_frames, dim)), axis=0) * 0.05
    return (base + speaking[:, None] * 2.0).astype(np.float32)


def toy_motion(speaking: np.ndarray, phase: float) -> np.ndarray:
    """Arm swings whose amplitude follows the speech; root still. Layout = FeatureSpec(TOY_JOINTS)."""
    t = np.arange(len(speaking)) / 30.0
    amp = 0.2 + 0.8 * np.convolve(speaking, np.ones(9) / 9, mode="same")
    f = np.zeros((len(speaking), 3 * len(TOY_JOINTS) + 4), dtype=np.float32)
    f[:, 3 * 2 + 2] = amp * np.sin(2 * np.pi * 1.5 * t + phase)  # r_arm about z
    f[:, 3 * 3 + 2] = -amp * np.sin(2 * np.pi * 1.5 * t + phase + 0.5)  # l_arm about z
    f[:, 3 * 1 + 0] = 0.1 * amp  # spine lean
    f[:, -4] = 0.9  # root height (m)
    return f


def make_toy_cache(
    root: Path,
    n_takes: int = 3,
    n_frames: int = 240,
    feature_dim: int = 32,
    seed: int = 0,
    val_takes: int = 0,
) -> Path:
    """A training cache of ``n_takes`` trn takes (and ``val_takes`` val takes) in ``root``."""
    from embody.gesture import dataset

    rng = np.random.default_rng(seed)
    dim = 3 * len(TOY_JOINTS) + 4
    dataset.write_meta(
        root, motion_dim=dim, feature_dim=feature_dim, skeleton_bvh_text=TOY_BVH,
        motion_features={"joints": TOY_JOINTS, "translation_joints": []},
    )  # fmt: skip
    for k in range(n_takes + val_takes):
        speaking = (np.sin(np.arange(n_frames) / 20.0 + k) > 0).astype(np.float32)
        other = 1.0 - speaking
        dataset.write_take(
            root, f"take{k}",
            speaker_audio=toy_features(n_frames, feature_dim, rng, speaking),
            speaker_text=toy_features(n_frames, feature_dim, rng, speaking),
            interlocutor_audio=toy_features(n_frames, feature_dim, rng, other),
            interlocutor_text=toy_features(n_frames, feature_dim, rng, other),
            motion=toy_motion(speaking, k),
            interlocutor_motion=toy_motion(other, k + 1),
            split="trn" if k < n_takes else "val",
        )  # fmt: skip
    return root


CORPUS = ["hello there how are you doing today", "gestures are nice and robots speak while they move"]


def make_tiny_data2vec(root: Path) -> tuple[Path, Path]:
    """Tiny random data2vec audio/text models (32-d) and a small BPE tokenizer, as local model folders."""
    import tokenizers
    import torch
    import transformers
    from tokenizers import models, pre_tokenizers, trainers

    torch.manual_seed(0)
    acfg = transformers.Data2VecAudioConfig(
        hidden_size=32, num_hidden_layers=2, num_attention_heads=2, intermediate_size=64,
        conv_dim=(16,) * 7, num_conv_pos_embedding_groups=4,
    )  # fmt: skip
    transformers.Data2VecAudioModel(acfg).save_pretrained(root / "audio")
    tok = tokenizers.Tokenizer(models.BPE(unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    specials = ["<s>", "<pad>", "</s>", "<unk>"]
    tok.train_from_iterator(CORPUS * 5, trainers.BpeTrainer(vocab_size=80, special_tokens=specials))
    fast = transformers.PreTrainedTokenizerFast(
        tokenizer_object=tok, bos_token="<s>", eos_token="</s>", cls_token="<s>", sep_token="</s>",
        pad_token="<pad>", unk_token="<unk>",
    )  # fmt: skip
    fast.save_pretrained(root / "text")
    tcfg = transformers.Data2VecTextConfig(
        vocab_size=fast.vocab_size, hidden_size=32, num_hidden_layers=2, num_attention_heads=2,
        intermediate_size=64, max_position_embeddings=40,
    )  # fmt: skip
    transformers.Data2VecTextModel(tcfg).save_pretrained(root / "text")
    return root / "audio", root / "text"
