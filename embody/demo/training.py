"""Rebuild the bundled demo checkpoint, reproducibly: tiny speech encoders -> synthetic corpus ->
``embody prepare`` -> ``embody train csmp`` -> ``embody train gesture`` (configs/model/demo.yaml).

Why the speech encoders are built here and not downloaded: embody must run from a fresh clone with
no network, so no pretrained weights (data2vec included) may be needed. The demo model therefore
carries its own data2vec-*shaped* encoders, random-initialised with a fixed seed and saved with
``save_pretrained`` next to the checkpoint: a small Data2VecAudio (raw 16 kHz waveform -> 50 Hz
vectors, the real model's conv front end and strides) and a small Data2VecText over a word-level
tokenizer of the synthetic corpus's vocabulary. Random features still carry timing (the conv front
end responds to loudness and spectrum) and word identity (each word has its own embedding), which is
what the synthetic gestures depend on. They do not understand speech: the demo shows the machinery,
not human-likeness.

Run: ``scripts/train_demo_model.sh`` (or ``python -m embody.demo.training --work DIR``). The feature
models' paths are written into the cache (and so into the checkpoint) relative to the repository
root, e.g. ``embody/assets/demo_model/audio_encoder``, which ``embody.gesture.features`` resolves
against the installed package, so a fresh clone finds them from any working directory.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

from embody.demo.assets import DEMO_AUDIO_MODEL, DEMO_CHECKPOINT, DEMO_MODEL_DIR, DEMO_TEXT_MODEL

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "model" / "demo.yaml"
FEATURE_DIM = 64  # must equal features.dim in configs/model/demo.yaml
SEED = 20231
CORPUS = {"trn": 48, "val": 8}  # takes per split (each ~20-30 s of dialogue)
SPECIALS = ["<pad>", "<s>", "</s>", "<unk>"]


def _rel(path: Path) -> str:
    """The path as stored in the cache/checkpoint: relative to the folder holding the package."""
    return str(path.relative_to(REPO))


def corpus_vocabulary() -> list[str]:
    """Every lower-cased word and punctuation mark of the synthetic sentences and the demo speech."""
    from embody.data.synthetic_text import SENTENCES

    text = " ".join(SENTENCES) + " " + (REPO / "embody" / "assets" / "demo" / "speech.txt").read_text()
    return sorted(set(re.findall(r"\w+|[^\w\s]", text.lower())))


def build_feature_models(out: Path = DEMO_MODEL_DIR, seed: int = SEED, dim: int = FEATURE_DIM) -> None:
    """Write the random-initialised audio and text encoders (and the tokenizer) with save_pretrained."""
    import torch
    import transformers
    from tokenizers import Tokenizer, normalizers, pre_tokenizers, processors
    from tokenizers.models import WordLevel

    torch.manual_seed(seed)
    audio_cfg = transformers.Data2VecAudioConfig(
        hidden_size=dim,
        num_hidden_layers=2,
        num_attention_heads=4,
        intermediate_size=2 * dim,
        conv_dim=(32,) * 7,  # the real model's kernels and strides (320-sample hop), narrow channels
        num_conv_pos_embeddings=5,
        num_conv_pos_embedding_groups=4,
        conv_pos_kernel_size=19,
        vocab_size=4,
    )
    audio = transformers.Data2VecAudioModel(audio_cfg).eval()
    audio.save_pretrained(out / "audio_encoder")
    transformers.Wav2Vec2FeatureExtractor(
        feature_size=1, sampling_rate=16000, padding_value=0.0, do_normalize=True, return_attention_mask=True
    ).save_pretrained(out / "audio_encoder")

    vocab = {t: i for i, t in enumerate(SPECIALS + corpus_vocabulary())}
    tok = Tokenizer(WordLevel(vocab, unk_token="<unk>"))
    tok.normalizer = normalizers.Lowercase()
    tok.pre_tokenizer = pre_tokenizers.Sequence([pre_tokenizers.Whitespace()])
    tok.post_processor = processors.TemplateProcessing(
        single="<s> $A </s>", special_tokens=[("<s>", 1), ("</s>", 2)]
    )
    fast = transformers.PreTrainedTokenizerFast(
        tokenizer_object=tok, bos_token="<s>", eos_token="</s>", cls_token="<s>", sep_token="</s>",
        pad_token="<pad>", unk_token="<unk>",
    )  # fmt: skip
    fast.save_pretrained(out / "text_encoder")
    torch.manual_seed(seed + 1)
    text_cfg = transformers.Data2VecTextConfig(
        vocab_size=len(vocab),
        hidden_size=dim,
        num_hidden_layers=2,
        num_attention_heads=4,
        intermediate_size=2 * dim,
        max_position_embeddings=130,
        pad_token_id=0,
        bos_token_id=1,
        eos_token_id=2,
    )
    text = transformers.Data2VecTextModel(text_cfg).eval()
    text.save_pretrained(out / "text_encoder")


def _embody(*args: str) -> None:
    cmd = [sys.executable, "-m", "embody", *args]
    print("+ embody " + " ".join(args), flush=True)
    subprocess.run(cmd, check=True, cwd=REPO)


def rebuild(work: Path, csmp_steps: int | None = None, gesture_steps: int | None = None) -> Path:
    """The whole chain into ``work`` (kept for inspection); the checkpoint is copied into the package."""
    from embody.data.synthetic import make_corpus

    t0 = time.monotonic()
    work.mkdir(parents=True, exist_ok=True)
    print(f"feature models -> {DEMO_MODEL_DIR}", flush=True)
    build_feature_models()
    corpus = work / "corpus"
    if not (corpus / "val" / "metadata.csv").is_file():
        print(f"synthetic corpus {CORPUS} -> {corpus}", flush=True)
        make_corpus(corpus, CORPUS, seed=SEED)
    cache = work / "cache"
    # The cleaning pass flags the procedural gestures' fastest beats as "popping joints"; they are what
    # the corpus is meant to hold, so the exclusion list is emptied (to its comments) before the cache.
    _embody("prepare", "genea2023", str(corpus), str(cache), "--quiet", "--workers", "2", "--no-features")
    exclude = cache / "exclude.txt"
    exclude.write_text("".join(l + "\n" for l in exclude.read_text().splitlines() if l.startswith("#")))
    _embody(
        "prepare", "genea2023", str(corpus), str(cache), "--quiet", "--workers", "2",
        "--audio-model", _rel(DEMO_AUDIO_MODEL), "--text-model", _rel(DEMO_TEXT_MODEL),
    )  # fmt: skip
    runs = work / "runs"
    steps = ["--max-steps", str(csmp_steps)] if csmp_steps else []
    _embody("train", "csmp", "--config", _rel(CONFIG), "--data", str(cache), "--out", str(runs),
            "--device", "cpu", "--no-progress", *steps)  # fmt: skip
    steps = ["--max-steps", str(gesture_steps)] if gesture_steps else []
    _embody("train", "gesture", "--config", _rel(CONFIG), "--data", str(cache), "--out", str(runs),
            "--device", "cpu", "--no-progress", *steps)  # fmt: skip
    # the checkpoint with the lowest validation loss (early stopping: on 48 takes the denoiser starts to
    # overfit after ~3000 steps; measured val loss 0.063 at 3000, 0.072 at 8000)
    best = runs / "gesture-best.pt"
    slim(best if best.is_file() else runs / "gesture.pt", DEMO_CHECKPOINT, cache)
    print(f"wrote {DEMO_CHECKPOINT} ({DEMO_CHECKPOINT.stat().st_size / 1e6:.2f} MB) "
          f"in {time.monotonic() - t0:.0f} s", flush=True)  # fmt: skip
    return DEMO_CHECKPOINT


def slim(src: Path, dst: Path, cache: Path | None = None) -> Path:
    """The inference part of a training checkpoint (no optimiser state); with ``cache``, the motion
    feature dimensions that are constant over its training takes are pinned to their value.

    Why the pinning: the synthetic corpus keeps many joints still (legs, some rotation components), and
    the normaliser gives a constant dimension std 1, so whatever a briefly trained denoiser leaves in it
    decodes to radians (or metres of root travel) of spurious motion. Training never sees the std of
    such a dimension (its standardised value is 0 whatever the std), so setting it to ~0 changes nothing
    the model learned and decodes those dimensions to exactly their constant."""
    import numpy as np
    import torch

    from embody.gesture.checkpoint import for_inference, load_checkpoint, save_checkpoint

    ckpt = for_inference(load_checkpoint(src, "gesture"))
    ckpt.pop("format", None)
    if cache is not None:
        motions = [np.load(f)["motion"] for f in sorted((cache / "trn").glob("*.npz"))]
        const = ~(np.concatenate(motions).astype(np.float64).std(axis=0) > 1e-8)  # as Normaliser.fit
        std = np.asarray(ckpt["normalisers"]["motion"]["std"], dtype=np.float32)
        std[const] = 1e-8
        ckpt["normalisers"]["motion"]["std"] = std.tolist()
        print(f"pinned {int(const.sum())} of {const.size} motion feature dims that never move", flush=True)
    save_checkpoint(ckpt, dst)
    torch.load(dst, map_location="cpu", weights_only=False)  # readable back
    return dst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m embody.demo.training", description=__doc__.split("\n")[0])
    p.add_argument("--work", type=Path, default=REPO / "build" / "demo_model", help="corpus, cache, runs")
    p.add_argument("--fresh", action="store_true", help="delete WORK first (regenerate the corpus)")
    p.add_argument("--csmp-steps", type=int, help="override csmp.max_steps")
    p.add_argument("--gesture-steps", type=int, help="override train.max_steps")
    args = p.parse_args(argv)
    # one thread: on a shared 2-core machine two OpenMP threads run 3-4x slower than one (measured)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if args.fresh and args.work.exists():
        shutil.rmtree(args.work)
    rebuild(args.work, args.csmp_steps, args.gesture_steps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
