"""Is the demo model's motion tied to its speech? Beat consistency with its own vs mismatched speech.

Why this test of the demo model: a model that ignores its input could still produce plausible-looking
motion. Beat consistency (``embody.data.metrics``: kinematic beats of the forearms and wrists against
speech onsets) of motion generated from clip i is computed against clip i's own speech and against
every other clip's speech (both cropped to the shorter of the two, so the mismatched speech is an
utterance of the same length). If the motion follows the speech, own > mismatched.

Run: ``python -m embody.demo.eval [--clips N]`` (held-out takes of a freshly synthesised corpus with a
seed the training corpus never used, or ``--corpus DIR`` for an existing one's val split).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ARM_JOINTS = ("b_l_forearm", "b_r_forearm", "b_l_wrist", "b_r_wrist")
HELD_OUT_SEED = 777  # never the training corpus's seed (embody.demo.training.SEED)


@dataclass
class Clip:
    name: str
    wav: Path
    tsv: Path
    interlocutor_wav: Path | None = None
    interlocutor_tsv: Path | None = None


def held_out_clips(root: Path, n: int, seed: int = HELD_OUT_SEED) -> list[Clip]:
    """Synthesise ``n`` takes (espeak-ng) under ``root`` and return their main-agent clips."""
    from embody.data.synthetic import make_corpus

    make_corpus(root, {"val": n}, seed=seed, turns=2)
    return corpus_clips(root, "val")


def corpus_clips(root: Path, split: str = "val") -> list[Clip]:
    clips = []
    for wav in sorted((root / split / "main-agent" / "wav").glob("*.wav")):
        stem = wav.stem.removesuffix("_main-agent")
        iw = root / split / "interloctr" / "wav" / f"{stem}_interloctr.wav"
        it = root / split / "interloctr" / "tsv" / f"{stem}_interloctr.tsv"
        clips.append(Clip(stem, wav, wav.parent.parent / "tsv" / f"{wav.stem}.tsv",
                          iw if iw.is_file() else None, it if it.is_file() else None))  # fmt: skip
    return clips


def arm_beats(motion) -> np.ndarray:
    """Kinematic beats (s) of the forearms and wrists, as ``embody evaluate`` computes them."""
    from embody.data.metrics import motion_beats
    from embody.motion import forward_kinematics

    pos, _ = forward_kinematics(motion)
    idx = [motion.skeleton.index(j) for j in ARM_JOINTS]
    return motion_beats(pos[:, idx], motion.fps)


def speech_onsets(wav: Path, seconds: float) -> np.ndarray:
    import soundfile as sf

    from embody.data.metrics import audio_onsets

    x, sr = sf.read(str(wav), dtype="float64", always_2d=False)
    return audio_onsets(x[: int(round(seconds * sr))], sr)


def tie_to_speech(generator, clips: list[Clip], seed: int = 0) -> dict:
    """Own-speech and mismatched-speech beat consistency of motion generated for each clip."""
    motions = [generator.generate_motion(c.wav, c.tsv, c.interlocutor_wav, c.interlocutor_tsv, seed=seed)
               for c in clips]  # fmt: skip
    return tie_of(motions, clips)


def reference_tie(clips: list[Clip]) -> dict:
    """The same figures for the corpus's own motion of each clip (the procedural generator's truth)."""
    from embody.motion import read_bvh

    bvhs = [c.wav.parent.parent / "bvh" / f"{c.wav.stem}.bvh" for c in clips]
    return tie_of([read_bvh(b) for b in bvhs], clips)


def tie_of(motions: list, clips: list[Clip]) -> dict:
    from embody.data.metrics import beat_consistency

    beats = [arm_beats(m) for m in motions]
    lengths = [m.n_frames / m.fps for m in motions]
    own, mismatched, per_clip = [], [], []
    for i, c in enumerate(clips):
        row = {"clip": c.name, "seconds": round(lengths[i], 2), "motion_beats": int(len(beats[i]))}
        b = beat_consistency(beats[i], speech_onsets(c.wav, lengths[i]))
        others = []
        for j, d in enumerate(clips):
            if j == i:
                continue
            t = min(lengths[i], lengths[j])
            bi = beats[i][beats[i] < t]
            others.append(beat_consistency(bi, speech_onsets(d.wav, t)))
        others = [v for v in others if not math.isnan(v)]
        row["own"] = round(b, 4)
        row["mismatched"] = round(float(np.mean(others)), 4) if others else math.nan
        if not math.isnan(b) and others:
            own.append(b)
            mismatched.append(float(np.mean(others)))
        per_clip.append(row)
    return {
        "clips": len(own),
        "own": round(float(np.mean(own)), 4) if own else math.nan,
        "mismatched": round(float(np.mean(mismatched)), 4) if mismatched else math.nan,
        "own_higher_in": int(sum(o > m for o, m in zip(own, mismatched, strict=True))),
        "motion_beats_per_s": round(sum(len(b) for b in beats) / max(sum(lengths), 1e-9), 3),
        "per_clip": per_clip,
    }


def main(argv: list[str] | None = None) -> int:
    import torch

    from embody.demo.assets import resolve_checkpoint
    from embody.gesture.generate import GestureGenerator

    p = argparse.ArgumentParser(prog="python -m embody.demo.eval", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", default="demo")
    p.add_argument("--clips", type=int, default=8, help="held-out takes to synthesise")
    p.add_argument("--corpus", type=Path, help="use this corpus's val split instead")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    gen = GestureGenerator(resolve_checkpoint(args.checkpoint), "cpu")
    with tempfile.TemporaryDirectory() as tmp:
        clips = corpus_clips(args.corpus) if args.corpus else held_out_clips(Path(tmp), args.clips)
        result = {"demo_model": tie_to_speech(gen, clips, args.seed), "corpus_motion": reference_tie(clips)}
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
