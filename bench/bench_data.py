"""Benchmark of the data pipeline and the evaluation maths.

- audio cleaning (DC over non-zero samples + cross-talk muting) of 60 s of 44.1 kHz 16-bit audio,
  file to file, as a real-time factor;
- Hampel pop detection on 10 minutes of wrist/hip positions (30 fps);
- Fréchet distance: embody's exact form against the textbook ``scipy.linalg.sqrtm(S1 @ S2)`` in the
  same process, for FGD-latent sizes (2000 x 32) and raw-space sizes (400 x 1680, fewer samples than
  dimensions, where embody uses the low-rank identity).

Run: ``.venv/bin/python -m bench.bench_data`` from the repository root.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import soundfile as sf
from scipy import linalg

from bench._report import machine, median_time, write_section
from embody.data import metrics as M
from embody.data.audio_cleaning import clean_wav_file
from embody.data.mocap_cleaning import flag_pops


def _textbook_fd(a: np.ndarray, b: np.ndarray) -> float:
    mu1, mu2 = a.mean(0), b.mean(0)
    s1, s2 = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    covmean = linalg.sqrtm(s1 @ s2).real
    return float((mu1 - mu2) @ (mu1 - mu2) + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))


def main() -> None:
    rng = np.random.default_rng(0)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        sr, secs = 44100, 60.0
        x = 0.1 * rng.normal(size=int(sr * secs)) + 0.02
        x[sr * 10 : sr * 12] = 0.0
        src, dst = Path(d) / "in.wav", Path(d) / "out.wav"
        sf.write(src, x, sr, subtype="PCM_16")
        words = [(t, t + 0.3) for t in np.arange(0.5, secs - 1, 0.7)]
        t_audio = median_time(lambda: clean_wav_file(src, dst, words), runs=5)
    rows.append(
        (
            "audio cleaning, 60 s 44.1 kHz PCM_16 file",
            f"{t_audio * 1e3:.0f} ms",
            f"{secs / t_audio:.0f}x real time",
        )
    )

    n = 30 * 600
    t = np.arange(n) / 30.0
    pos = np.stack(
        [
            np.stack([0.2 * np.sin(f * t), 1.0 + 0.1 * np.cos(f * t), 0.1 * t / t[-1]], 1)
            for f in (1.3, 2.1, 0.2)
        ],
        1,
    )
    t_pop = median_time(lambda: flag_pops(pos, ["b_l_wrist", "b_r_wrist", "b_root"], 30.0), runs=5)
    rows.append(
        ("Hampel pop detection, 10 min x 3 joints", f"{t_pop * 1e3:.1f} ms", f"{600 / t_pop:.0f}x real time")
    )

    for label, a, b in (
        ("Fréchet, 2000 x 32 (latent)", rng.normal(size=(2000, 32)), rng.normal(size=(2000, 32)) + 0.1),
        (
            "Fréchet, 400 x 1680 (raw, fewer samples than dimensions)",
            rng.normal(size=(400, 1680)),
            rng.normal(size=(400, 1680)) * 1.1,
        ),
    ):
        runs = 5 if a.shape[1] < 100 else 1
        t_ours = median_time(lambda a=a, b=b: M.frechet_distance(a, b), runs=runs)
        t_ref = median_time(lambda a=a, b=b: _textbook_fd(a, b), runs=runs, warmup=0)
        diff = abs(M.frechet_distance(a, b) - _textbook_fd(a, b)) / max(abs(_textbook_fd(a, b)), 1e-12)
        rows.append(
            (
                label,
                f"{t_ours * 1e3:.1f} ms",
                f"speed vs scipy sqrtm: {t_ref / t_ours:.2f}x (rel. diff {diff:.1e})",
            )
        )

    table = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in rows)
    body = (
        "## data pipeline and evaluation maths\n\n"
        f"Machine: {machine()}\n\nCommand: `.venv/bin/python -m bench.bench_data`\n\n"
        "| what | median time | rate / ratio |\n|---|---|---|\n"
        f"{table}\n\n"
        "Targets: cleaning well above real time (the full GENEA set is ~40 h of audio per role); pop "
        "detection negligible next to BVH parsing; the Fréchet distance exact (same value as the "
        "textbook formula) and fast enough for raw-space FGD on thousands of windows.\n"
    )
    print(body)
    write_section("data", body)


if __name__ == "__main__":
    main()
