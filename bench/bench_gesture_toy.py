"""Does the trained model follow its conditioning? A toy task, trained from scratch on this CPU.

Run from the repository root: ``.venv/bin/python -m bench.bench_gesture_toy`` (a few minutes).
Data: ``embody.gesture.toy`` — arm swings whose amplitude follows a "speaking" signal hidden in the
speech features (amplitude 1.0 while speaking, 0.2 while silent; the phase is random per take, so it
must be generated, not copied). The tiny config (``configs/model/tiny.yaml``) is trained (CSMP, then
the denoiser with conditioning dropout), and samples for "always speaking" and "always silent"
speech are compared with the training data, with guidance scale 0 (the conditional model) and 1.
Baseline in the same process: the same measurement on the untrained model.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from bench._report import machine, write_section  # noqa: E402
from embody.gesture.config import config_from_dict, load_config  # noqa: E402
from embody.gesture.features import SpeechFeatures  # noqa: E402
from embody.gesture.generate import GestureGenerator  # noqa: E402
from embody.gesture.toy import make_toy_cache, toy_features  # noqa: E402
from embody.gesture.train import read_loss_log, train_csmp, train_gesture  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
STEPS = 3000
ARM = 3 * 2 + 2  # r_arm z exp-map column of the toy feature vector


def arm_std(gen: GestureGenerator, speaking: bool, scale: float, seeds=(0, 1, 2)) -> float:
    rng = np.random.default_rng(5)
    t = 200
    s = np.full(t, 1.0 if speaking else 0.0, np.float32)
    main = SpeechFeatures(toy_features(t, 32, rng, s), toy_features(t, 32, rng, s))
    other = SpeechFeatures(toy_features(t, 32, rng, 1 - s), toy_features(t, 32, rng, 1 - s))
    return float(
        np.mean([gen.sample(main, other, seed=k, guidance_scale=scale).features[:, ARM].std() for k in seeds])
    )


def main() -> int:
    torch.set_num_threads(1)
    cfg = load_config(REPO / "configs" / "model" / "tiny.yaml").to_dict()
    cfg["train"].update(
        max_steps=STEPS, lr=1e-3, warmup_steps=50, decay_gamma=1.0, batch_size=16, save_every=STEPS
    )
    cfg["csmp"].update(max_steps=150, lr=1e-3)
    cfg = config_from_dict(cfg, "tiny (bench overrides)")
    with tempfile.TemporaryDirectory() as tmp:
        data = make_toy_cache(Path(tmp) / "data", n_takes=4, n_frames=300)
        out = Path(tmp) / "out"
        t0 = time.perf_counter()
        train_csmp(cfg, data, out, progress=False)
        train_gesture(cfg, data, out, max_steps=1, progress=False)
        untrained = GestureGenerator(out / "gesture.pt", device="cpu")
        base = {(sp, sc): arm_std(untrained, sp, sc) for sp in (True, False) for sc in (0.0,)}
        train_gesture(cfg, data, out, progress=False, resume=True)
        train_s = time.perf_counter() - t0
        log = read_loss_log(out / "gesture-loss.jsonl")
        gen = GestureGenerator(out / "gesture.pt", device="cpu")
        res = {(sp, sc): arm_std(gen, sp, sc) for sp in (True, False) for sc in (0.0, 1.0)}
    amp_speaking, amp_silent = 1.0 / np.sqrt(2), 0.2 / np.sqrt(2)  # std of a sine of that amplitude
    rows = [
        f"| {name} | {ref:.3f} | {res[(sp, 0.0)]:.3f} | {res[(sp, 1.0)]:.3f} | {base[(sp, 0.0)]:.2f} |"
        for name, sp, ref in (("speaking", True, amp_speaking), ("silent", False, amp_silent))
    ]
    body = f"""## Gesture model follows its conditioning (toy task, trained on this CPU)

Machine: {machine()}; torch {torch.__version__}, 1 thread.
Command: `.venv/bin/python -m bench.bench_gesture_toy`. Tiny config, {STEPS} denoiser steps (batch 16 x
40 frames) after 150 CSMP steps: {train_s:.0f} s of training;
loss {log[0]["loss"]:.3f} -> {log[-1]["loss"]:.3f}.

Standard deviation of the generated right-arm swing (radians; mean of 3 seeds, 200 frames, DDPM 20 steps):

| speech | training data | trained, scale 0 | trained, scale 1 | untrained |
|---|---|---|---|---|
{chr(10).join(rows)}

Target: the trained model moves ~5x more while speaking than while silent, as the data does; guidance
(scale 1) widens the gap. The untrained (zero-output) model does not follow the speech at all.
"""
    write_section("gesture-toy", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
